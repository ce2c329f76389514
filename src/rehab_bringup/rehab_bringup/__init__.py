"""Configurations, protocols, launch files and the session runner."""

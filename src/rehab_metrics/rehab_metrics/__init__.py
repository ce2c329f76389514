"""Seed metrics live and offline, MCAP session recording, replay, analysis and reports."""

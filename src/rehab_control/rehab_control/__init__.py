"""Seed controllers, trajectory generators, the supervisor state machine and their nodes."""

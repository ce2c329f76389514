"""Command-line tools: rehab-records and rehab-progress."""

"""rehab_records: patient records across sessions.

A pseudonymous records store (an SQLite file per lab by default, the same schema on
PostgreSQL by URL), the writer the session runner calls after each session, the adaptation
state carried from one session to the next, progress reports and FHIR R4 / CSV export.
See docs/records.md.
"""

__version__ = '0.1.0'

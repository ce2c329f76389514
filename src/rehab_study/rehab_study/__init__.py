"""rehab_study: virtual clinical studies of a protocol over a population (issue 20)."""

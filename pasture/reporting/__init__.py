"""The researcher's view of a run: its findings against the paper's claims, and the series of
the charts that compare (pure: metric mappings and tables in, findings and tables out)."""

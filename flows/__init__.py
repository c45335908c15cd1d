"""Prefect flows that wrap the DVC pipeline (and later the operational loops).

Importing `adapters` (as every module here does, first) applies the hermetic environment before
Prefect is imported: Prefect reads PREFECT_HOME and its other settings at import time.
"""

import adapters  # noqa: F401  (applies hermetic.env)

"""Prefect flows that wrap the DVC pipeline (and later the operational loops).

Importing this package first applies the hermetic environment of `hermetic.env`: Prefect reads
PREFECT_HOME and its other settings when it is imported.
"""

from stages import environment as _environment

_environment.apply()

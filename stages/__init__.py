"""DVC stage entry points: `python -m stages.<name>` reads params, calls `pasture`, writes outputs.

Importing this package applies the hermetic environment (`hermetic.env`) before any tool is
imported: matplotlib, Prefect and MLflow read their state directories at import time.
"""

from stages import environment as _environment

_environment.apply()

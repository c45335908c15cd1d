"""Adapters: everything between the pure domain (`pasture`) and the outside world.

The typed params schema and profiles, the catalog of data paths, file formats (.met text,
APSIM outputs, LAS/LAZ/PLY, Parquet/NPY), the trained-model store, MLflow tracking, figures,
the process-pool fan-out and the hermetic tool environment. Stages and flows call these;
nothing here imports `stages` or `flows`.

Importing this package applies the hermetic environment (`hermetic.env`) before any tool is
imported: matplotlib, Prefect and MLflow read their state directories at import time.
"""

from adapters import environment as _environment

_environment.apply()

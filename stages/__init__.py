"""DVC stage entry points, one module per stage of `dvc.yaml` (`python -m stages.<name>`).

Each stage validates params.yaml, reads its inputs from the catalog's paths, calls the domain
(`pasture`), writes its outputs atomically and logs. Importing `adapters` first applies the
hermetic environment before any tool is imported.
"""

import adapters  # noqa: F401  (applies hermetic.env)

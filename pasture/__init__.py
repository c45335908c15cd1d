"""Domain package: pure functions and small classes, arrays and tables in, arrays and tables out.

Sub-packages by concern: `history` (weather, growth, height), `synthesis` (dynamic GMM
heightmaps), `prediction`, `evaluation`, `perception`, `planning`; `grid` (the one field grid)
and `registry` (method families by name). Nothing here reads paths, params.yaml, MLflow or
Prefect, or seeds a global random generator: the `adapters` package does the outside world,
and randomness comes in as a generator.
"""

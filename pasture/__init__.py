"""Domain package: pure functions and small classes, arrays and tables in, arrays and tables out.

Sub-packages by concern: `history` (weather, growth, height), `synthesis` (dynamic GMM heightmaps).
Nothing here reads paths, params.yaml, MLflow or Prefect: the `stages` package does that.
"""

# The pipeline DAG. `dvc repro` runs it; flows/pipeline.py runs the same stages as Prefect tasks.
stages:
  weather:
    cmd: python -m stages.weather
    deps:
      - data/raw/weather
      - pasture/history/weather.py
      - stages/weather.py
    params:
      - weather
    outs:
      - data/interim/weather.parquet
    metrics:
      - metrics/weather.json:
          cache: false

  growth:
    cmd: python -m stages.growth
    deps:
      - data/interim/weather.parquet
      - data/raw/apsim
      - pasture/history/growth.py
      - pasture/history/lingra.py
      - stages/growth.py
    params:
      - growth
    outs:
      - data/interim/yield.parquet
    metrics:
      - metrics/growth.json:
          cache: false

  height:
    cmd: python -m stages.height
    deps:
      - data/interim/yield.parquet
      - pasture/history/height.py
      - stages/height.py
    params:
      - height
    outs:
      - data/processed/height.parquet
      - data/processed/height_doy.parquet
      - plots/height/history.png:
          cache: false
    metrics:
      - metrics/height.json:
          cache: false
    plots:
      - plots/height/doy_mean.csv:
          cache: false
          x: doy
          y: mean_mm
          title: Mean sward height by day of year (over the historical years)

  synthesize:
    cmd: python -m stages.synthesize
    deps:
      - data/processed/height.parquet
      - pasture/synthesis
      - stages/synthesize.py
    params:
      - synthesize
      - tracking
    outs:
      - data/processed/heightmaps
      - plots/synthesize/example_maps.png:
          cache: false
      - plots/synthesize/mean_vs_history.png:
          cache: false
    metrics:
      - metrics/synthesize.json:
          cache: false

plots:
  - plots/height/history.png
  - plots/synthesize/example_maps.png
  - plots/synthesize/mean_vs_history.png

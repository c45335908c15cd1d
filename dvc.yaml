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

  train:
    matrix:
      delta: ${sequences.deltas}
      model: ${train.models}
    cmd: python -m stages.train --delta ${item.delta} --model ${item.model}
    deps:
      - data/processed/heightmaps
      - pasture/prediction
      - stages/train.py
      - stages/models.py
    params:
      - sequences
      - train.loop
      - train.${item.model}
      - tracking
    outs:
      - data/models/${item.model}-delta${item.delta}
    metrics:
      - metrics/train/${item.model}-delta${item.delta}.json:
          cache: false
    plots:
      - plots/train/${item.model}-delta${item.delta}.csv:
          cache: false
          x: epoch
          y: validation_loss
          title: Validation loss (normalised MSE) per epoch

  evaluate:
    cmd: python -m stages.evaluate
    deps:
      - data/processed/heightmaps
      - data/models
      - pasture/prediction
      - pasture/evaluation
      - stages/evaluate.py
    params:
      - sequences
      - train.models
      - evaluate
      - tracking
    outs:
      - plots/evaluate:
          cache: false
    metrics:
      - metrics/evaluate.json:
          cache: false

  lidar:
    cmd: python -m stages.lidar
    deps:
      - data/processed/heightmaps
      - pasture/perception
      - stages/lidar.py
      - stages/pointclouds.py
    params:
      - lidar
      - sequences.alpha
    outs:
      - data/lidar

  perceive:
    cmd: python -m stages.perceive
    deps:
      - data/lidar
      - data/processed/heightmaps
      - data/models
      - pasture/perception
      - pasture/evaluation
      - stages/perceive.py
      - stages/pointclouds.py
    params:
      - perceive
      - sequences
      - train.models
    outs:
      - data/perception
      - plots/perception:
          cache: false
    metrics:
      - metrics/perception.json:
          cache: false

  plan:
    cmd: python -m stages.plan
    deps:
      - data/processed/heightmaps
      - data/models
      - metrics/evaluate.json
      - pasture/planning
      - pasture/evaluation
      - stages/plan.py
      - stages/trials.py
      - flows/trials.py
    params:
      - plan
      - sequences.alpha
    outs:
      - data/plan
      - plots/plan:
          cache: false
    metrics:
      - metrics/plan.json:
          cache: false

plots:
  - plots/height/history.png
  - plots/synthesize/example_maps.png
  - plots/synthesize/mean_vs_history.png
  - plots/evaluate/maps_delta1.png
  - plots/evaluate/maps_delta4.png
  - plots/evaluate/predicted_true_delta1.png
  - plots/evaluate/predicted_true_delta4.png
  - plots/evaluate/error_spread_delta1.png
  - plots/evaluate/error_spread_delta4.png
  - plots/evaluate/mean_by_lead_delta1.png
  - plots/evaluate/mean_by_lead_delta4.png
  - RMSE by lead time, delta 1 (mm):
      template: linear
      x: lead
      y:
        plots/evaluate/rmse_delta1.csv: [convlstm_unet, simvp, persistence, climatology, linear_trend]
  - RMSE by lead time, delta 4 (mm):
      template: linear
      x: lead
      y:
        plots/evaluate/rmse_delta4.csv: [convlstm_unet, simvp, persistence, climatology, linear_trend]
  - plots/perception/top_view.png
  - plots/perception/heightmaps.png
  - plots/perception/histograms.png
  - plots/plan/policies_w1_5.png
  - plots/plan/policies_w1_10.png
  - plots/plan/deployments.png
  - plots/plan/error_raster.png
  - plots/perception/percentile_tables.png
  - Error after deployment against deployment days (mm):
      template: linear
      x: days
      y:
        plots/plan/budget_curve.csv: [intermittent, intermittent_submodular, heuristic, random, lawnmower]

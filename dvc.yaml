# The pipeline DAG. `dvc repro` runs it; flows/pipeline.py runs the same stages as Prefect tasks.
#
# Code deps: exactly the project files a stage's entry point runs, read from its imports (the
# registry getters' methods included); `make deps` writes them and tests/test_architecture.py
# checks them, so an edit reruns only the stages that run the edited file. The params schema
# reads method names from the light tables of pasture/registry.py, so validating params.yaml
# makes no stage depend on domain code it does not run.
# Data deps and outs are the paths of adapters/catalog.py; folders users choose are params.
stages:
  weather:
    cmd: python -m stages.weather
    deps:
      - ${weather.input_dir}
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/environment.py
      - adapters/params.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - pasture/__init__.py
      - pasture/errors.py
      - pasture/gp/__init__.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/lingra_parameters.py
      - pasture/history/weather.py
      - pasture/registry.py
      - stages/__init__.py
      - stages/weather.py
    params:
      - weather
    outs:
      - metrics/weather.json:
          cache: false
      - data/interim/weather.parquet

  growth:
    cmd: python -m stages.growth
    deps:
      - data/interim/weather.parquet
      - data/raw/apsim
      - data/raw/management
      - adapters/__init__.py
      - adapters/apsim.py
      - adapters/catalog.py
      - adapters/environment.py
      - adapters/management.py
      - adapters/params.py
      - adapters/pcse.py
      - adapters/settings/__init__.py
      - adapters/settings/growth.py
      - adapters/settings/height.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - pasture/__init__.py
      - pasture/errors.py
      - pasture/gp/__init__.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/growth.py
      - pasture/history/height.py
      - pasture/history/lingra.py
      - pasture/history/lingra_parameters.py
      - pasture/history/management.py
      - pasture/registry.py
      - stages/__init__.py
      - stages/growth.py
    params:
      - growth
      - height
    outs:
      - metrics/growth.json:
          cache: false
      - data/interim/yield.parquet

  validate_growth:
    cmd: python -m stages.validate_growth
    deps:
      - ${validate_growth.experiments}
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/environment.py
      - adapters/fanout.py
      - adapters/growth_validation.py
      - adapters/params.py
      - adapters/pcse.py
      - adapters/pcse_experiments.py
      - adapters/runner.py
      - adapters/settings/__init__.py
      - adapters/settings/growth.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - pasture/__init__.py
      - pasture/errors.py
      - pasture/gp/__init__.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/calibration.py
      - pasture/history/experiments.py
      - pasture/history/growth.py
      - pasture/history/lingra.py
      - pasture/history/lingra_parameters.py
      - pasture/history/management.py
      - pasture/history/weather.py
      - pasture/intervals.py
      - pasture/registry.py
      - stages/__init__.py
      - stages/validate_growth.py
    params:
      - validate_growth
      - growth.lingra
    outs:
      - metrics/validation.json:     # not a dvc metric: `dvc metrics show` keeps to a screen
          cache: false
    plots:
      - data/raw/grassland-fao/derived/simulated_vs_observed.csv:
          cache: false
          template: scatter
          x: observed_t_ha
          y: defaults_t_ha
          title: "Accumulated biomass (t/ha): LINGRA with the project's defaults against the FAO experiments' measurements"
          x_label: observed (t/ha)
          y_label: simulated, defaults (t/ha)

  height:
    cmd: python -m stages.height
    deps:
      - data/interim/yield.parquet
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/environment.py
      - adapters/figures.py
      - adapters/params.py
      - adapters/settings/__init__.py
      - adapters/settings/height.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - pasture/__init__.py
      - pasture/errors.py
      - pasture/gp/__init__.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/height.py
      - pasture/history/lingra_parameters.py
      - pasture/history/sward.py
      - pasture/registry.py
      - stages/__init__.py
      - stages/height.py
    params:
      - height
    outs:
      - metrics/height.json:
          cache: false
      - data/processed/height.parquet
      - data/processed/height_doy.parquet
      - plots/height:
          cache: false
    plots:
      - plots/series/height/doy_mean.csv:
          cache: false
          x: doy
          y: mean_mm
          title: Mean sward height by day of year (over the historical years)

  crop_ensemble:
    cmd: python -m stages.crop_ensemble
    deps:
      - data/interim/yield.parquet
      - data/processed/height.parquet
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/environment.py
      - adapters/params.py
      - adapters/settings/__init__.py
      - adapters/settings/height.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - pasture/__init__.py
      - pasture/days.py
      - pasture/errors.py
      - pasture/gp/__init__.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/crop_prior.py
      - pasture/history/ensemble.py
      - pasture/history/height.py
      - pasture/history/lingra_parameters.py
      - pasture/registry.py
      - stages/__init__.py
      - stages/crop_ensemble.py
    params:
      - height
      - crop_ensemble
      - sequences.alpha
      - sequences.deltas
    outs:
      - metrics/crop_ensemble.json:
          cache: false
      - data/processed/crop_ensemble.parquet

  synthesize:
    cmd: python -m stages.synthesize
    deps:
      - data/processed/height.parquet
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/environment.py
      - adapters/figures.py
      - adapters/params.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - pasture/__init__.py
      - pasture/errors.py
      - pasture/gp/__init__.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/lingra_parameters.py
      - pasture/registry.py
      - pasture/synthesis/__init__.py
      - pasture/synthesis/gmm.py
      - pasture/synthesis/gp.py
      - stages/__init__.py
      - stages/synthesize.py
    params:
      - synthesize
      - tracking
    outs:
      - metrics/synthesize.json:
          cache: false
      - data/processed/heightmaps
      - plots/synthesize:
          cache: false

  train:
    matrix:
      delta: ${sequences.deltas}
      model: ${train.models}
    cmd: python -m stages.train --delta ${item.delta} --model ${item.model}
    deps:
      - data/processed/heightmaps
      - data/interim/yield.parquet
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/environment.py
      - adapters/model_registry.py
      - adapters/model_store.py
      - adapters/params.py
      - adapters/settings/__init__.py
      - adapters/settings/height.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - pasture/__init__.py
      - pasture/days.py
      - pasture/errors.py
      - pasture/gp/__init__.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/crop_prior.py
      - pasture/history/ensemble.py
      - pasture/history/height.py
      - pasture/history/lingra_parameters.py
      - pasture/prediction/__init__.py
      - pasture/prediction/convlstm.py
      - pasture/prediction/layers.py
      - pasture/prediction/mc_dropout.py
      - pasture/prediction/models.py
      - pasture/prediction/sequences.py
      - pasture/prediction/simvp.py
      - pasture/prediction/tiling.py
      - pasture/prediction/training.py
      - pasture/registry.py
      - stages/__init__.py
      - stages/train.py
    params:
      - height
      - crop_ensemble
      - sequences
      - train.loop
      - train.${item.model}
      - tracking
    outs:
      - plots/series/train/${item.model}-delta${item.delta}.csv:
          cache: false
      - metrics/train/${item.model}-delta${item.delta}.json:
          cache: false
      - data/models/${item.model}-delta${item.delta}

  gp_fit:
    cmd: python -m stages.gp_fit
    deps:
      - data/processed/heightmaps
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/environment.py
      - adapters/gp_store.py
      - adapters/params.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - pasture/__init__.py
      - pasture/days.py
      - pasture/errors.py
      - pasture/forecasting/__init__.py
      - pasture/forecasting/archive.py
      - pasture/forecasting/assimilation.py
      - pasture/forecasting/interface.py
      - pasture/gp/__init__.py
      - pasture/gp/forecast.py
      - pasture/gp/kernels.py
      - pasture/gp/priors.py
      - pasture/gp/regression.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/crop_prior.py
      - pasture/history/lingra_parameters.py
      - pasture/prediction/__init__.py
      - pasture/prediction/sequences.py
      - pasture/registry.py
      - stages/__init__.py
      - stages/gp_fit.py
    params:
      - sequences.alpha
      - sequences.deltas
      - train.loop.threads
      - gp.kernels
      - gp.prior
      - gp.points
      - gp.fit
      - tracking
    outs:
      - metrics/gp_fit.json:
          cache: false
      - data/gp/fits

  evaluate:
    cmd: python -m stages.evaluate
    deps:
      - data/processed/heightmaps
      - data/processed/height.parquet
      - data/processed/crop_ensemble.parquet
      - data/models
      - data/gp/fits
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/crop_tables.py
      - adapters/environment.py
      - adapters/fanout.py
      - adapters/figures.py
      - adapters/forecast_jobs.py
      - adapters/gp_store.py
      - adapters/model_registry.py
      - adapters/model_store.py
      - adapters/networks.py
      - adapters/params.py
      - adapters/runner.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - pasture/__init__.py
      - pasture/days.py
      - pasture/errors.py
      - pasture/evaluation/__init__.py
      - pasture/evaluation/bootstrap.py
      - pasture/evaluation/metrics.py
      - pasture/evaluation/protocol.py
      - pasture/forecasting/__init__.py
      - pasture/forecasting/archive.py
      - pasture/forecasting/assimilation.py
      - pasture/forecasting/baseline.py
      - pasture/forecasting/crop_ensemble.py
      - pasture/forecasting/gp.py
      - pasture/forecasting/interface.py
      - pasture/forecasting/network.py
      - pasture/gp/__init__.py
      - pasture/gp/forecast.py
      - pasture/gp/kernels.py
      - pasture/gp/priors.py
      - pasture/gp/regression.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/crop_prior.py
      - pasture/history/lingra_parameters.py
      - pasture/prediction/__init__.py
      - pasture/prediction/baselines.py
      - pasture/prediction/calibration.py
      - pasture/prediction/convlstm.py
      - pasture/prediction/layers.py
      - pasture/prediction/mc_dropout.py
      - pasture/prediction/models.py
      - pasture/prediction/sequences.py
      - pasture/prediction/simvp.py
      - pasture/prediction/tiling.py
      - pasture/registry.py
      - stages/__init__.py
      - stages/evaluate.py
    params:
      - sequences
      - train.models
      - gp.kernels
      - evaluate
      - tracking
    outs:
      - plots/series/evaluate/rmse_by_lead:
          cache: false
      - plots/series/evaluate/pit:
          cache: false
      - plots/series/evaluate/reliability:
          cache: false
      - metrics/evaluate.json:
          cache: false
      - plots/evaluate:
          cache: false
    metrics:
      - metrics/headline/evaluate.json:
          cache: false

  lidar:
    cmd: python -m stages.lidar
    deps:
      - data/processed/heightmaps
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/environment.py
      - adapters/fanout.py
      - adapters/params.py
      - adapters/pointclouds.py
      - adapters/settings/__init__.py
      - adapters/settings/lidar.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - pasture/__init__.py
      - pasture/errors.py
      - pasture/gp/__init__.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/lingra_parameters.py
      - pasture/perception/__init__.py
      - pasture/perception/lidar.py
      - pasture/perception/pasture.py
      - pasture/perception/simulation.py
      - pasture/registry.py
      - stages/__init__.py
      - stages/lidar.py
    params:
      - lidar
      - sequences.alpha
      - tracking
    outs:
      - data/lidar

  perceive:
    cmd: python -m stages.perceive
    deps:
      - ${perceive.input_dir}
      - data/processed/heightmaps
      - data/models
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/environment.py
      - adapters/figures.py
      - adapters/georeference.py
      - adapters/model_store.py
      - adapters/networks.py
      - adapters/params.py
      - adapters/pointclouds.py
      - adapters/quiet.py
      - adapters/settings/__init__.py
      - adapters/settings/perception.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - pasture/__init__.py
      - pasture/days.py
      - pasture/errors.py
      - pasture/evaluation/__init__.py
      - pasture/evaluation/forecasts.py
      - pasture/evaluation/metrics.py
      - pasture/forecasting/__init__.py
      - pasture/forecasting/assimilation.py
      - pasture/forecasting/interface.py
      - pasture/forecasting/network.py
      - pasture/gp/__init__.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/crop_prior.py
      - pasture/history/lingra_parameters.py
      - pasture/perception/__init__.py
      - pasture/perception/flight.py
      - pasture/perception/placement.py
      - pasture/perception/processing.py
      - pasture/perception/quality.py
      - pasture/prediction/__init__.py
      - pasture/prediction/convlstm.py
      - pasture/prediction/layers.py
      - pasture/prediction/mc_dropout.py
      - pasture/prediction/models.py
      - pasture/prediction/sequences.py
      - pasture/prediction/simvp.py
      - pasture/prediction/tiling.py
      - pasture/registry.py
      - stages/__init__.py
      - stages/perceive.py
    params:
      - perceive
      - sequences
      - train.models
      - tracking
    outs:
      - metrics/perception.json:
          cache: false
      - data/perception
      - plots/perception:
          cache: false
    metrics:
      - metrics/headline/perception.json:
          cache: false

  plan:
    cmd: python -m stages.plan
    deps:
      - data/processed/heightmaps
      - data/models
      - metrics/evaluate.json
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/environment.py
      - adapters/fanout.py
      - adapters/figures.py
      - adapters/forecast_jobs.py
      - adapters/gp_store.py
      - adapters/model_store.py
      - adapters/networks.py
      - adapters/params.py
      - adapters/runner.py
      - adapters/settings/__init__.py
      - adapters/settings/planning.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - adapters/trials.py
      - pasture/__init__.py
      - pasture/days.py
      - pasture/errors.py
      - pasture/forecasting/__init__.py
      - pasture/forecasting/archive.py
      - pasture/forecasting/assimilation.py
      - pasture/forecasting/gp.py
      - pasture/forecasting/interface.py
      - pasture/forecasting/network.py
      - pasture/gp/__init__.py
      - pasture/gp/forecast.py
      - pasture/gp/kernels.py
      - pasture/gp/priors.py
      - pasture/gp/regression.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/crop_prior.py
      - pasture/history/lingra_parameters.py
      - pasture/intervals.py
      - pasture/planning/__init__.py
      - pasture/planning/comparison.py
      - pasture/planning/greedy.py
      - pasture/planning/mutual_information.py
      - pasture/planning/objectives.py
      - pasture/planning/policies.py
      - pasture/planning/problem.py
      - pasture/planning/routing.py
      - pasture/planning/trials.py
      - pasture/planning/update.py
      - pasture/prediction/__init__.py
      - pasture/prediction/convlstm.py
      - pasture/prediction/layers.py
      - pasture/prediction/mc_dropout.py
      - pasture/prediction/models.py
      - pasture/prediction/sequences.py
      - pasture/prediction/simvp.py
      - pasture/prediction/tiling.py
      - pasture/registry.py
      - stages/__init__.py
      - stages/plan.py
    params:
      - plan
      - sequences.alpha
      - tracking
    outs:
      - plots/series/plan/budget_curve:
          cache: false
      - metrics/plan.json:
          cache: false
      - data/plan
      - plots/plan:
          cache: false
    metrics:
      - metrics/headline/plan.json:
          cache: false

  gp:
    cmd: python -m stages.gp
    deps:
      - data/processed/heightmaps
      - data/models
      - data/gp/fits
      - metrics/evaluate.json
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/environment.py
      - adapters/fanout.py
      - adapters/figures.py
      - adapters/forecast_jobs.py
      - adapters/gp_store.py
      - adapters/model_store.py
      - adapters/networks.py
      - adapters/params.py
      - adapters/runner.py
      - adapters/settings/__init__.py
      - adapters/settings/planning.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - adapters/trials.py
      - pasture/__init__.py
      - pasture/days.py
      - pasture/errors.py
      - pasture/forecasting/__init__.py
      - pasture/forecasting/archive.py
      - pasture/forecasting/assimilation.py
      - pasture/forecasting/gp.py
      - pasture/forecasting/interface.py
      - pasture/forecasting/network.py
      - pasture/gp/__init__.py
      - pasture/gp/forecast.py
      - pasture/gp/kernels.py
      - pasture/gp/priors.py
      - pasture/gp/regression.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/crop_prior.py
      - pasture/history/lingra_parameters.py
      - pasture/intervals.py
      - pasture/planning/__init__.py
      - pasture/planning/comparison.py
      - pasture/planning/greedy.py
      - pasture/planning/mi_check.py
      - pasture/planning/mutual_information.py
      - pasture/planning/objectives.py
      - pasture/planning/pipelines.py
      - pasture/planning/policies.py
      - pasture/planning/problem.py
      - pasture/planning/routing.py
      - pasture/planning/trials.py
      - pasture/planning/update.py
      - pasture/prediction/__init__.py
      - pasture/prediction/convlstm.py
      - pasture/prediction/layers.py
      - pasture/prediction/mc_dropout.py
      - pasture/prediction/models.py
      - pasture/prediction/sequences.py
      - pasture/prediction/simvp.py
      - pasture/prediction/tiling.py
      - pasture/registry.py
      - stages/__init__.py
      - stages/gp.py
    params:
      - gp
      - plan
      - sequences.alpha
      - train.models
      - tracking
    outs:
      - plots/series/gp/pipeline:
          cache: false
      - metrics/gp.json:
          cache: false
      - data/gp/comparison
      - plots/gp:
          cache: false
      - metrics/gp_tables.md:
          cache: false
    metrics:
      - metrics/headline/gp.json:
          cache: false

  season:
    cmd: python -m stages.season
    deps:
      - data/processed/heightmaps
      - data/processed/height.parquet
      - data/processed/crop_ensemble.parquet
      - data/models
      - metrics/evaluate.json
      - metrics/perception.json
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/crop_tables.py
      - adapters/environment.py
      - adapters/fanout.py
      - adapters/figures.py
      - adapters/model_store.py
      - adapters/networks.py
      - adapters/params.py
      - adapters/quiet.py
      - adapters/runner.py
      - adapters/season_jobs.py
      - adapters/settings/__init__.py
      - adapters/settings/lidar.py
      - adapters/settings/perception.py
      - adapters/settings/planning.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - pasture/__init__.py
      - pasture/days.py
      - pasture/errors.py
      - pasture/forecasting/__init__.py
      - pasture/forecasting/archive.py
      - pasture/forecasting/assimilation.py
      - pasture/forecasting/crop_ensemble.py
      - pasture/forecasting/interface.py
      - pasture/forecasting/network.py
      - pasture/gp/__init__.py
      - pasture/gp/kernels.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/crop_prior.py
      - pasture/history/lingra_parameters.py
      - pasture/intervals.py
      - pasture/monitoring/__init__.py
      - pasture/monitoring/comparison.py
      - pasture/monitoring/hindsight.py
      - pasture/monitoring/nowcast.py
      - pasture/monitoring/season.py
      - pasture/perception/__init__.py
      - pasture/perception/flight.py
      - pasture/perception/lidar.py
      - pasture/perception/pasture.py
      - pasture/perception/placement.py
      - pasture/perception/processing.py
      - pasture/perception/quality.py
      - pasture/perception/simulation.py
      - pasture/planning/__init__.py
      - pasture/planning/comparison.py
      - pasture/planning/deployment.py
      - pasture/planning/greedy.py
      - pasture/planning/mutual_information.py
      - pasture/planning/objectives.py
      - pasture/planning/policies.py
      - pasture/planning/problem.py
      - pasture/planning/routing.py
      - pasture/planning/trials.py
      - pasture/planning/update.py
      - pasture/prediction/__init__.py
      - pasture/prediction/convlstm.py
      - pasture/prediction/layers.py
      - pasture/prediction/mc_dropout.py
      - pasture/prediction/models.py
      - pasture/prediction/sequences.py
      - pasture/prediction/simvp.py
      - pasture/prediction/tiling.py
      - pasture/registry.py
      - stages/__init__.py
      - stages/season.py
    params:
      - season
      - growth.backend
      - growth.lingra.mowing
      - sequences.alpha
      - plan.paper
      - plan.variance_reduction
      - plan.update
      - lidar
      - perceive.statistics
      - perceive.quality
      - perceive.fit
      - perceive.crop_margin_m
      - perceive.ground_sigmas
      - perceive.bare_sigmas
      - perceive.cloth
      - tracking
    outs:
      - plots/series/season/nowcast:
          cache: false
      - data/season
      - metrics/season.json:
          cache: false
      - plots/season:
          cache: false
    metrics:
      - metrics/headline/season.json:
          cache: false

  report:
    cmd: python -m stages.report
    deps:
      - metrics/evaluate.json
      - metrics/perception.json
      - metrics/plan.json
      - metrics/gp.json
      - metrics/season.json
      - metrics/validation.json
      - data/plan
      - data/gp/comparison
      - plots/series/train
      - plots/series/evaluate/reliability
      - plots/series/season/nowcast
      - plots/height
      - plots/perception
      - plots/evaluate
      - plots/plan
      - plots/gp
      - profiles/paper.yaml
      - adapters/__init__.py
      - adapters/catalog.py
      - adapters/environment.py
      - adapters/params.py
      - adapters/profiles.py
      - adapters/report.py
      - adapters/stage.py
      - adapters/tables.py
      - adapters/tracking.py
      - pasture/__init__.py
      - pasture/errors.py
      - pasture/gp/__init__.py
      - pasture/grid.py
      - pasture/history/__init__.py
      - pasture/history/lingra_parameters.py
      - pasture/intervals.py
      - pasture/registry.py
      - pasture/reporting/__init__.py
      - pasture/reporting/findings.py
      - pasture/reporting/series.py
      - stages/__init__.py
      - stages/report.py
    params:
      - params.yaml:
    outs:
      - reports/findings.md:
          cache: false
      - reports/findings.html
      - reports/figures:
          cache: false
      - plots/compare:
          cache: false

# `dvc plots show`: the stages' figures (declared by folder: every image there), then one chart
# per question that compares every forecaster, model, policy or schedule at once (the data in
# plots/compare/, written by the report stage; the templates in .dvc/plots/ colour by its
# `series` column). A folder gives one chart per file: the per-stride questions.
plots:
  - plots/height
  - plots/synthesize
  - plots/evaluate
  - plots/perception
  - plots/plan
  - plots/gp
  - plots/season
  - plots/compare/rmse_by_lead:           # one chart per stride (file delta<d>.csv)
      template: series_lines
      x: lead
      y: rmse_mm
      x_label: "lead (steps of the stride)"
      y_label: "RMSE (mm)"
  - plots/compare/reliability:           # one chart per stride (file delta<d>.csv)
      template: series_reliability
      x: nominal
      y: observed
      x_label: "nominal coverage"
      y_label: "observed coverage"
  - plots/compare/validation_loss.csv:
      template: series_lines
      x: epoch
      y: validation_loss
      title: "Validation loss per epoch, every model and stride"
      x_label: "epoch"
      y_label: "validation loss (normalised MSE)"
  - plots/compare/budget_curve.csv:
      template: series_band
      x: days
      y: post_error_mm
      title: "Error after deployment by the days flown, every policy (mean, 95% interval)"
      x_label: "deployment days"
      y_label: "error after deployment (mm)"
  - plots/compare/plan_trials.csv:
      template: series_points
      x: trial
      y: post_error_mm
      title: "Error after deployment per trial, every policy (first w1)"
      x_label: "trial"
      y_label: "error after deployment (mm)"
  - plots/compare/gp_trials.csv:
      template: series_points
      x: trial
      y: post_error_mm
      title: "Error after deployment per trial, DL and GP pipelines"
      x_label: "trial"
      y_label: "error after deployment (mm)"
  - plots/compare/season_nowcast.csv:
      template: series_time
      x: date
      y: nowcast_rmse_mm
      title: "Nowcast error through the first test season, every schedule"
      x_label: "date"
      y_label: "nowcast RMSE (mm)"

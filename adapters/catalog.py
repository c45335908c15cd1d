"""The catalog: every path the pipeline reads or writes, relative to the repository root.

Stages name their inputs and outputs only through this module, and `dvc.yaml` declares the
same paths as the stages' deps and outs (tests/test_architecture.py checks that the two agree).
Per-item outputs of the `train` matrix are templates, filled with the model and the stride.
User inputs whose folder is a parameter (`weather.input_dir`, `growth.apsim.path`,
`perceive.input_dir`) are not here: params.yaml names them and dvc.yaml interpolates them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class PathTemplate:
    """A path with `{field}` placeholders, e.g. one per trained model and stride."""

    template: str

    def __call__(self, **fields: object) -> Path:
        return Path(self.template.format(**fields))


PARAMS_FILE = Path("params.yaml")

# Each stage writes its detailed metrics (metrics/<stage>.json, read by later stages and
# tools). The stages that answer one of the paper's questions also write a headline
# (metrics/headline/, what dvc.yaml declares as `metrics`): one number each under a name that
# says what it measures, so `dvc metrics show` stays within 120 columns.
LOCK_FILE = Path("dvc.lock")

WEATHER = Path("data/interim/weather.parquet")
WEATHER_METRICS = Path("metrics/weather.json")

MANAGEMENT_DIR = Path("data/raw/management")
"""Where a farm's management table lives (growth.management names the file): the growth
stage depends on the folder."""
YIELDS = Path("data/interim/yield.parquet")
GROWTH_METRICS = Path("metrics/growth.json")

VALIDATION_METRICS = Path("metrics/validation.json")
#: beside the measurements it is derived from, under their licence (see its PROVENANCE.md)
VALIDATION_SERIES = Path("data/raw/grassland-fao/derived/simulated_vs_observed.csv")

HEIGHT_HISTORY = Path("data/processed/height.parquet")
HEIGHT_BY_DAY_OF_YEAR = Path("data/processed/height_doy.parquet")
HEIGHT_METRICS = Path("metrics/height.json")
HEIGHT_FIGURES = Path("plots/height")
HEIGHT_SERIES = Path("plots/series/height/doy_mean.csv")

CROP_ENSEMBLE = Path("data/processed/crop_ensemble.parquet")
CROP_ENSEMBLE_METRICS = Path("metrics/crop_ensemble.json")

HEIGHTMAPS = Path("data/processed/heightmaps")
SYNTHESIZE_METRICS = Path("metrics/synthesize.json")
SYNTHESIZE_FIGURES = Path("plots/synthesize")

MODELS = Path("data/models")
TRAINED_MODEL = PathTemplate("data/models/{model}-delta{delta}")
TRAIN_METRICS = PathTemplate("metrics/train/{model}-delta{delta}.json")
TRAIN_SERIES = PathTemplate("plots/series/train/{model}-delta{delta}.csv")
CHECKPOINT = PathTemplate(".state/checkpoints/{model}-delta{delta}/last.pt")

EVALUATE_METRICS = Path("metrics/evaluate.json")
EVALUATE_HEADLINE = Path("metrics/headline/evaluate.json")
EVALUATE_FIGURES = Path("plots/evaluate")
EVALUATE_SERIES = Path("plots/series/evaluate/rmse_by_lead")
EVALUATE_PIT = Path("plots/series/evaluate/pit")                   # PIT histograms
EVALUATE_RELIABILITY = Path("plots/series/evaluate/reliability")   # central-interval coverage

LIDAR = Path("data/lidar")
FLIGHTS_TABLE = "flights.parquet"      # beside the clouds of a flight folder

PERCEPTION = Path("data/perception")
PERCEPTION_METRICS = Path("metrics/perception.json")
PERCEPTION_HEADLINE = Path("metrics/headline/perception.json")
PERCEPTION_FIGURES = Path("plots/perception")

PLAN = Path("data/plan")
PLAN_METRICS = Path("metrics/plan.json")
PLAN_HEADLINE = Path("metrics/headline/plan.json")
PLAN_FIGURES = Path("plots/plan")
PLAN_SERIES = Path("plots/series/plan/budget_curve")

GP_FITS = Path("data/gp/fits")
GP_FIT = PathTemplate("data/gp/fits/{kernel}-delta{delta}.json")
GP_FIT_METRICS = Path("metrics/gp_fit.json")
GP_COMPARISON = Path("data/gp/comparison")
GP_METRICS = Path("metrics/gp.json")
GP_HEADLINE = Path("metrics/headline/gp.json")
GP_TABLES = Path("metrics/gp_tables.md")
GP_FIGURES = Path("plots/gp")
GP_SERIES = Path("plots/series/gp/pipeline")

REPORT_MARKDOWN = Path("reports/findings.md")
REPORT_HTML = Path("reports/findings.html")
REPORT_FIGURES = Path("reports/figures")
COMPARE_SERIES = Path("plots/compare")     # the data of the charts that compare (`dvc plots`)
PAPER_PROFILE = Path("profiles/paper.yaml")

SEASON_METRICS = Path("metrics/season.json")
SEASON_HEADLINE = Path("metrics/headline/season.json")
SEASON_FIGURES = Path("plots/season")
SEASON_SERIES = Path("plots/series/season/nowcast")    # one CSV per schedule
SEASON_TABLE = Path("data/season/seasons.parquet")     # every season's figures per schedule

MONITOR_STATE = "state.sqlite"         # files of a pasture's folder under monitor.folder
MONITOR_INBOX = "inbox"
MONITOR_ARCHIVE = "archive"
MONITOR_QUARANTINE = "quarantine"
MONITOR_MISSIONS = "missions"

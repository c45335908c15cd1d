"""The typed schema of params.yaml, validated at every stage start.

Each stage reads only its own section, but the whole file is validated so that a typo anywhere
(an unknown key, a wrong type, a value out of range) stops the pipeline with a message naming
the key and what is allowed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

PARAMS_FILE = Path("params.yaml")
MonthDay = Annotated[str, Field(pattern=r"^(0[1-9]|1[0-2])-(0[1-9]|[12][0-9]|3[01])$")]


class Section(BaseModel):
    """Base of every section: unknown keys are errors; validated values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)


# --- weather ------------------------------------------------------------------------------------
class WeatherParams(Section):
    input_dir: str = "data/raw/weather"
    gap_fill: Literal["none", "linear"] = "none"
    max_gap_days: int = Field(default=0, ge=0, le=31)
    first_year: int | None = Field(default=None, ge=1800, le=2200)
    last_year: int | None = Field(default=None, ge=1800, le=2200)

    @model_validator(mode="after")
    def _years_ordered(self) -> WeatherParams:
        if self.first_year and self.last_year and self.first_year > self.last_year:
            raise ValueError(f"first_year {self.first_year} is after last_year {self.last_year}")
        return self


# --- growth -------------------------------------------------------------------------------------
class MowingParams(Section):
    dates: list[MonthDay] = ["05-15", "06-15", "07-15", "08-15", "09-30"]
    residual_kg_ha: float = Field(default=1700.0, gt=0, le=10000)


class NitrogenParams(Section):
    dates: list[MonthDay] = ["01-01", "08-15"]
    amount_kg_ha: float = Field(default=84.0, ge=0, le=500)
    recovery: float = Field(default=0.7, gt=0, le=1)


class LingraParams(Section):
    production_level: Literal["potential", "water_limited", "nitrogen_limited"] = "water_limited"
    wind_m_s: float = Field(default=2.0, gt=0, le=30, description="used where a file has no wind")
    elevation_m: float = Field(default=300.0, ge=-500, le=6000)
    angstrom_a: float = Field(default=0.18, gt=0, lt=1)
    angstrom_b: float = Field(default=0.55, gt=0, lt=1)
    co2_ppm: float = Field(default=360.0, gt=0, le=2000)
    crop: dict[str, float | list[float]] = Field(default_factory=dict)
    soil: dict[str, float | list[float]] = Field(default_factory=dict)
    site: dict[str, float | list[float]] = Field(default_factory=dict)
    mowing: MowingParams = MowingParams()
    nitrogen: NitrogenParams = NitrogenParams()

    @model_validator(mode="after")
    def _known_model_parameters(self) -> LingraParams:
        # pcse silently ignores parameters it does not know: a typo would change nothing.
        from pasture.history import lingra

        known = {
            "crop": {**lingra.DEFAULT_CROP, **lingra.DEFAULT_CROP_NITROGEN},
            "soil": lingra.DEFAULT_SOIL,
            "site": {**lingra.DEFAULT_SITE, **lingra.DEFAULT_SITE_NITROGEN},
        }
        for group, names in known.items():
            unknown = sorted(set(getattr(self, group)) - set(names))
            if unknown:
                raise ValueError(
                    f"unknown LINGRA {group} parameters {unknown} in growth.lingra.{group}; "
                    f"known: {sorted(names)}"
                )
        return self


class ApsimColumns(Section):
    date: str = "Clock.Today"
    green_dm_kg_ha: str = "AGPTallFescue.AboveGroundLiveWt"
    harvested_kg_ha: str | None = "AGPTallFescue.HarvestWt"
    lai: str | None = "AGPTallFescue.LAITotal"
    site: str | None = "SimulationName"


class ApsimParams(Section):
    path: str = "data/raw/apsim/simulation.db"
    table: str = Field(default="Report", pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")
    columns: ApsimColumns = ApsimColumns()


class GrowthParams(Section):
    backend: Literal["lingra", "apsim"] = "lingra"
    lingra: LingraParams = LingraParams()
    apsim: ApsimParams = ApsimParams()


# --- height -------------------------------------------------------------------------------------
class AgPastureHeightParams(Section):
    h_min_mm: float = Field(default=25.0, ge=0)
    h_max_mm: float = Field(default=600.0, gt=0)
    mass_for_max_kg_ha: float = Field(default=10000.0, gt=0)
    exponent: float = Field(default=2.8, gt=1)

    @model_validator(mode="after")
    def _ordered(self) -> AgPastureHeightParams:
        if self.h_min_mm >= self.h_max_mm:
            raise ValueError(f"h_min_mm {self.h_min_mm} must be below h_max_mm {self.h_max_mm}")
        return self


class LinearHeightParams(Section):
    """H = (DM - intercept) / slope: the user's own calibration (no default is published)."""

    slope_kg_ha_per_mm: float = Field(gt=0)
    intercept_kg_ha: float


class SplitParams(Section):
    validation_years: int = Field(default=2, ge=0)
    test_years: int = Field(default=1, ge=1)


class HeightParams(Section):
    relation: Literal["agpasture", "linear"] = "agpasture"
    agpasture: AgPastureHeightParams = AgPastureHeightParams()
    linear: LinearHeightParams | None = None
    split: SplitParams = SplitParams()
    growing_season_months: list[int] = [5, 6, 7, 8, 9]
    winter_months: list[int] = [12, 1, 2]

    @field_validator("growing_season_months", "winter_months")
    @classmethod
    def _months(cls, months: list[int]) -> list[int]:
        if not months or any(not 1 <= month <= 12 for month in months):
            raise ValueError(f"expected a non-empty list of months 1..12, got {months}")
        return months

    @model_validator(mode="after")
    def _linear_needs_coefficients(self) -> HeightParams:
        if self.relation == "linear" and self.linear is None:
            raise ValueError(
                "relation 'linear' needs height.linear: {slope_kg_ha_per_mm, intercept_kg_ha}"
            )
        return self


# --- synthesize ---------------------------------------------------------------------------------
class GridParams(Section):
    rows: int = Field(default=100, ge=2, le=4096, description="cells along x (first axis)")
    cols: int = Field(default=100, ge=2, le=4096, description="cells along y (second axis)")
    extent_x_m: float = Field(default=10.0, gt=0)
    extent_y_m: float = Field(default=10.0, gt=0)


class BasisParams(Section):
    centre_m: tuple[float, float]
    length_scale_m: float = Field(gt=0)
    amplitude: float = Field(gt=0)
    multiplier: float = Field(default=1.0, gt=0)


class WeightProcessParams(Section):
    variance: float = Field(default=2.0, gt=0)
    length_scale_days: float = Field(default=22.0, gt=0, le=3650)


class PixelNoiseParams(Section):
    mean_mm: float = 5.0
    std_mm: float = Field(default=3.0, ge=0)


def _default_bases() -> list[BasisParams]:
    table = [
        ((5.0, 5.0), 1.25, 4.167, 1.2),
        ((3.0, 4.0), 1.25, 4.167, 1.8),
        ((2.0, 1.5), 1.50, 2.5, 1.0),
        ((8.0, 8.0), 1.75, 6.667, 1.2),
        ((8.0, 1.5), 1.25, 3.333, 1.5),
        ((1.0, 1.0), 1.25, 3.333, 1.1),
        ((1.0, 9.0), 2.50, 4.167, 1.4),
    ]
    return [
        BasisParams(centre_m=c, length_scale_m=s, amplitude=k, multiplier=m) for c, s, k, m in table
    ]


class SynthesizeParams(Section):
    seed: int = Field(default=20240521, ge=0)
    grid: GridParams = GridParams()
    bases: list[BasisParams] = Field(default_factory=_default_bases, min_length=1)
    weights: WeightProcessParams = WeightProcessParams()
    pixel_noise: PixelNoiseParams = PixelNoiseParams()
    chunk_days: int = Field(default=64, ge=1, le=100000)
    example_days: list[MonthDay] = ["04-01", "06-15", "08-01", "10-15"]


# --- prediction ---------------------------------------------------------------------------------
class SequenceParams(Section):
    alpha: int = Field(default=15, ge=1, le=120, description="input frames = output frames")
    deltas: list[int] = Field(default=[1, 4], min_length=1, description="strides (days)")
    condition: Literal["climatology", "none"] = "climatology"

    @field_validator("deltas")
    @classmethod
    def _distinct_positive(cls, deltas: list[int]) -> list[int]:
        if any(delta < 1 for delta in deltas) or len(set(deltas)) != len(deltas):
            raise ValueError("deltas must be distinct integers >= 1")
        return deltas


class LoopParams(Section):
    seed: int = Field(default=7, ge=0)
    crop: int = Field(default=32, ge=4, description="training window side (px)")
    max_epochs: int = Field(default=40, ge=1)
    patience: int = Field(default=10, ge=1)
    batch_size: int = Field(default=16, ge=1)
    batches_per_epoch: int = Field(default=50, ge=1)
    validation_batches: int = Field(default=8, ge=1)
    learning_rate: float = Field(default=2e-3, gt=0)
    weight_decay: float = Field(default=1e-2, ge=0)
    gradient_clip: float = Field(default=1.0, gt=0)
    threads: int = Field(default=2, ge=1, description="torch CPU threads")


class LoopOverrides(Section):
    """Per-model changes to train.loop (a slow model may get fewer batches per epoch)."""

    crop: int | None = Field(default=None, ge=4)
    max_epochs: int | None = Field(default=None, ge=1)
    patience: int | None = Field(default=None, ge=1)
    batch_size: int | None = Field(default=None, ge=1)
    batches_per_epoch: int | None = Field(default=None, ge=1)
    validation_batches: int | None = Field(default=None, ge=1)
    learning_rate: float | None = Field(default=None, gt=0)


class ConvLSTMUNetParams(Section):
    channels: list[int] = Field(default=[32, 64, 128], min_length=1)
    encoder_layers: int = Field(default=2, ge=1)
    decoder_layers: int = Field(default=2, ge=1)
    dropout: float = Field(default=0.4, ge=0, lt=1)
    climatology_anchor: bool = False
    level_branch: int = Field(default=0, ge=0, description="field-level MLP width; 0: none")
    loop: LoopOverrides = LoopOverrides()


class SimVPParams(Section):
    patch: int = Field(default=4, ge=1)
    hidden: int = Field(default=64, ge=1)
    blocks: int = Field(default=4, ge=1)
    kernel: int = Field(default=5, ge=1)
    dropout: float = Field(default=0.4, ge=0, lt=1)
    climatology_anchor: bool = False
    level_branch: int = Field(default=0, ge=0, description="field-level MLP width; 0: none")
    loop: LoopOverrides = LoopOverrides()


class TrainParams(Section):
    models: list[Literal["convlstm_unet", "simvp"]] = Field(
        default=["convlstm_unet", "simvp"], min_length=1)
    loop: LoopParams = LoopParams()
    convlstm_unet: ConvLSTMUNetParams = ConvLSTMUNetParams()
    simvp: SimVPParams = SimVPParams()

    def hyperparameters(self, model: str) -> dict[str, object]:
        """The architecture's keyword arguments (`train.<model>` without its `loop`)."""
        return getattr(self, model).model_dump(exclude={"loop"})

    def loop_for(self, model: str) -> LoopParams:
        """train.loop with the model's own overrides applied."""
        overrides = getattr(self, model).loop.model_dump(exclude_none=True)
        return self.loop.model_copy(update=overrides)


class TilingParams(Section):
    tile: int = Field(default=32, ge=4)
    stride: int = Field(default=16, ge=1)
    pad: int = Field(default=16, ge=0)

    @model_validator(mode="after")
    def _stride_within_tile(self) -> TilingParams:
        if self.stride > self.tile:
            raise ValueError(f"stride ({self.stride}) must not exceed tile ({self.tile})")
        return self


class CalibrationParams(Section):
    level: float = Field(default=0.9, gt=0, lt=1, description="interval matched on validation")
    forecast_every_days: int = Field(default=14, ge=1)
    max_pixels: int = Field(default=200_000, ge=100, description="pixels sampled per delta")


class EvaluateParams(Section):
    mc_samples: int = Field(default=500, ge=2, description="K stochastic passes (paper: 500)")
    mc_chunk: int = Field(default=32, ge=1, description="passes batched together (memory)")
    forecast_every_days: int = Field(default=1, ge=1, description="test forecast start spacing")
    tiling: TilingParams | None = None
    calibration: CalibrationParams = CalibrationParams()
    map_leads: list[int] = Field(default=[5, 15], min_length=1)
    scatter_pixels: int = Field(default=20_000, ge=100)
    seed: int = Field(default=11, ge=0)


# --- perception ---------------------------------------------------------------------------------
class RangeParams(Section):
    min_range_m: float = Field(default=0.9, ge=0)
    max_range_m: float = Field(default=100.0, gt=0)
    drop_probability: float = Field(default=0.0, ge=0, lt=1, description="returns lost at random")


class PaperSensorParams(RangeParams):
    """The `paper` sensor: 512 x 8 beams over +-15 deg looking down, teleported over a grid."""

    mode: Literal["paper"] = "paper"
    horizontal_beams: int = Field(default=512, ge=1)
    vertical_beams: int = Field(default=8, ge=1)
    half_fov_deg: float = Field(default=15.0, gt=0, lt=90)
    grid_spacing_m: float = Field(default=0.3, gt=0)
    height_m: float = Field(default=2.0, gt=0)
    noise_m: float = Field(default=0.004, ge=0, description="range noise sigma (paper: 4 mm)")


class Vlp16SensorParams(RangeParams):
    """A VLP-16 mounted pushbroom, flown along a lawnmower path."""

    mode: Literal["vlp16"]
    channels: int = Field(default=16, ge=1)
    lowest_deg: float = Field(default=-15.0, ge=-90, le=90)
    highest_deg: float = Field(default=15.0, ge=-90, le=90)
    rotation_hz: float = Field(default=10.0, gt=0, description="VLP-16: 5-20 Hz")
    azimuth_step_deg: float = Field(default=0.2, gt=0, description="VLP-16: 0.1-0.4 deg")
    speed_m_s: float = Field(default=1.0, gt=0)
    height_m: float = Field(default=2.0, gt=0)
    lane_spacing_m: float = Field(default=1.0, gt=0)
    overshoot_m: float = Field(default=1.0, ge=0)
    noise_m: float = Field(default=0.015, ge=0, description="VLP-16: +-3 cm accuracy")

    @model_validator(mode="after")
    def _channels_span(self) -> Vlp16SensorParams:
        if self.highest_deg < self.lowest_deg:
            raise ValueError("highest_deg must not be below lowest_deg")
        return self


class LidarParams(Section):
    origin: MonthDay = Field(default="07-01", description="last flown day, MM-DD of the test year")
    deltas: list[int] = Field(default=[1, 4], min_length=1,
                              description="fly the alpha input days of a forecast per stride")
    plants: int = Field(default=25_000, ge=1)
    seed: int = Field(default=5, ge=0)
    gap_fraction: float | None = Field(default=0.15, gt=0, lt=1,
                                       description="blade widths calibrated to this canopy gap")
    margin_m: float = Field(default=1.5, gt=0, description="mowed ring around the plot")
    ring: Literal["bare", "mowed"] = "bare"
    ring_height_m: float = Field(default=0.03, gt=0, description="grass height of a mowed ring")
    tilt_deg: float = Field(default=0.0, ge=0, lt=30)
    sensor: PaperSensorParams | Vlp16SensorParams = Field(default=PaperSensorParams(),
                                                          discriminator="mode")
    format: Literal["laz", "las", "ply"] = "laz"

    @field_validator("deltas")
    @classmethod
    def _positive_deltas(cls, deltas: list[int]) -> list[int]:
        if any(d < 1 for d in deltas) or len(set(deltas)) != len(deltas):
            raise ValueError("deltas must be distinct positive day strides")
        return deltas


class PredictionFromCloudsParams(Section):
    mc_samples: int = Field(default=10, ge=2, description="MC dropout passes per forecast")
    mc_chunk: int = Field(default=4, ge=1)
    seed: int = Field(default=13, ge=0)


class PerceiveParams(Section):
    input_dir: str = "data/lidar"
    statistics: list[Literal["max"] | float] = ["max", 99.5, 99.0, 95.0]
    fit: Literal["least_squares", "orthogonal", "ransac", "cloth"] = "least_squares"
    crop_margin_m: float = Field(default=1.0, gt=0)
    ground_sigmas: float | None = Field(default=4.0, ge=0)
    max_las_scale_m: float = Field(default=0.001, gt=0)
    percentiles: list[float] = [50.0, 75.0, 90.0, 95.0, 99.0, 99.5, 99.9]
    growth_deltas: list[int] = [1, 4]
    prediction: PredictionFromCloudsParams = PredictionFromCloudsParams()


# --- planning -----------------------------------------------------------------------------------
PlanPolicy = Literal["intermittent", "intermittent_submodular", "heuristic", "random", "lawnmower"]


class PlanBudgetParams(Section):
    days: list[int] = Field(default=[5, 12], min_length=2, max_length=2,
                            description="l drawn uniformly from this inclusive range")
    per_day: list[int] = Field(default=[4, 9, 16, 25, 36, 49, 64], min_length=1,
                               description="l_t drawn from these")

    @model_validator(mode="after")
    def _positive(self) -> PlanBudgetParams:
        if not 1 <= self.days[0] <= self.days[1]:
            raise ValueError("days must be [low, high] with 1 <= low <= high")
        if min(self.per_day) < 1:
            raise ValueError("per_day budgets must be at least 1")
        return self


class PlanRobotParams(Section):
    noise_mm: list[float] = Field(default=[2.0, 8.0], min_length=2, max_length=2,
                                  description="sensing noise drawn uniformly from this range")
    cost: list[float] = Field(default=[0.5, 1.5], min_length=2, max_length=2,
                              description="cost weights drawn uniformly from this range")

    @model_validator(mode="after")
    def _ranges(self) -> PlanRobotParams:
        if not (0 <= self.noise_mm[0] <= self.noise_mm[1] and 0 < self.cost[0] <= self.cost[1]):
            raise ValueError("noise_mm and cost must be [low, high] ranges (noise >= 0, cost > 0)")
        return self


class PaperObjectiveParams(Section):
    w1: list[float] = Field(default=[5.0, 10.0], min_length=1, description="waiting penalties")
    w2: float = 0.1
    w3: float = 1.0
    distance_floor_m: float = Field(default=0.1, gt=0)
    variance_scale_mm: float = Field(default=10.0, gt=0, description="variance in cm^2")


class VarianceReductionParams(Section):
    footprint_m: float = Field(default=1.0, gt=0)
    tau_days: float = Field(default=3.0, gt=0)
    reference_mm: float = Field(default=10.0, gt=0, description="spread for robot quality")
    emphasis_days: float | None = Field(default=3.0, gt=0,
                                        description="weight days towards the horizon end")


class UpdateParams(Section):
    footprint_cells: int = Field(default=1, ge=0, description="measurement window half-width")
    length_m: float = Field(default=1.0, gt=0, description="residual correlation length")
    tau_days: float = Field(default=3.0, gt=0, description="residual correlation time")
    leads: int = Field(default=10, ge=1, description="predicted steps scored after the horizon")


class BudgetCurveParams(Section):
    per_day: int = Field(default=16, ge=1)
    days: list[int] = Field(default=[2, 4, 6, 8, 10, 12], min_length=2)
    instances: int = Field(default=5, ge=1)


class PlanParams(Section):
    model: Literal["convlstm_unet", "simvp"] = "simvp"
    delta: int = Field(default=1, ge=1, description="the trained stride forecasting the horizon")
    trials: int = Field(default=50, ge=1)
    seed: int = Field(default=21, ge=0)
    mc_samples: int = Field(default=10, ge=2)
    policies: list[PlanPolicy] = Field(
        default=["intermittent", "intermittent_submodular", "heuristic", "random", "lawnmower"],
        min_length=1)
    budget: PlanBudgetParams = PlanBudgetParams()
    robots: PlanRobotParams = PlanRobotParams()
    paper: PaperObjectiveParams = PaperObjectiveParams()
    variance_reduction: VarianceReductionParams = VarianceReductionParams()
    update: UpdateParams = UpdateParams()
    budget_curve: BudgetCurveParams = BudgetCurveParams()
    runner: Literal["prefect", "local"] = Field(
        default="prefect", description="trials as Prefect tasks, or a plain process pool")
    workers: int = Field(default=2, ge=1)


# --- mlflow -------------------------------------------------------------------------------------
class TrackingParams(Section):
    experiment: str = Field(default="pasture", min_length=1)


class Params(Section):
    weather: WeatherParams = WeatherParams()
    growth: GrowthParams = GrowthParams()
    height: HeightParams = HeightParams()
    synthesize: SynthesizeParams = SynthesizeParams()
    sequences: SequenceParams = SequenceParams()
    train: TrainParams = TrainParams()
    evaluate: EvaluateParams = EvaluateParams()
    lidar: LidarParams = LidarParams()
    perceive: PerceiveParams = PerceiveParams()
    plan: PlanParams = PlanParams()
    tracking: TrackingParams = TrackingParams()

    @model_validator(mode="after")
    def _anchor_needs_climatology(self) -> Params:
        for model in self.train.models:
            if (getattr(self.train, model).climatology_anchor
                    and self.sequences.condition != "climatology"):
                raise ValueError(f"train.{model}.climatology_anchor needs "
                                 "sequences.condition: climatology")
        return self

    @model_validator(mode="after")
    def _plan_uses_a_trained_model(self) -> Params:
        if self.plan.model not in self.train.models or self.plan.delta not in self.sequences.deltas:
            raise ValueError(f"plan.model {self.plan.model!r} at plan.delta {self.plan.delta} is "
                             f"not trained (train.models {self.train.models}, sequences.deltas "
                             f"{self.sequences.deltas})")
        return self


class ParamsError(ValueError):
    """params.yaml does not match the schema; the message lists every offending key."""


def _describe(error: dict) -> str:
    key = ".".join(str(part) for part in error["loc"])
    kind = error["type"]
    if kind == "extra_forbidden":
        return f"{key}: unknown key"
    if kind == "missing":
        return f"{key}: required key is missing"
    given = error.get("input")
    shown = repr(given) if not isinstance(given, (dict, list)) or len(str(given)) < 60 else "..."
    return f"{key}: {error['msg']} (got {shown})"


def parse_params(data: object, source: str = str(PARAMS_FILE)) -> Params:
    """Validate already-loaded YAML data; `ParamsError` names each bad key."""
    if data is None:
        data = {}
    try:
        params = Params.model_validate(data)
    except ValidationError as exc:
        problems = "\n".join(f"  - {_describe(error)}" for error in exc.errors())
        allowed = ", ".join(Params.model_fields)
        raise ParamsError(
            f"{source} is invalid:\n{problems}\n(top-level sections allowed: {allowed})"
        ) from None
    return params


def load_params(path: Path = PARAMS_FILE) -> Params:
    """Read and validate params.yaml."""
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ParamsError(f"{path} not found (run from the repository root)") from None
    except yaml.YAMLError as exc:
        raise ParamsError(f"{path} is not valid YAML: {exc}") from None
    return parse_params(data, str(path))


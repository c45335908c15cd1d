"""The typed schema of params.yaml, validated at every stage start.

Each stage reads only its own section, but the whole file is validated so that a typo anywhere
(an unknown key, a wrong type, a value out of range) stops the pipeline with a message naming
the key and what is allowed.

params.yaml is the default profile and the one source of every value it sets: the schema says
what is allowed, and gives defaults only where params.yaml has no place for a value (the
`vlp16` sensor's settings, the optional tiling). Method names are read from the domain's light
name tables (`pasture.registry`): this module imports no domain mathematics, so every stage can
validate the whole file without depending on code it does not run. Domain configs are built
from these sections by `adapters.settings`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from adapters.catalog import MANAGEMENT_DIR, PARAMS_FILE
from pasture.gp import MIN_POINTS
from pasture.history import lingra_parameters
from pasture.registry import (
    GROUND_FITS,
    HEIGHT_RELATIONS,
    KERNELS,
    MODELS,
    POLICIES,
    POLICY_OBJECTIVES,
    PRIORS,
    ROUTERS,
    SCHEDULES,
    STATIONARY_SHAPES,
    TRIGGERS,
    WEATHER_REPAIRS,
)

ModelName = Literal[MODELS.names()]
PolicyName = Literal[POLICIES.names()]
RouterName = Literal[ROUTERS.names()]
ScheduleName = Literal[SCHEDULES.names()]
TriggerName = Literal[TRIGGERS]
KernelName = Literal[KERNELS.names()]
PriorName = Literal[PRIORS.names()]
GroundFitName = Literal[GROUND_FITS.names()]
HeightRelationName = Literal[HEIGHT_RELATIONS.names()]
ProductionLevel = Literal[tuple(lingra_parameters.MODEL_CLASSES)]
MonthDay = Annotated[str, Field(pattern=r"^(0[1-9]|1[0-2])-(0[1-9]|[12][0-9]|3[01])$")]


class Section(BaseModel):
    """Base of every section: unknown keys are errors; validated values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)


# --- weather ------------------------------------------------------------------------------------
class WeatherParams(Section):
    input_dir: str
    gap_fill: Literal["none", "linear"]
    max_gap_days: int = Field(ge=0, le=31)
    repair: Literal[WEATHER_REPAIRS]
    first_year: int | None = Field(ge=1800, le=2200)
    last_year: int | None = Field(ge=1800, le=2200)

    @model_validator(mode="after")
    def _years_ordered(self) -> WeatherParams:
        if self.first_year and self.last_year and self.first_year > self.last_year:
            raise ValueError(f"first_year {self.first_year} is after last_year {self.last_year}")
        return self


# --- growth -------------------------------------------------------------------------------------
class MowingParams(Section):
    dates: list[MonthDay]
    residual_kg_ha: float = Field(gt=0, le=10000)


class NitrogenParams(Section):
    dates: list[MonthDay]
    amount_kg_ha: float = Field(ge=0, le=500)
    recovery: float = Field(gt=0, le=1)


class LingraParams(Section):
    production_level: ProductionLevel
    wind_m_s: float = Field(gt=0, le=30, description="used where a file has no wind")
    elevation_m: float = Field(ge=-500, le=6000)
    angstrom_a: float = Field(gt=0, lt=1)
    angstrom_b: float = Field(gt=0, lt=1)
    co2_ppm: float = Field(gt=0, le=2000)
    crop: dict[str, float | list[float]]
    soil: dict[str, float | list[float]]
    site: dict[str, float | list[float]]
    mowing: MowingParams
    nitrogen: NitrogenParams
    @model_validator(mode="after")
    def _known_model_parameters(self) -> LingraParams:
        # pcse silently ignores parameters it does not know: a typo would change nothing.
        defaults = lingra_parameters
        known = {
            "crop": {**defaults.DEFAULT_CROP, **defaults.DEFAULT_CROP_NITROGEN},
            "soil": defaults.DEFAULT_SOIL,
            "site": {**defaults.DEFAULT_SITE, **defaults.DEFAULT_SITE_NITROGEN},
        }
        for group, names in known.items():
            unknown = sorted(set(getattr(self, group)) - set(names))
            if unknown:
                raise ValueError(
                    f"unknown LINGRA {group} parameters {unknown} in growth.lingra.{group}; "
                    f"known: {sorted(names)}"
                )
        return self


class GrowthCalibrationParams(Section):
    """The candidates the site-held-out calibration chooses among: every combination."""

    residual_kg_ha: list[Annotated[float, Field(gt=0, le=10000)]] = Field(min_length=1)
    crop: dict[str, list[float]] = Field(description="LINGRA crop parameter -> its values")

    @field_validator("crop")
    @classmethod
    def _known_crop_parameters(cls, value: dict[str, list[float]]) -> dict[str, list[float]]:
        unknown = sorted(set(value) - set(lingra_parameters.DEFAULT_CROP))
        if unknown:
            raise ValueError(f"{unknown} are not LINGRA crop parameters "
                             "(pasture/history/lingra_parameters.py DEFAULT_CROP)")
        if any(not values for values in value.values()):
            raise ValueError("every crop parameter gives at least one value")
        return value


class ValidationForecastParams(Section):
    members: int = Field(ge=1, le=20, description="years of the site's weather, nearest first")
    leads_days: list[Annotated[int, Field(ge=1, le=120)]] = Field(min_length=1)


class ValidateGrowthParams(Section):
    experiments: str = Field(description="a folder or .tar.xz of pcse experiment files")
    repair: Literal[WEATHER_REPAIRS]
    limit: int | None = Field(ge=1, description="the first n experiments (null: all)")
    workers: int = Field(ge=1, description="experiment processes (1: in the stage's own)")
    calibration: GrowthCalibrationParams
    forecast: ValidationForecastParams


class ApsimColumns(Section):
    date: str
    green_dm_kg_ha: str
    harvested_kg_ha: str | None
    lai: str | None
    soil_water: str | None
    site: str | None


class ApsimParams(Section):
    path: str
    table: str = Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")
    checkpoint: str = Field(min_length=1)
    columns: ApsimColumns


class GrowthParams(Section):
    backend: Literal["lingra", "apsim"]
    lingra: LingraParams
    apsim: ApsimParams
    management: str | None = Field(description="a farm's management table, a CSV under "
                                   f"{MANAGEMENT_DIR}/ (adapters/management.py); null: the "
                                   "lingra's mowing and nitrogen calendar every year")

    @field_validator("management")
    @classmethod
    def _tracked_table(cls, value: str | None) -> str | None:
        # dvc.yaml's growth stage depends on the folder: a table elsewhere would not rerun it
        if value is not None and Path(value).parent != MANAGEMENT_DIR:
            raise ValueError(f"{value!r}: keep the management table in {MANAGEMENT_DIR}/, the "
                             "folder the growth stage depends on")
        return value


# --- height -------------------------------------------------------------------------------------
class AgPastureHeightParams(Section):
    h_min_mm: float = Field(ge=0)
    h_max_mm: float = Field(gt=0)
    mass_for_max_kg_ha: float = Field(gt=0)
    exponent: float = Field(gt=1)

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
    validation_years: int = Field(ge=0)
    test_years: int = Field(ge=1)


class HeightParams(Section):
    relation: HeightRelationName
    agpasture: AgPastureHeightParams
    linear: LinearHeightParams | None
    split: SplitParams
    growing_season_months: list[int]
    winter_months: list[int]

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
    rows: int = Field(ge=2, le=4096, description="cells along x (first axis)")
    cols: int = Field(ge=2, le=4096, description="cells along y (second axis)")
    extent_x_m: float = Field(gt=0)
    extent_y_m: float = Field(gt=0)


class BasisParams(Section):
    centre_m: tuple[float, float]
    length_scale_m: float = Field(gt=0)
    amplitude: float = Field(gt=0)
    multiplier: float = Field(gt=0)


class WeightProcessParams(Section):
    variance: float = Field(gt=0)
    length_scale_days: float = Field(gt=0, le=3650)


class PixelNoiseParams(Section):
    mean_mm: float
    std_mm: float = Field(ge=0)


class CropEnsembleParams(Section):
    soil_water_bandwidth: float | None = Field(
        gt=0, description="member weights by soil water on the origin day: the kernel's width "
        "in the members' spread; null: members weigh the same")


class SynthesizeParams(Section):
    seed: int = Field(ge=0)
    grid: GridParams
    bases: list[BasisParams] = Field(min_length=1)
    weights: WeightProcessParams
    pixel_noise: PixelNoiseParams
    chunk_days: int = Field(ge=1, le=100000)
    example_days: list[MonthDay]


# --- prediction ---------------------------------------------------------------------------------
Condition = Literal["climatology", "crop_ensemble", "none"]


class SequenceParams(Section):
    alpha: int = Field(ge=1, le=120, description="input frames = output frames")
    deltas: list[int] = Field(min_length=1, description="strides (days)")
    condition: Condition = Field(description="every model's conditioning unless its own "
                                 "train.<model>.condition says otherwise")

    @field_validator("deltas")
    @classmethod
    def _distinct_positive(cls, deltas: list[int]) -> list[int]:
        if any(delta < 1 for delta in deltas) or len(set(deltas)) != len(deltas):
            raise ValueError("deltas must be distinct integers >= 1")
        return deltas


class LoopParams(Section):
    seed: int = Field(ge=0)
    crop: int = Field(ge=4, description="training window side (px)")
    max_epochs: int = Field(ge=1)
    patience: int = Field(ge=1)
    batch_size: int = Field(ge=1)
    batches_per_epoch: int = Field(ge=1)
    validation_batches: int = Field(ge=1)
    learning_rate: float = Field(gt=0)
    weight_decay: float = Field(ge=0)
    gradient_clip: float = Field(gt=0)
    threads: int = Field(ge=1, description="torch CPU threads")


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
    channels: list[int] = Field(min_length=1)
    encoder_layers: int = Field(ge=1)
    decoder_layers: int = Field(ge=1)
    dropout: float = Field(ge=0, lt=1)
    climatology_anchor: bool
    condition: Condition | None = None
    level_branch: int = Field(ge=0, description="field-level MLP width; 0: none")
    loop: LoopOverrides


class SimVPParams(Section):
    patch: int = Field(ge=1)
    hidden: int = Field(ge=1)
    blocks: int = Field(ge=1)
    kernel: int = Field(ge=1)
    dropout: float = Field(ge=0, lt=1)
    climatology_anchor: bool
    condition: Condition | None = None
    level_branch: int = Field(ge=0, description="field-level MLP width; 0: none")
    loop: LoopOverrides


class TrainParams(Section):
    models: list[ModelName] = Field(min_length=1)
    loop: LoopParams
    convlstm_unet: ConvLSTMUNetParams
    simvp: SimVPParams

    def hyperparameters(self, model: str) -> dict[str, object]:
        """The architecture's keyword arguments (`train.<model>` without its `loop` and
        `condition`)."""
        return getattr(self, model).model_dump(exclude={"loop", "condition"})

    def condition_for(self, model: str, default: str) -> str:
        """The model's own `condition`, else `default` (sequences.condition)."""
        return getattr(self, model).condition or default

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
    level: float = Field(gt=0, lt=1, description="interval matched on validation")
    forecast_every_days: int = Field(ge=1)
    max_pixels: int = Field(ge=100, description="pixels sampled per delta")
    pattern_every_days: int = Field(ge=1, description="training sequence spacing of the "
                                    "field's pattern spread")


class EvaluateParams(Section):
    mc_samples: int = Field(ge=2, description="K stochastic passes (paper: 500)")
    mc_chunk: int = Field(ge=1, description="passes batched together (memory)")
    forecast_every_days: int = Field(ge=1, description="test forecast start spacing")
    gp_every_forecasts: int = Field(ge=1, description="the GP forecasters' share of the test "
                                    "forecasts: every n-th")
    tiling: TilingParams | None
    calibration: CalibrationParams
    bootstrap_draws: int = Field(ge=100, description="moving-block bootstrap resamples")
    map_leads: list[int] = Field(min_length=1)
    scatter_pixels: int = Field(ge=100)
    seed: int = Field(ge=0)
    workers: int = Field(ge=1, description="forecast processes, one torch thread each (1: in "
                         "the stage's own)")


# --- perception ---------------------------------------------------------------------------------
class ErrorSourceParams(Section):
    """What a field flight adds to range noise (all 0: the ideal sensor)."""

    trajectory_sigma_m: float = Field(ge=0, description="GNSS/INS position error, a few cm")
    attitude_sigma_deg: float = Field(ge=0, description="roll and pitch error, about 0.1 deg")
    drift_length_m: float = Field(gt=0, description="flight path over which both decorrelate")
    wind_sway_m: float = Field(ge=0, description="sideways shift of canopy returns (sigma)")
    second_return_share: float = Field(ge=0, le=1, description="canopy hits that also return "
                                       "from further along the beam")


class RangeParams(ErrorSourceParams):
    min_range_m: float = Field(ge=0)
    max_range_m: float = Field(gt=0)
    drop_probability: float = Field(ge=0, lt=1, description="returns lost at random")


class PaperSensorParams(RangeParams):
    """The `paper` sensor: 512 x 8 beams over +-15 deg looking down, teleported over a grid."""

    mode: Literal["paper"]
    horizontal_beams: int = Field(ge=1)
    vertical_beams: int = Field(ge=1)
    half_fov_deg: float = Field(gt=0, lt=90)
    grid_spacing_m: float = Field(gt=0)
    height_m: float = Field(gt=0)
    noise_m: float = Field(ge=0, description="range noise sigma (paper: 4 mm)")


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
    noise_m: float = Field(default=0.03, ge=0, description="VLP-16: +-3 cm accuracy")
    min_range_m: float = Field(default=0.9, ge=0)
    max_range_m: float = Field(default=100.0, gt=0)
    drop_probability: float = Field(default=0.0, ge=0, lt=1, description="returns lost at random")
    # a field flight's error sources (a post-processed GNSS/INS, a light wind)
    trajectory_sigma_m: float = Field(default=0.02, ge=0)
    attitude_sigma_deg: float = Field(default=0.1, ge=0)
    drift_length_m: float = Field(default=60.0, gt=0)
    wind_sway_m: float = Field(default=0.02, ge=0)
    second_return_share: float = Field(default=0.3, ge=0, le=1)

    @model_validator(mode="after")
    def _channels_span(self) -> Vlp16SensorParams:
        if self.highest_deg < self.lowest_deg:
            raise ValueError("highest_deg must not be below lowest_deg")
        return self


class LidarParams(Section):
    origin: MonthDay = Field(description="last flown day, MM-DD of the test year")
    deltas: list[int] = Field(min_length=1,
                              description="fly the alpha input days of a forecast per stride")
    plants: int = Field(ge=1)
    seed: int = Field(ge=0)
    gap_fraction: float | None = Field(gt=0, lt=1,
                                       description="blade widths calibrated to this canopy gap")
    margin_m: float = Field(gt=0, description="mowed ring around the plot")
    ring: Literal["bare", "mowed"]
    ring_height_m: float = Field(gt=0, description="grass height of a mowed ring")
    tilt_deg: float = Field(ge=0, lt=30)
    sensor: PaperSensorParams | Vlp16SensorParams = Field(discriminator="mode")
    format: Literal["laz", "las", "ply"]
    workers: int = Field(ge=1, description="flight processes (1: in the stage's own)")

    @field_validator("deltas")
    @classmethod
    def _positive_deltas(cls, deltas: list[int]) -> list[int]:
        if any(d < 1 for d in deltas) or len(set(deltas)) != len(deltas):
            raise ValueError("deltas must be distinct positive day strides")
        return deltas


class PredictionFromCloudsParams(Section):
    mc_samples: int = Field(ge=2, description="MC dropout passes per forecast")
    mc_chunk: int = Field(ge=1)
    seed: int = Field(ge=0)


class PlotParams(Section):
    origin_m: list[float] = Field(min_length=2, max_length=2)
    rotation_deg: float = Field(ge=-360, le=360)
    outline: str | None
    crs: str | None


class QualityParams(Section):
    max_tilt_deg: float = Field(gt=0, le=90)
    min_perimeter_points: int = Field(ge=0)
    min_perimeter_spread: float = Field(ge=0)
    min_kept_share: float = Field(ge=0, le=1)
    max_bare_share: float = Field(ge=0, le=1)
    min_occupied_share: float = Field(ge=0, le=1)
    max_gap_m: float = Field(ge=0)
    max_ground_residual_mm: float = Field(gt=0)


class ClothParams(Section):
    resolution_m: float = Field(gt=0, description="cloth particle spacing")
    rigidness: Literal[1, 2, 3] = Field(description="1 steep, 2 rolling, 3 flat terrain")
    class_threshold_m: float = Field(gt=0, description="points this close to the cloth are ground")
    iterations: int = Field(ge=1)
    node_m: float = Field(gt=0, description="spacing of the ground surface's nodes")
    thinning_m: float = Field(gt=0, description="the cloth rests on the lowest point per square")


class PaddockGridParams(Section):
    cell_m: float = Field(gt=0)
    extent_m: list[float] | None = Field(min_length=2, max_length=2, description=(
        "x (map rows) and y sides; null: the sides of perceive.plot.outline"))

    @field_validator("extent_m")
    @classmethod
    def _positive_extent(cls, extent: list[float] | None) -> list[float] | None:
        if extent is not None and min(extent) <= 0:
            raise ValueError("extent_m sides must be positive")
        return extent


class PerceiveParams(Section):
    input_dir: str
    plot: PlotParams
    grid: PaddockGridParams | None = Field(description="null: the synthesised field's grid")
    statistics: list[Literal["max", "max_denoised"] | float] = Field(min_length=1)
    fit: GroundFitName
    cloth: ClothParams
    crop_margin_m: float = Field(gt=0)
    ground_sigmas: float | None = Field(ge=0)
    bare_sigmas: float = Field(ge=0, description="a cell whose highest return is less than "
                               "this many noise sigmas above the noise's own maximum is bare")
    max_las_scale_m: float = Field(gt=0)
    max_points: int = Field(ge=1)
    read_timeout_s: float = Field(gt=0)
    quality: QualityParams
    on_bad_flight: Literal["refuse", "flag"]
    percentiles: list[float]
    growth_deltas: list[int]
    prediction: PredictionFromCloudsParams


# --- planning -----------------------------------------------------------------------------------
class PlanBudgetParams(Section):
    days: list[int] = Field(min_length=2, max_length=2,
                            description="l drawn uniformly from this inclusive range")
    per_day: list[int] = Field(min_length=1, description="l_t drawn from these")

    @model_validator(mode="after")
    def _positive(self) -> PlanBudgetParams:
        if not 1 <= self.days[0] <= self.days[1]:
            raise ValueError("days must be [low, high] with 1 <= low <= high")
        if min(self.per_day) < 1:
            raise ValueError("per_day budgets must be at least 1")
        return self


class PlanRobotParams(Section):
    noise_mm: list[float] = Field(min_length=2, max_length=2,
                                  description="sensing noise drawn uniformly from this range")
    cost: list[float] = Field(min_length=2, max_length=2,
                              description="cost weights drawn uniformly from this range")

    @model_validator(mode="after")
    def _ranges(self) -> PlanRobotParams:
        if not (0 <= self.noise_mm[0] <= self.noise_mm[1] and 0 < self.cost[0] <= self.cost[1]):
            raise ValueError("noise_mm and cost must be [low, high] ranges (noise >= 0, cost > 0)")
        return self


class PaperObjectiveParams(Section):
    w1: list[float] = Field(min_length=1, description="waiting penalties")
    w2: float
    w3: float
    distance_floor_m: float = Field(gt=0)
    variance_scale_mm: float = Field(gt=0, description="variance in cm^2")


class VarianceReductionParams(Section):
    footprint_m: float = Field(gt=0)
    tau_days: float = Field(gt=0)
    reference_mm: float = Field(gt=0, description="spread for robot quality")
    emphasis_days: float | None = Field(gt=0, description="weight days towards the horizon end")


class KrigingParams(Section):
    length_m: float = Field(gt=0, description="residual correlation length")
    tau_days: float = Field(gt=0, description="residual correlation time")
    level_share: float = Field(ge=0, lt=1, description="field-level share of the residual")


class UpdateParams(KrigingParams):
    footprint_cells: int = Field(ge=0, description="measurement window half-width")
    leads: int = Field(ge=1, description="predicted steps scored after the horizon")


class BudgetCurveParams(Section):
    per_day: int = Field(ge=1)
    days: list[int] = Field(min_length=2)
    instances: int = Field(ge=1)


PLAN_OBJECTIVES = ("paper", "variance_reduction")   # objectives the plan section configures


class FlightParams(Section):
    router: RouterName
    fallback: RouterName | None = Field(description="router of a tour the router fails on "
                                        "(None: the failure is an error)")
    speed_m_s: float = Field(gt=0, description="cruise speed between picks")
    hover_s: float = Field(ge=0, description="hover at each pick to measure")
    battery_s: float = Field(gt=0, description="flight time a battery gives, reserve taken off")
    height_m: float = Field(gt=0, description="flight height above the launch point")
    launch_m: tuple[float, float] = Field(description="launch point in plot metres (x along "
                                          "rows, y along columns from the plot corner)")
    launch_points: str | None = Field(description="GeoJSON of launch Points (WGS 84; a "
                                      "`robot` property: that robot's) over launch_m")


class PlanParams(Section):
    model: ModelName
    delta: int = Field(ge=1, description="the trained stride forecasting the horizon")
    trials: int = Field(ge=1)
    seed: int = Field(ge=0)
    mc_samples: int = Field(ge=2)
    policies: list[PolicyName] = Field(min_length=1)
    budget: PlanBudgetParams
    robots: PlanRobotParams
    paper: PaperObjectiveParams
    variance_reduction: VarianceReductionParams
    update: UpdateParams
    budget_curve: BudgetCurveParams
    workers: int = Field(ge=1, description="trial processes (1: in the stage's own)")

    @field_validator("policies")
    @classmethod
    def _objectives_configured(cls, policies: list[str]) -> list[str]:
        for name in policies:
            if POLICY_OBJECTIVES[name] not in PLAN_OBJECTIVES:
                raise ValueError(f"policy {name!r} plans on {POLICY_OBJECTIVES[name]!r}, "
                                 "which needs a fitted GP: the `gp` stage runs it "
                                 "(gp.comparison.placements)")
        return policies


# --- Gaussian process + mutual information ------------------------------------------------------
StationaryShape = Literal[STATIONARY_SHAPES]
MaternShape = Literal[tuple(shape for shape in STATIONARY_SHAPES if shape.startswith("matern"))]


class PaperKernelOptions(Section):
    """The paper's SE(x, y) + linear(t) + noise takes no options."""


class ProductKernelOptions(Section):
    """s k(x) k(y) Matern(t) + noise: the shapes of its factors (unset: the kernel's own)."""

    spatial: StationaryShape | None = None
    temporal: MaternShape | None = None


#: Each kernel's options, checked here without building the kernel (its keyword arguments: a
#: test compares them with the kernel functions' signatures).
KERNEL_OPTIONS: dict[str, type[Section]] = {"paper": PaperKernelOptions,
                                           "product": ProductKernelOptions}


class GPFitParams(Section):
    forecasts: int = Field(ge=1, description="validation windows the fit sums over")
    max_iterations: int = Field(ge=1)
    seed: int = Field(ge=0)


class DenseCheckParams(Section):
    side: int = Field(ge=2, description="lattice side of the dense reference grid")
    per_day: int = Field(ge=1)
    days: int = Field(ge=1)
    locations: int = Field(ge=1, description="cells whose gains are checked densely")


class GPComparisonParams(Section):
    kernel: KernelName
    trials: int = Field(ge=1, description="the first n of the plan stage's trials")
    placements: list[PolicyName] = Field(min_length=1)
    example_trial: int = Field(ge=0)
    workers: int = Field(ge=1)
    dense_check: DenseCheckParams


class GPParams(Section):
    kernels: dict[KernelName, dict[str, str]] = Field(min_length=1)
    prior: PriorName
    points: int = Field(ge=MIN_POINTS, description="training pixels per forecast")
    fit: GPFitParams
    comparison: GPComparisonParams

    @field_validator("kernels")
    @classmethod
    def _known_options(cls, kernels: dict[str, dict[str, str]]) -> dict[str, dict[str, str]]:
        for name, options in kernels.items():
            try:
                KERNEL_OPTIONS[name].model_validate(options)
            except ValidationError as exc:
                problems = "; ".join(_describe(error) for error in exc.errors())
                raise ValueError(f"kernel {name!r} with options {options}: {problems}") from None
        return kernels

    @model_validator(mode="after")
    def _comparison_kernel_fitted(self) -> GPParams:
        if self.comparison.kernel not in self.kernels:
            raise ValueError(f"comparison.kernel {self.comparison.kernel!r} is not among the "
                             f"fitted kernels {list(self.kernels)}")
        return self


# --- mlflow -------------------------------------------------------------------------------------
# --- Monitoring: the closed-loop season and the monitoring flow ---------------------------------
class SeasonParams(Section):
    model: ModelName
    delta: int = Field(ge=1, description="the trained stride that forecasts each day")
    start: MonthDay = Field(description="first season day, MM-DD of the first test year")
    end: MonthDay = Field(description="last season day")
    per_day: int = Field(ge=1, description="picks on a deployment day (the lattice's cells)")
    budget_days: int | None = Field(ge=1, description="deployment days of the budgeted "
                                    "schedules (null: as many as every_7_days flies)")
    schedules: list[ScheduleName] = Field(min_length=1)
    policy: PolicyName
    robot_noise_mm: float = Field(ge=0)
    mc_samples: int = Field(ge=2)
    mc_chunk: int = Field(ge=1, description="passes batched together")
    kriging: KrigingParams
    lidar_flights: int = Field(ge=0, description="adaptive's first flights flown as LiDAR")
    oracle_max_gap_days: int = Field(ge=1, description="longest wait between the hindsight "
                                     "oracle's flights (its error table's reach)")
    triggers: list[TriggerName] = Field(description="adaptive's triggered flights")
    growth_trigger_mm: float = Field(gt=0, description="the crop ensemble's forecast growth "
                                     "since the last flight that calls the growth trigger's")
    management_dates: list[MonthDay] | None = Field(
        description="the farm's cuts or grazings (MM-DD each year; null: the growth model's "
                    "mowing dates where growth.backend is lingra)")
    seeds: list[int] = Field(min_length=1, description="one season per test year and seed")
    workers: int = Field(ge=1, description="seasons played at once (one process each)")

    @field_validator("seeds")
    @classmethod
    def _distinct_seeds(cls, seeds: list[int]) -> list[int]:
        if len(set(seeds)) != len(seeds) or min(seeds) < 0:
            raise ValueError("seeds must be distinct and non-negative")
        return seeds

    @field_validator("schedules")
    @classmethod
    def _compares_with_every_7_days(cls, names: list[str]) -> list[str]:
        if "every_7_days" not in names or "adaptive" not in names:
            raise ValueError("schedules must include adaptive and every_7_days (the budget and "
                             "the days saved are measured against it)")
        return names


class MonitorSeasonParams(Section):
    start: MonthDay
    end: MonthDay


class MonitorBudgetParams(Section):
    days: int = Field(ge=0, description="deployment days over the season")
    per_day: int = Field(ge=1, description="picks on a deployment day")


class MonitorParams(Section):
    folder: str = Field(min_length=1, description="one sub-folder per pasture")
    delta: int = Field(ge=1, description="the stride of the registered model used")
    alias: str = Field(min_length=1, description="registry alias of the model used")
    season: MonitorSeasonParams
    budget: MonitorBudgetParams
    policy: PolicyName
    robot_noise_mm: float = Field(ge=0)
    robots: int | None = Field(ge=1, description="team size, sharing a day's picks on their "
                               "tours (None: per_day robots, one pick each)")
    flight_noise_mm: float = Field(gt=0, description="error of a perceived map")
    statistic: Literal["max"] | float
    mc_samples: int = Field(ge=2)
    seed: int = Field(ge=0)


DaskAddress = Annotated[str, Field(pattern=r"^(tcp|tls)://[^\s/:]+:\d{1,5}$")]


class RunnerParams(Section):
    """Where the fan-out work runs (the plan and gp trials, evaluate's forecasts): the stages'
    local process pools or a Dask cluster. No stage declares it as a DVC param: the runner
    changes where a result is computed, never the result, so changing it reruns nothing."""

    kind: Literal["local", "dask"]
    address: DaskAddress | None = Field(description="dask: a running scheduler, "
                                        "tcp://host:8786 (null: a LocalCluster per stage)")
    workers: int = Field(ge=1, description="dask LocalCluster: worker processes")
    threads_per_worker: int = Field(ge=1, description="dask LocalCluster: tasks at once in "
                                    "each worker process")

    @model_validator(mode="after")
    def _address_only_for_dask(self) -> RunnerParams:
        if self.address is not None and self.kind != "dask":
            raise ValueError(f"address {self.address!r} is read only with kind: dask (kind is "
                             f"{self.kind!r})")
        return self


class TrackingParams(Section):
    experiment: str = Field(min_length=1)


class Params(Section):
    weather: WeatherParams
    growth: GrowthParams
    validate_growth: ValidateGrowthParams
    height: HeightParams
    crop_ensemble: CropEnsembleParams
    synthesize: SynthesizeParams
    sequences: SequenceParams
    train: TrainParams
    evaluate: EvaluateParams
    lidar: LidarParams
    perceive: PerceiveParams
    plan: PlanParams
    gp: GPParams
    season: SeasonParams
    monitor: MonitorParams
    flight: FlightParams
    runner: RunnerParams
    tracking: TrackingParams

    @model_validator(mode="after")
    def _anchor_needs_a_condition(self) -> Params:
        for model in self.train.models:
            if (getattr(self.train, model).climatology_anchor
                    and self.train.condition_for(model, self.sequences.condition) == "none"):
                raise ValueError(f"train.{model}.climatology_anchor needs a condition: "
                                 f"climatology or crop_ensemble (sequences.condition or "
                                 f"train.{model}.condition)")
        return self

    @model_validator(mode="after")
    def _plan_uses_a_trained_model(self) -> Params:
        if self.plan.model not in self.train.models or self.plan.delta not in self.sequences.deltas:
            raise ValueError(f"plan.model {self.plan.model!r} at plan.delta {self.plan.delta} is "
                             f"not trained (train.models {self.train.models}, sequences.deltas "
                             f"{self.sequences.deltas})")
        return self


    @model_validator(mode="after")
    def _season_uses_a_trained_model(self) -> Params:
        if self.season.model not in self.train.models or self.season.delta not in \
                self.sequences.deltas:
            raise ValueError(f"season.model {self.season.model!r} at season.delta "
                             f"{self.season.delta} is not trained")
        return self

    @model_validator(mode="after")
    def _comparison_within_the_plan_trials(self) -> Params:
        if self.gp.comparison.trials > self.plan.trials:
            raise ValueError(f"gp.comparison.trials ({self.gp.comparison.trials}) exceeds "
                             f"plan.trials ({self.plan.trials}): it reuses the plan's instances")
        if self.gp.comparison.example_trial >= self.gp.comparison.trials:
            raise ValueError("gp.comparison.example_trial must be one of its trials")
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


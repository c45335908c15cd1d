"""Method families by name, pysteps style: one `Registry` and one `get_<family>(name)` per
family, all in this module.

A registry is a light name table: each name points to a `"module:attribute"` that is imported
only when the method is got. The params schema and the CLI read the names from here without
importing any domain mathematics (so a `.met` parser does not load the planner), and a method
is named in one place. The static dependency check (tests/architecture.py) reads the tables
too: a module that imports `get_<family>` depends on every module its family points to.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping
from typing import TYPE_CHECKING, Any, Generic, TypeVar

if TYPE_CHECKING:  # the getters' return types only: nothing here imports a method's module
    from pasture.forecasting.interface import Forecaster
    from pasture.gp.kernels import SpaceTimeKernel
    from pasture.history.height import HeightRelation
    from pasture.monitoring.season import Schedule
    from pasture.perception.processing import GroundFit
    from pasture.planning.policies import Policy
    from pasture.planning.routing import Router
    from pasture.prediction.baselines import Baseline
    from pasture.prediction.models import ModelFactory

T = TypeVar("T")


class UnknownMethodError(LookupError):
    """A name no method of the family is registered under; the message lists the known ones."""


class Registry(Generic[T]):
    """Read-only name -> `"module:attribute"` table of one family (e.g. "deployment policy");
    `get` imports the attribute's module the first time a name is asked for."""

    def __init__(self, family: str, targets: Mapping[str, str]) -> None:
        for name, target in targets.items():
            if target.count(":") != 1:
                raise ValueError(f"{family} {name!r}: target {target!r} is not module:attribute")
        self.family = family
        self.targets: Mapping[str, str] = dict(targets)

    def get(self, name: str) -> T:
        try:
            module, attribute = self.targets[name].split(":")
        except KeyError:
            raise UnknownMethodError(f"unknown {self.family} {name!r}; known: "
                                     f"{', '.join(self.targets)}") from None
        return getattr(importlib.import_module(module), attribute)

    def names(self) -> tuple[str, ...]:
        return tuple(self.targets)

    def modules(self) -> frozenset[str]:
        """The modules the family's methods live in."""
        return frozenset(target.split(":")[0] for target in self.targets.values())

    def __contains__(self, name: object) -> bool:
        return name in self.targets

    def __iter__(self) -> Iterator[str]:
        return iter(self.targets)

    def __len__(self) -> int:
        return len(self.targets)


# --- history ------------------------------------------------------------------------------------
#: What the weather reader may do with day-level defects (`pasture.history.weather.Repair`).
WEATHER_REPAIRS = ("refuse", "fill", "swap")

HEIGHT_RELATIONS: Registry[type[HeightRelation]] = Registry("height relation", {
    "agpasture": "pasture.history.height:AgPastureHeight",
    "linear": "pasture.history.height:LinearHeight",
})


def get_height_relation(name: str) -> type[HeightRelation]:
    """The relation class registered under `name`; build it with its coefficients."""
    return HEIGHT_RELATIONS.get(name)


# --- prediction ---------------------------------------------------------------------------------
MODELS: Registry[ModelFactory] = Registry("forecast model", {
    "convlstm_unet": "pasture.prediction.convlstm:build_convlstm_unet",
    "simvp": "pasture.prediction.simvp:build_simvp",
})


def get_model(name: str) -> ModelFactory:
    """The factory `(SequenceShape, hyperparameters) -> nn.Module` of the model `name`."""
    return MODELS.get(name)


BASELINES: Registry[Baseline] = Registry("baseline", {
    "persistence": "pasture.prediction.baselines:persistence",
    "climatology": "pasture.prediction.baselines:shifted_climatology",
    "linear_trend": "pasture.prediction.baselines:linear_trend",
})


def get_baseline(name: str) -> Baseline:
    return BASELINES.get(name)


# --- Forecasters (pasture.forecasting.interface.Forecaster), by kind -------------------------------
FORECASTERS: Registry[type[Forecaster]] = Registry("forecaster", {
    "network": "pasture.forecasting.network:NetworkForecaster",
    "baseline": "pasture.forecasting.baseline:BaselineForecaster",
    "crop_ensemble": "pasture.forecasting.crop_ensemble:CropEnsembleForecaster",
    "gp": "pasture.forecasting.gp:GPFieldForecaster",
})


def get_forecaster(kind: str) -> type[Forecaster]:
    return FORECASTERS.get(kind)


# --- Gaussian processes -------------------------------------------------------------------------
KERNELS: Registry[Callable[..., SpaceTimeKernel]] = Registry("GP kernel", {
    "paper": "pasture.gp.kernels:paper_kernel",
    "product": "pasture.gp.kernels:product_kernel",
})

#: The stationary shapes a kernel's spatial or temporal factor may take (`product`'s options).
STATIONARY_SHAPES = ("squared_exponential", "matern12", "matern32", "matern52")


def get_kernel(name: str, **options: str) -> SpaceTimeKernel:
    """The kernel `name` built with its options (`product`: spatial, temporal shapes)."""
    return KERNELS.get(name)(**options)


PRIORS: Registry[Callable[..., Any]] = Registry("GP prior mean", {
    "climatology": "pasture.gp.priors:climatology_prior",
    "shifted_climatology": "pasture.gp.priors:shifted_climatology_prior",
})


def get_prior(name: str) -> Callable[..., Any]:
    return PRIORS.get(name)


# --- perception ---------------------------------------------------------------------------------
SENSORS: Registry[type] = Registry("sensor", {
    "paper": "pasture.perception.lidar:PaperSensor",
    "vlp16": "pasture.perception.lidar:Vlp16Sensor",
})


def get_sensor(name: str) -> type:
    return SENSORS.get(name)


GROUND_FITS: Registry[GroundFit] = Registry("ground fit", {
    "least_squares": "pasture.perception.processing:least_squares_ground",
    "orthogonal": "pasture.perception.processing:orthogonal_ground",
    "ransac": "pasture.perception.processing:ransac_ground",
    "cloth": "pasture.perception.processing:cloth_ground_fit",
})


def get_ground_fit(name: str) -> GroundFit:
    return GROUND_FITS.get(name)


# --- planning -----------------------------------------------------------------------------------
OBJECTIVES: Registry[type] = Registry("deployment objective", {
    "paper": "pasture.planning.objectives:PaperObjective",
    "variance_reduction": "pasture.planning.objectives:VarianceReduction",
    "mutual_information": "pasture.planning.mutual_information:MutualInformation",
})


def get_objective(name: str) -> type:
    """The objective class registered under `name`; build it with its params section."""
    return OBJECTIVES.get(name)


POLICIES: Registry[Policy] = Registry("deployment policy", {
    "intermittent": "pasture.planning.policies:INTERMITTENT",
    "intermittent_submodular": "pasture.planning.policies:INTERMITTENT_SUBMODULAR",
    "mutual_information": "pasture.planning.policies:MUTUAL_INFORMATION",
    "heuristic": "pasture.planning.policies:HEURISTIC",
    "random": "pasture.planning.policies:RANDOM",
    "lawnmower": "pasture.planning.policies:LAWNMOWER",
})

#: The objective each policy plans with, by name: it maximises that objective or only takes
#: its robot order from it. Here, so the params schema can check that a section configures
#: the objective without importing the planner; the policies read it from here.
POLICY_OBJECTIVES: Mapping[str, str] = {
    "intermittent": "paper", "intermittent_submodular": "variance_reduction",
    "mutual_information": "mutual_information", "heuristic": "paper", "random": "paper",
    "lawnmower": "paper",
}


def get_policy(name: str) -> Policy:
    return POLICIES.get(name)


ROUTERS: Registry[Router] = Registry("router", {
    "pyvrp": "pasture.planning.routing:pyvrp",
    "ortools": "pasture.planning.routing:ortools",
    "nearest_neighbour": "pasture.planning.routing:nearest_neighbour",
    "exact": "pasture.planning.routing:exact",
})


def get_router(name: str) -> Router:
    return ROUTERS.get(name)


# --- monitoring ---------------------------------------------------------------------------------
SCHEDULES: Registry[type[Schedule]] = Registry("deployment schedule", {
    "adaptive": "pasture.monitoring.season:Adaptive",
    "heuristic": "pasture.monitoring.season:Heuristic",
    "every_7_days": "pasture.monitoring.season:Every7Days",
    "every_14_days": "pasture.monitoring.season:Every14Days",
})


def get_schedule(name: str) -> type[Schedule]:
    return SCHEDULES.get(name)


TRIGGERS = ("innovation", "management", "growth")
"""The adaptive schedule's triggered flights (`pasture.monitoring.season.Adaptive.triggered`),
each switchable: `innovation`, fly again the next day when the last flight's squared
innovation ratio passed its 95% bound (the forecaster is off by more than its calibrated
spread says); `management`, fly the day after a cut or a grazing the farm records (the sward
was reset; its regrowth is not known); `growth`, fly when the crop ensemble forecast, on the
last flight's day, that the field would by now have grown by the setup's
`growth_trigger_mm`."""

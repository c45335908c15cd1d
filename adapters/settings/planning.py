"""Objectives, the kriging and airframes of the `plan` and `flight` sections."""

from __future__ import annotations

from adapters.params import FlightParams, KrigingParams, PlanParams
from pasture.forecasting.assimilation import Kriging
from pasture.planning.objectives import Objective
from pasture.planning.routing import Airframe
from pasture.registry import get_objective


def build_objectives(section: PlanParams, w1: float) -> dict[str, Objective]:
    """The objectives the plan section configures, with waiting weight `w1`."""
    values = {"paper": section.paper.model_dump(exclude={"w1"}) | {"w1": w1},
              "variance_reduction": section.variance_reduction.model_dump()}
    return {name: get_objective(name)(**options) for name, options in values.items()}


def build_kriging(section: KrigingParams) -> Kriging:
    """How measurements correct a forecast: `plan.update` (the trials' horizons) or
    `season.kriging` (each season day's map)."""
    return Kriging(section.length_m, section.tau_days, section.level_share)


def build_airframe(section: FlightParams) -> Airframe:
    """The team's airframe unless a team file gives a robot its own."""
    return Airframe(section.speed_m_s, section.hover_s, section.battery_s, section.launch_m)

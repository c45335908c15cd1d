"""One flight's cloud, in the clouds' coordinates, to heightmaps and quality figures: placed in
the plot frame, cut to the plot, heights above the fitted ground, one map per statistic.

`perceive_flight` is the one story of perceiving a flight, told by the perceive stage, the
monitoring flow and the season alike: a `Flight`, or a `Refusal` saying why not, which each
caller turns into its own behaviour (fail the stage, quarantine the file, stop the season)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pasture.grid import FieldGrid
from pasture.perception.placement import PlotFrame, miss_message
from pasture.perception.processing import (
    ClothSettings,
    Heightmap,
    PlotHeights,
    PointCloudError,
    check_points,
    heightmap,
    plot_heights,
)
from pasture.perception.quality import FlightQuality, QualityGates, flight_quality


@dataclass(frozen=True)
class PerceptionMethod:
    """How a cloud becomes heightmaps: the ground fit and its cloth settings, the margin around
    the plot cropped with it, the ground returns' cut (None: none dropped), how far above the
    noise a cell's highest return must reach not to be bare, and the quality gates."""

    fit: str
    cloth: ClothSettings
    crop_margin_m: float
    ground_sigmas: float | None
    bare_sigmas: float
    gates: QualityGates


@dataclass(frozen=True)
class Flight:
    points: np.ndarray                  # in the plot frame
    plot: PlotHeights
    maps: dict[str, Heightmap]          # by statistic name
    quality: FlightQuality
    failures: list[str]                 # the quality gates it fails


@dataclass(frozen=True)
class Refusal:
    """Why a flight gives no heightmap."""

    reason: str                         # the cloud's problem, or the failed gates "; "-joined
    failed_gates: tuple[str, ...] = ()  # the gates it failed, where they refused it


def statistic_name(statistic: str | float) -> str:
    """A per-cell statistic's name in maps, tables and metrics: `max`, `max_denoised`, or
    `p99.5`."""
    return statistic if isinstance(statistic, str) else f"p{float(statistic):g}"


def perceive_flight(points: np.ndarray, frame: PlotFrame, grid: FieldGrid,
                    statistics: Mapping[str, str | float], method: PerceptionMethod, *,
                    refuse_failed: bool) -> Flight | Refusal:
    """The flight's map per statistic (by name) and its quality figures. Refused where the
    cloud cannot give a map at all (it misses the plot, has no point inside it, or a plane fit
    has fewer than 3 perimeter points) and, with `refuse_failed`, where it fails a quality
    gate; otherwise a failed gate only marks the flight (`Flight.failures`)."""
    try:
        points = check_points(points)
        missed = miss_message(points, frame, grid, method.crop_margin_m)
        if missed is not None:
            return Refusal(missed)
        local = frame.to_plot(points)
        plot = plot_heights(local, grid, fit=method.fit, crop_margin_m=method.crop_margin_m,
                            ground_sigmas=method.ground_sigmas, bare_sigmas=method.bare_sigmas,
                            cloth=method.cloth)
        quality = flight_quality(plot, grid)
        maps = {name: heightmap(plot, grid, statistic) for name, statistic in statistics.items()}
    except PointCloudError as exc:
        return Refusal(str(exc))
    failures = method.gates.failures(quality)
    if failures and refuse_failed:
        return Refusal("; ".join(failures), tuple(failures))
    return Flight(local, plot, maps, quality, failures)

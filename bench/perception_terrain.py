"""Perception on uneven paddocks: heightmap RMSE per surface x ground fit x sensor, the bias of
each per-cell statistic, and what each ground fit costs.

Clouds come from the tests' independent generator (tests/paddocks.py, not the lidar stage's
simulator): a 20 m x 15 m paddock at 0.25 m cells, a sward of 60-220 mm, flat, wavy (+-0.2 m),
domed (0.6 m) or tilted 4 degrees, flown by the ideal sensor (4 mm range noise) or a field-like
one (a VLP-16's 3 cm range noise, 2 cm and 0.1 deg of GNSS/INS drift, 2 cm of wind sway,
second returns). Everything else is params.yaml's `perceive` section. Seconds per fit are
printed with their ratio to the least-squares plane on the same clouds.
Run: `python bench/perception_terrain.py`.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from adapters.params import load_params  # noqa: E402
from adapters.quiet import native_stdout_silenced  # noqa: E402
from adapters.settings.perception import build_perception  # noqa: E402
from pasture.grid import FieldGrid  # noqa: E402
from pasture.perception.flight import Refusal, perceive_flight  # noqa: E402
from pasture.perception.placement import PlotFrame  # noqa: E402
from tests.paddocks import SENSORS, Paddock, flight  # noqa: E402

SURFACES = ("flat", "wavy", "dome", "tilted")
FITS = ("least_squares", "orthogonal", "ransac", "cloth")
STATISTICS = {"max_denoised": "max_denoised", "max": "max", "p99.5": 99.5, "p99": 99.0,
              "p95": 95.0}


def main() -> None:
    method = build_perception(load_params().perceive)
    grid = FieldGrid(80, 60, 20.0, 15.0)
    rmse: dict[tuple[str, str, str], str] = {}
    bias: dict[str, dict[str, list[float]]] = {s: {n: [] for n in STATISTICS} for s in SENSORS}
    seconds: dict[str, float] = dict.fromkeys(FITS, 0.0)
    for k, surface in enumerate(SURFACES):
        paddock = Paddock(grid, ground=surface, seed=k)
        truth_mm = 1000 * paddock.truth_m()
        for sensor_name, sensor in SENSORS.items():
            cloud = flight(paddock, sensor, seed=100 + k)
            for fit in FITS:
                started = time.perf_counter()
                with native_stdout_silenced():
                    result = perceive_flight(cloud, PlotFrame(0.0, 0.0, 0.0), grid, STATISTICS,
                                             dataclasses.replace(method, fit=fit),
                                             refuse_failed=False)
                seconds[fit] += time.perf_counter() - started
                if isinstance(result, Refusal):
                    rmse[surface, fit, sensor_name] = "refused"
                    continue
                errors = {n: m.processed_m * 1000 - truth_mm for n, m in result.maps.items()}
                default = errors[next(iter(STATISTICS))]
                gates = " (gates: " + "; ".join(f.split(" (")[0] for f in result.failures) + \
                    ")" if result.failures else ""
                rmse[surface, fit, sensor_name] = f"{np.sqrt(np.mean(default**2)):7.1f}{gates}"
                if fit == method.fit:
                    for name, error in errors.items():
                        bias[sensor_name][name].append(float(error.mean()))
    print(f"heightmap RMSE (mm) of {next(iter(STATISTICS))}, surface x fit x sensor "
          f"(default fit {method.fit}):")
    print(f"{'surface':8} {'fit':14} " + " ".join(f"{s:>12}" for s in SENSORS))
    for surface in SURFACES:
        for fit in FITS:
            print(f"{surface:8} {fit:14} " + " ".join(
                f"{rmse[surface, fit, s]:>12}" for s in SENSORS))
    print(f"\nbias (mm) of each statistic with the {method.fit} ground, mean over the "
          f"{len(SURFACES)} surfaces:")
    for sensor_name, by_statistic in bias.items():
        print(f"{sensor_name:12} " + "  ".join(f"{n} {np.mean(v):+6.1f}"
                                               for n, v in by_statistic.items()))
    runs = len(SURFACES) * len(SENSORS)
    print("\nseconds per cloud (5 statistics): " + "  ".join(
        f"{fit} {seconds[fit] / runs:.2f} (ratio {seconds[fit] / seconds['least_squares']:.2f})"
        for fit in FITS))


if __name__ == "__main__":
    main()

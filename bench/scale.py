"""Large fields: seconds and peak memory of each step on square fields of 0.1 m cells.

For each side (100, 300 and 1000 cells: 10 m to 100 m) and step, a fresh process runs the step
alone and reports its seconds and its peak resident memory (`ru_maxrss`, torch's tensors
included); the parent prints them, the growth exponent of each step (the least-squares slope of
log seconds against log cells) and, as its last line, one JSON object of all the figures.

Steps:
  synthesis   a year (365 days) of the dynamic Gaussian mixture, a chunk of days at a time
              (params synthesize.chunk_days), each chunk discarded once made (the bases
              scaled with the field)
  forecast    15 frames, K = 10 MC dropout passes, by tiles of 64 px at stride 48 (16 px of
              overlap, 16 px of padding), 8 windows at a time, with an untrained SimVP of the
              default architecture (train.simvp: the plan stage's model; a ConvLSTM is ~10x
              slower a window on 2 CPUs)
  plan        the greedy over side x side x 15 candidates, 768 picks (64 a day on 12 days, a
              team of 8 robots measuring 8 picks each a day), for `intermittent` (paper
              objective) and `intermittent_submodular` (variance reduction, params
              plan.variance_reduction)
  route       every robot's tour of each day of the `intermittent` plan (96 tours of 8 picks:
              params flight's router and airframe, launch outside the field corner)

Baselines in the same run, at `--baseline-side` (300): the forecast with every window at once
(the former path: peak memory ratio), and the former greedy (time ratio): the full argmax over
every candidate each pick, with the paper objective's former (days, rows, cols) running sums
and variance reduction's former patch update.
Run: `python bench/scale.py [--sides 100 300 1000] [--baseline-side 300]`.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:   # the step processes run this file as a script
    sys.path.insert(0, str(ROOT))

from adapters.settings.planning import build_airframe
from pasture.planning.objectives import (  # noqa: E402 (no torch)
    PaperGains,
    PaperObjective,
    VarianceGains,
)

CELL_M, HORIZON, PER_DAY, DAYS, TEAM = 0.1, 15, 64, 12, 8
TILE, STRIDE, PAD, WINDOWS_AT_ONCE, MC_SAMPLES, MC_CHUNK = 64, 48, 16, 8, 10, 10
STEPS = ("synthesis", "forecast", "plan_paper", "plan_submodular", "route")


def synthesis(side: int, _: Path) -> dict:
    from adapters.params import load_params
    from pasture.grid import FieldGrid
    from pasture.synthesis.gmm import Basis, basis_maps, basis_weights, synthesize_into

    config = load_params().synthesize
    scale = side * CELL_M / config.grid.extent_x_m     # the default bases on a 10 m field
    bases = [Basis((basis.centre_m[0] * scale, basis.centre_m[1] * scale),
                   basis.length_scale_m * scale, basis.amplitude, basis.multiplier)
             for basis in config.bases]
    grid = FieldGrid(side, side, side * CELL_M, side * CELL_M)
    days = np.arange(365)
    history = 90 + 70 * np.sin(2 * np.pi * days / 365.25)
    rng = np.random.default_rng(config.seed)
    weights = basis_weights(len(days), bases, config.weights.variance,
                            config.weights.length_scale_days, rng)
    sink = Discard((len(days), side, side))
    synthesize_into(history, weights, basis_maps(grid, bases), config.pixel_noise.mean_mm,
                    config.pixel_noise.std_mm, rng, sink, sink, config.chunk_days)
    return {"days": len(days), "chunk_days": config.chunk_days}


class Discard:
    """An output that takes whole days and keeps nothing: the year is made, not stored."""

    def __init__(self, shape: tuple[int, int, int]) -> None:
        self.shape = shape

    def __setitem__(self, days: slice, block: np.ndarray) -> None:
        del block


def _forecast(side: int, windows_at_once: int | None) -> dict:
    import torch

    from adapters.params import load_params
    from pasture.prediction.mc_dropout import forecast_field
    from pasture.prediction.models import SequenceShape, build_model
    from pasture.prediction.tiling import Tiling

    torch.set_num_threads(2)
    torch.manual_seed(0)
    shape = SequenceShape(input_channels=2, future_channels=2, input_steps=HORIZON,
                          output_steps=HORIZON)    # the crop_ensemble conditioning
    model = build_model("simvp", shape, load_params().train.hyperparameters("simvp"))
    generator = torch.Generator().manual_seed(1)
    inputs = torch.randn(1, HORIZON, 2, side, side, generator=generator)
    future = torch.randn(1, HORIZON, 2, generator=generator)
    tiling = Tiling(tile=TILE, stride=STRIDE, pad=PAD)
    mean, variance = forecast_field(model, inputs, future, MC_SAMPLES, MC_CHUNK, tiling,
                                    generator, windows_at_once=windows_at_once)
    return {"windows": len(tiling.layout(side, side)), "frames": int(mean.shape[1]),
            "mean_variance": float(variance.mean())}


def forecast(side: int, _: Path) -> dict:
    return _forecast(side, WINDOWS_AT_ONCE)


def forecast_all_windows(side: int, _: Path) -> dict:
    return _forecast(side, None)


def instance(side: int):
    from pasture.planning.problem import Budget, Instance, Robots, shared_picks

    rng = np.random.default_rng(0)
    x = np.linspace(0, 3 * side / 100, side)      # the same relief per metre at every side
    smooth = 1 + 0.5 * np.sin(x)[:, None] * np.cos(2 * x)[None, :]
    variance = np.stack([(5 + t) ** 2 * smooth for t in range(HORIZON)])
    variance *= rng.uniform(0.9, 1.1, variance.shape)
    robots = Robots(rng.uniform(2, 8, TEAM), rng.uniform(0.5, 1.5, TEAM),
                    np.full(TEAM, shared_picks(PER_DAY, TEAM)))
    mean = np.broadcast_to(np.float64(150.0), variance.shape)
    return Instance(mean, variance, robots, Budget(PER_DAY, DAYS), CELL_M)


def _objective(name: str):
    from adapters.params import load_params
    from pasture.planning.objectives import VarianceReduction

    config = load_params().plan
    if name == "paper":
        paper = config.paper.model_dump()
        return PaperObjective(**(paper | {"w1": paper["w1"][0]}))
    return VarianceReduction(**config.variance_reduction.model_dump())


def _plan(side: int, folder: Path, name: str, former: bool) -> dict:
    from pasture.planning.greedy import greedy

    problem = instance(side)
    objective = _objective(name)
    if former:
        objective = Former(objective)
    started = time.perf_counter()
    plan = greedy(problem, objective).plan
    seconds = time.perf_counter() - started
    np.save(folder / f"plan_{name}_{side}{'_former' if former else ''}.npy",
            np.stack([plan.day, plan.row, plan.col, plan.robot]))
    return {"picks": len(plan), "greedy_seconds": seconds}


def plan_paper(side: int, folder: Path) -> dict:
    return _plan(side, folder, "paper", False)


def plan_submodular(side: int, folder: Path) -> dict:
    return _plan(side, folder, "variance_reduction", False)


def plan_paper_former(side: int, folder: Path) -> dict:
    return _plan(side, folder, "paper", True)


def plan_submodular_former(side: int, folder: Path) -> dict:
    return _plan(side, folder, "variance_reduction", True)


class Former:
    """The former greedy: the full argmax over every candidate each pick (the state hides
    `choose`) and, for the paper objective, (days, rows, cols) running sums A and B."""

    def __init__(self, objective) -> None:
        self.objective = objective
        self.name, self.submodular = objective.name, objective.submodular

    def robot_order(self, problem):
        return self.objective.robot_order(problem)

    def state(self, problem):
        if isinstance(self.objective, PaperObjective):
            return FullSumsPaper(self.objective, problem)
        return FormerVarianceGains(self.objective, problem)


class FormerVarianceGains(VarianceGains):
    """Each pick's patch spread over all its columns and mixed over days on every BLAS
    thread, and the argmax over every candidate."""

    choose = None

    def add(self, day: int, row: int, col: int, robot: int) -> None:
        quality = float(self.objective.quality(self.instance.robots.noise_mm[robot]))
        window, rho = self._rho(day, row, col, quality)
        region = (slice(None), *window)
        patch = self._window(row, col, 2 * self.half)
        change = np.zeros_like(self.variance[(slice(None), *patch)])
        removed = self.variance[region] * self.remaining[region] * rho
        self.remaining[region] *= 1.0 - rho
        inner = (slice(None), slice(window[0].start - patch[0].start,
                                    window[0].stop - patch[0].start),
                 slice(window[1].start - patch[1].start, window[1].stop - patch[1].start))
        change[inner] = -removed
        self.potential[(slice(None), *patch)] += self._mix(self._spread(change))


class FullSumsPaper(PaperGains):
    """A and B of every day and cell, each pick adding its distances to all of them."""

    choose = None

    def __init__(self, objective: PaperObjective, problem) -> None:
        super().__init__(objective, problem)
        self.A = np.zeros(problem.shape)
        self.B = np.zeros(problem.shape)

    def _sums(self, day, rows, cols):
        if isinstance(day, np.ndarray):
            return self.A, self.B
        return self.A[day, rows, cols], self.B[day, rows, cols]

    def add(self, day: int, row: int, col: int, robot: int) -> None:
        a = self.scaled[day, row, col] / self.instance.robots.cost[robot]
        self.P += self.A[day, row, col] + a * self.B[day, row, col]
        rows, cols = self.instance.shape[1:]
        spatial = self.log_gap[np.abs(np.arange(rows) - row)][:, np.abs(np.arange(cols) - col)]
        temporal = self.time_gap[day][:, None, None]
        self.A += a * spatial
        self.A += a * temporal
        self.B += spatial
        self.B += temporal
        self.W += day
        self.k += 1


def route(side: int, folder: Path) -> dict:
    from adapters.params import load_params
    from pasture.planning.routing import plan_tours
    from pasture.registry import get_router

    picks = np.load(folder / f"plan_paper_{side}.npy")
    day, row, col, robot = picks
    points = (np.column_stack([row, col]) + 0.5) * CELL_M
    flight = load_params().flight
    airframe = build_airframe(flight)
    tours = plan_tours(day.astype(str), robot, points, lambda _: airframe,
                       get_router(flight.router))
    return {"tours": len(tours), "picks": int(picks.shape[1]),
            "dropped": sum(len(tour.dropped) for tour in tours),
            "length_m": round(sum(tour.length_m for tour in tours), 1)}


def run_step(step: str, side: int, folder: Path) -> None:
    """In the step's own process: run it, print its figures as one JSON line."""
    floor_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    started = time.perf_counter()
    extra = globals()[step](side, folder)
    seconds = time.perf_counter() - started
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"seconds": seconds, "peak_mb": peak_mb, "start_mb": floor_mb} | extra))


def in_fresh_process(step: str, side: int, folder: Path) -> dict:
    done = subprocess.run([sys.executable, __file__, "--step", step, "--side", str(side),
                           "--folder", str(folder)], capture_output=True, text=True, cwd=ROOT,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"step {step} at side {side} failed:\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def exponent(sides: list[int], seconds: list[float]) -> float | None:
    """Slope of log seconds against log cells (1: linear in the number of cells)."""
    if len(sides) < 2:
        return None
    cells = np.square(np.asarray(sides, np.float64))
    return round(float(np.polyfit(np.log(cells), np.log(seconds), 1)[0]), 3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sides", type=int, nargs="+", default=[100, 300, 1000])
    parser.add_argument("--baseline-side", type=int, default=300,
                        help="side of the former-path baselines (0: none)")
    parser.add_argument("--step", choices=[*STEPS, "forecast_all_windows", "plan_paper_former",
                                           "plan_submodular_former"], help=argparse.SUPPRESS)
    parser.add_argument("--side", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--folder", type=Path, help=argparse.SUPPRESS)
    arguments = parser.parse_args()
    if arguments.step:
        run_step(arguments.step, arguments.side, arguments.folder)
        return
    sides = sorted(arguments.sides)
    figures: dict = {"sides": sides, "cells": [side * side for side in sides], "steps": {}}
    with tempfile.TemporaryDirectory() as folder:
        for step in STEPS:
            rows = []
            for side in sides:
                result = in_fresh_process(step, side, Path(folder))
                rows.append(result)
                print(f"{step:16s} side {side:5d}: {result['seconds']:8.2f} s, peak "
                      f"{result['peak_mb']:7.0f} MB (process start {result['start_mb']:.0f} MB)"
                      + (f", greedy {result['greedy_seconds']:.2f} s"
                         if "greedy_seconds" in result else "")
                      + (f", {result['tours']} tours of {result['picks']} picks, "
                         f"{result['dropped']} dropped" if "tours" in result else ""),
                      flush=True)
            seconds = [row.get("greedy_seconds", row["seconds"]) for row in rows]
            figures["steps"][step] = {
                "seconds": [round(value, 3) for value in seconds],
                "peak_mb": [round(row["peak_mb"], 1) for row in rows],
                "exponent": exponent(sides, seconds)}
            if step == "route":
                figures["steps"][step] |= {key: [row[key] for row in rows]
                                           for key in ("tours", "dropped")}
            print(f"{step:16s} growth exponent in cells: {figures['steps'][step]['exponent']}")
        if arguments.baseline_side:
            figures["baselines"] = baselines(arguments.baseline_side, Path(folder))
    print(json.dumps(figures))


def baselines(side: int, folder: Path) -> dict:
    """The former paths at `side`, each beside the new one in a fresh process."""
    figures: dict = {"side": side}
    new = in_fresh_process("forecast", side, folder)
    former = in_fresh_process("forecast_all_windows", side, folder)
    figures["forecast_peak_mb"] = {"windows_at_once": round(new["peak_mb"], 1),
                                   "all_windows": round(former["peak_mb"], 1),
                                   "ratio": round(new["peak_mb"] / former["peak_mb"], 3)}
    print(f"forecast at side {side}: peak {new['peak_mb']:.0f} MB by {WINDOWS_AT_ONCE} windows "
          f"at once against {former['peak_mb']:.0f} MB with all {former['windows']} (ratio "
          f"{figures['forecast_peak_mb']['ratio']:.2f}); same spread: "
          f"{np.isclose(new['mean_variance'], former['mean_variance'], rtol=0.05)}")
    for name, objective in (("plan_paper", "paper"), ("plan_submodular", "variance_reduction")):
        new = in_fresh_process(name, side, folder)
        former = in_fresh_process(f"{name}_former", side, folder)
        same = np.array_equal(np.load(folder / f"plan_{objective}_{side}.npy"),
                              np.load(folder / f"plan_{objective}_{side}_former.npy"))
        figures[f"{name}_seconds"] = {
            "new": round(new["greedy_seconds"], 3), "former": round(former["greedy_seconds"], 3),
            "ratio": round(new["greedy_seconds"] / former["greedy_seconds"], 3),
            "same_plan": same}
        print(f"{name} at side {side}: {new['greedy_seconds']:.2f} s against the former "
              f"{former['greedy_seconds']:.2f} s (ratio "
              f"{figures[f'{name}_seconds']['ratio']:.2f}), the same plan: {same}")
    return figures


if __name__ == "__main__":
    main()

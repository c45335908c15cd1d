"""A small project folder for running stages in-process on files from real fields: the default
params, a 20 x 20 field of known heights and flights over it, in local or map coordinates."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from adapters import catalog
from adapters.params import PARAMS_FILE
from adapters.stage import run
from adapters.tables import grid_metadata, write_parquet
from adapters.environment import REPO_ROOT
from pasture.grid import FieldGrid

GRID = FieldGrid(20, 20, 10.0, 10.0)
DAYS = pd.date_range("2020-06-01", periods=3, freq="D")
UTM_15N = "EPSG:32615"
UTM_ORIGIN = (448_000.0, 4_650_000.0)      # near Ames, Iowa


def true_fields() -> np.ndarray:
    """(days, rows, cols) mm: a smooth relief that grows a little each day."""
    x = np.linspace(0, np.pi, GRID.rows)[:, None]
    y = np.linspace(0, np.pi, GRID.cols)[None, :]
    relief = 120 + 30 * np.sin(x) * np.cos(y)
    return np.stack([relief + 3 * day for day in range(len(DAYS))]).astype(np.float32)


def flight_points(truth_mm: np.ndarray, seed: int, tilt_deg: float = 0.0) -> np.ndarray:
    """A flight in plot coordinates: bare perimeter ground, canopy returns at the cell's true
    height and some gap returns on the ground, 4 mm noise; the ground tilted about y."""
    rng = np.random.default_rng(seed)
    ring = rng.uniform(-1.5, 11.5, (40_000, 2))
    ring = ring[~GRID.inside(np.column_stack([ring, np.zeros(len(ring))]))]
    plot = rng.uniform(0, 10, (60_000, 2))
    cells = GRID.cells(np.column_stack([plot, np.zeros(len(plot))]))
    canopy = truth_mm.ravel()[cells] / 1000 * rng.uniform(0.97, 1.0, len(plot))
    canopy[rng.uniform(size=len(plot)) < 0.15] = 0.0
    points = np.vstack([np.column_stack([ring, np.zeros(len(ring))]),
                        np.column_stack([plot, canopy])])
    points[:, 2] += rng.normal(0, 0.004, len(points)) + np.tan(np.radians(tilt_deg)) * points[:, 0]
    return points


def to_map(points: np.ndarray, origin: tuple[float, float], rotation_deg: float) -> np.ndarray:
    angle = np.radians(rotation_deg)
    c, s = np.cos(angle), np.sin(angle)
    x, y = points[:, 0], points[:, 1]
    return np.column_stack([origin[0] + c * x - s * y, origin[1] + s * x + c * y, points[:, 2]])


def write_heightmaps(root: Path, grid: FieldGrid = GRID) -> None:
    """A synthesised-heightmaps folder on `grid` (the default grid: the known fields)."""
    folder = root / catalog.HEIGHTMAPS
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    truth = true_fields() if grid == GRID else np.full((len(DAYS), grid.rows, grid.cols), 100.0,
                                                       np.float32)
    index = pd.DataFrame({"frame": np.arange(len(DAYS)), "date": DAYS, "split": "test",
                          "doy": DAYS.day_of_year})
    write_parquet(index, folder / "index.parquet", metadata={"grid": grid_metadata(grid)})
    np.save(folder / "heights.npy", truth)
    np.save(folder / "truth.npy", truth)


def write_flights(folder: Path, clouds: dict[str, np.ndarray], crs_wkt: str | None = None,
                  ) -> None:
    """Cloud files and the flights table that ties them to the true fields (one a day)."""
    from adapters.pointclouds import write_cloud

    folder.mkdir(parents=True)
    rows = []
    for frame, (name, points) in enumerate(clouds.items()):
        write_cloud(points, folder / name, acquired=DAYS[frame].date(), crs_wkt=crs_wkt)
        rows.append({"file": name, "frame": frame, "date": DAYS[frame], "points": len(points),
                     "gap_fraction": 0.15})
    write_parquet(pd.DataFrame(rows), folder / catalog.FLIGHTS_TABLE)


def set_params(root: Path, **sections: dict) -> None:
    """`sections` merged into params.yaml of `root` (one level below each section; nested
    dicts replaced)."""
    params = yaml.safe_load((root / PARAMS_FILE).read_text())
    for section, values in sections.items():
        params[section].update(values)
    (root / PARAMS_FILE).write_text(yaml.safe_dump(params, sort_keys=False))


def run_stage(module, capsys) -> tuple[int, str]:
    """Run a stage's entry point in this process: (exit code, stderr)."""
    import inspect

    stage = module.__name__.rpartition(".")[2]
    tracked = stage if len(inspect.signature(module.main).parameters) == 2 else None
    try:
        run(module.main, tracked=tracked)
    except SystemExit as exc:
        return int(exc.code), capsys.readouterr().err
    return 0, capsys.readouterr().err


@pytest.fixture
def field_project(tmp_path, monkeypatch) -> Path:
    """An empty project at tmp_path (the working directory) with heightmaps, its own MLflow
    store and the default params."""
    (tmp_path / PARAMS_FILE).write_text(PARAMS_FILE.read_text())
    (tmp_path / "dvc.yaml").write_text((REPO_ROOT / "dvc.yaml").read_text())   # lineage
    write_heightmaps(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlflow.db")
    monkeypatch.setenv("PASTURE_MLFLOW_ARTIFACT_ROOT", str(tmp_path / "mlruns"))
    monkeypatch.chdir(tmp_path)
    return tmp_path

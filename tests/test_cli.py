"""The `pasture` command on bad input: exit code 2 and one line that says what was expected,
never a traceback; nothing written."""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from adapters import catalog
from adapters.tables import grid_metadata, write_parquet
from flows.cli import main
from pasture.grid import FieldGrid
from tests.field_project import set_params

DAYS = pd.date_range("2020-06-01", periods=40, freq="D")


@pytest.fixture
def project(tmp_path, monkeypatch):
    """A project folder with default params and 40 days of heightmaps, but no trained model."""
    (tmp_path / "params.yaml").write_text(Path(catalog.PARAMS_FILE).read_text())
    monkeypatch.chdir(tmp_path)
    set_params(tmp_path, sequences={"alpha": 3})
    folder = tmp_path / catalog.HEIGHTMAPS
    folder.mkdir(parents=True)
    heights = np.full((len(DAYS), 8, 8), 100.0, np.float32)
    index = pd.DataFrame({"frame": np.arange(len(DAYS)), "date": DAYS, "split": "test",
                          "doy": DAYS.day_of_year})
    write_parquet(index, folder / "index.parquet",
                  metadata={"grid": grid_metadata(FieldGrid(8, 8, 4.0, 4.0))})
    for name in ("heights.npy", "truth.npy"):
        np.save(folder / name, heights)
    return tmp_path


def one_line_error(capsys, argv: list[str]) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err, err
    return err


PLAN = ["plan", "--days", "2", "--per-day", "4", "--out", "plans/x"]


@pytest.mark.parametrize("origin, expected", [
    ("2020-13-01", "'2020-13-01' is not an ISO date; expected YYYY-MM-DD"),
    ("01/07/2020", "'01/07/2020' is not an ISO date"),
    ("2020-7-1", "'2020-7-1' is not an ISO date"),
    ("20200701", "'20200701' is not an ISO date"),
])
def test_a_date_that_is_not_iso_is_refused(project, capsys, origin, expected):
    assert expected in one_line_error(capsys, [*PLAN, "--origin", origin])
    assert not (project / "plans").exists()


@pytest.mark.parametrize("content, expected", [
    ("", "team.csv: is empty; expected a CSV with a header noise_mm,cost"),
    ("noise_mm,cost\n", "team.csv: has a header but no robots"),
    ("noise_mm,cost\n2.0,1.0\nfast,1.0\n", "team.csv:3: column noise_mm: 'fast' is not a number"),
    ('noise_mm,cost\n"2.0,1.0\n', "team.csv: not a readable CSV"),
    ("noise_mm,speed\n2.0,1.0\n", "team.csv: missing columns ['cost']"),
])
def test_a_bad_team_file_is_refused(project, capsys, content, expected):
    (project / "team.csv").write_text(content)
    err = one_line_error(capsys, [*PLAN, "--origin", "2020-06-10", "--team", "team.csv"])
    assert expected in err
    assert not (project / "plans").exists()


def test_an_origin_outside_the_data_names_the_span(project, capsys):
    err = one_line_error(capsys, [*PLAN, "--origin", "2021-06-10"])
    assert "no heightmap on 2021-06-10; the maps span 2020-06-01 to 2020-07-10" in err


def test_a_missing_model_says_how_to_make_it(project, capsys):
    err = one_line_error(capsys, [*PLAN, "--origin", "2020-06-10"])
    assert "data/models/simvp-delta1: no trained model here" in err and "dvc repro" in err


def test_missing_heightmaps_say_which_stage_makes_them(project, capsys):
    (project / catalog.HEIGHTMAPS / "heights.npy").unlink()
    err = one_line_error(capsys, [*PLAN, "--origin", "2020-06-10"])
    assert "heights.npy missing" in err and "dvc repro synthesize" in err


def test_a_bad_argument_is_one_line_not_a_usage_block(project, capsys):
    err = one_line_error(capsys, [*PLAN[:2], "two", *PLAN[3:], "--origin", "2020-06-10"])
    assert "argument --days: invalid int value: 'two'" in err


def test_serve_without_a_prefect_server_says_how_to_start_one(project, capsys, monkeypatch):
    with socket.socket() as probe:                       # a loopback port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    monkeypatch.setenv("PREFECT_API_URL", f"http://127.0.0.1:{port}/api")
    err = one_line_error(capsys, ["serve", "--cron", "0 6 * * *"])
    assert f"no Prefect server answers at http://127.0.0.1:{port}/api" in err
    assert "prefect server start --host 127.0.0.1" in err

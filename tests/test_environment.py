"""The hermetic environment: one file, every path inside the repository, user values win."""

from __future__ import annotations

import os
import subprocess

import pytest

from adapters import environment
from tests.conftest import REPO_ROOT


def test_every_state_path_is_inside_the_repository():
    values = environment.hermetic_environment(REPO_ROOT)
    assert values["MLFLOW_TRACKING_URI"] == f"sqlite:///{REPO_ROOT}/mlflow.db"
    for name in ("PREFECT_HOME", "DVC_SITE_CACHE_DIR", "PASTURE_PCSE_HOME", "MPLCONFIGDIR",
                 "XDG_CACHE_HOME", "PASTURE_MLFLOW_ARTIFACT_ROOT", "SQLITE_TMPDIR",
                 "DASK_TEMPORARY_DIRECTORY", "DASK_CONFIG"):
        assert values[name].startswith(str(REPO_ROOT) + "/"), name
    assert values["MLFLOW_DISABLE_TELEMETRY"] == "true" and values["DVC_NO_ANALYTICS"] == "1"


def test_apply_keeps_values_the_user_set(tmp_path, monkeypatch):
    (tmp_path / "hermetic.env").write_text("# c\nA_DIR=${REPO}/a\nSQLITE_TMPDIR=${REPO}/t\n")
    monkeypatch.setenv("A_DIR", "/elsewhere")
    monkeypatch.delenv("SQLITE_TMPDIR", raising=False)
    applied = environment.apply(tmp_path)
    assert applied == {"A_DIR": "/elsewhere", "SQLITE_TMPDIR": f"{tmp_path}/t"}
    assert (tmp_path / "t").is_dir()


def test_bad_line_is_named(tmp_path):
    (tmp_path / "hermetic.env").write_text("A=1\nexport B=2\n")
    with pytest.raises(ValueError, match=r"hermetic.env:2: expected NAME=value"):
        environment.hermetic_environment(tmp_path)


def test_shell_exports_keep_user_values(tmp_path):
    (tmp_path / "hermetic.env").write_text("A_DIR=${REPO}/a\n")
    script = environment.shell_exports(tmp_path) + 'echo "$A_DIR"'
    keep = subprocess.run(["sh", "-c", script], env={**os.environ, "A_DIR": "/mine"},
                          capture_output=True, text=True, check=True)
    fresh = subprocess.run(["sh", "-c", script], env={"PATH": os.environ["PATH"]},
                           capture_output=True, text=True, check=True)
    assert keep.stdout.strip() == "/mine" and fresh.stdout.strip() == f"{tmp_path}/a"

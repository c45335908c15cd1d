"""Shared fixtures. Importing `stages` applies the hermetic environment before any tool."""

from __future__ import annotations

import functools
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd
import pytest

from adapters import environment
from adapters.settings.growth import build_lingra_setup

REPO_ROOT = environment.REPO_ROOT
IOWA_MET = REPO_ROOT / "data" / "raw" / "weather" / "central-iowa.met"


@pytest.fixture(scope="session")
def iowa_met_text() -> str:
    return IOWA_MET.read_text()


@pytest.fixture(scope="session")
def iowa_weather(iowa_met_text: str) -> pd.DataFrame:
    from pasture.history.weather import parse_met

    return parse_met(iowa_met_text, str(IOWA_MET), "central-iowa", gap_fill="none",
                     max_gap_days=0, repair="refuse").table


def copy_working_tree(destination: Path) -> Path:
    """The repository's tracked and untracked-not-ignored files, committed in a new git repo:
    what a fresh clone of this working tree would hold."""
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=REPO_ROOT, check=True, capture_output=True,
    ).stdout.decode().split("\0")
    for relative in filter(None, listed):
        source = REPO_ROOT / relative
        if source.is_file():
            target = destination / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
    git = ["git", "-c", "user.name=test", "-c", "user.email=test@example.invalid"]
    subprocess.run(["git", "init", "-q"], cwd=destination, check=True)
    subprocess.run([*git, "add", "-A"], cwd=destination, check=True)
    subprocess.run([*git, "commit", "-qm", "copy"], cwd=destination, check=True)
    return destination


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextmanager
def served(command: list[str], health: str, name: str, timeout_s: float, **popen) -> Iterator[None]:
    """A real server process (its own session, so it stops with its children) until the block
    ends, started when `health` answers 200; `name` says which in a failure."""
    import httpx

    server = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True, **popen)
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                if httpx.get(health, timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert server.poll() is None, f"{name} exited at start"
            assert time.monotonic() < deadline, f"{name} did not answer in {timeout_s:.0f} s"
            time.sleep(0.3)
        yield
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)


@pytest.fixture(scope="session")
def prefect_api(tmp_path_factory) -> Iterator[str]:
    """The API URL of one real Prefect server (`prefect server start`) that the tests running
    flows share: each flow run would otherwise start and stop an ephemeral server of its own
    (20-40 s). The server's home, database included, is a temporary folder."""
    root = tmp_path_factory.mktemp("prefect-server")
    port = free_port()
    api = f"http://127.0.0.1:{port}/api"
    (root / "home").mkdir()
    env = project_environment(REPO_ROOT, root / "home") | {"PREFECT_HOME": str(root / "prefect")}
    with served([sys.executable, "-m", "prefect", "server", "start", "--host", "127.0.0.1",
                 "--port", str(port)], f"{api}/health", "the Prefect server", 120, env=env,
                cwd=root):
        yield api


def project_environment(root: Path, home: Path) -> dict[str, str]:
    """The environment a user's shell has in the project at `root`, with HOME at `home`."""
    env = {key: value for key, value in os.environ.items()
           if not key.startswith(("PREFECT_", "MLFLOW_", "DVC_", "PASTURE_"))}
    env.update(environment.hermetic_environment(root))
    env["HOME"] = str(home)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture(scope="session")
def iowa_yields(iowa_weather: pd.DataFrame) -> pd.DataFrame:
    """31 years of LINGRA with the default params (the stage's set-up) on the real weather."""
    from adapters.pcse import load_pcse
    from pasture.history.lingra import simulate_site

    load_pcse(pcse_state_dir())
    return simulate_site(iowa_weather, "central-iowa", 42.03534, -93.0,
                         build_lingra_setup(default_params().growth.lingra))


def pcse_state_dir() -> Path:
    return Path(os.environ["PASTURE_PCSE_HOME"])


@functools.cache
def default_params():
    """params.yaml at the repository root: the one source of the pipeline's default values."""
    from adapters.params import load_params

    return load_params(REPO_ROOT / "params.yaml")

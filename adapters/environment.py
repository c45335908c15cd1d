"""Keep every tool's state inside the repository.

`hermetic.env` at the repository root is the single definition; this module reads it for Python
processes (stages, flows, tests) and prints it as shell exports for `.venv/bin/activate`.
Variables already set by the user win, so a remote MLflow or Prefect server can be used.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
ENV_FILE_NAME = "hermetic.env"
_LINE = re.compile(r"^([A-Z_][A-Z0-9_]*)=(.*)$")
#: Directories that must exist before use: SQLite falls back to /var/tmp for its temporary
#: files when SQLITE_TMPDIR is missing.
_CREATE = ("SQLITE_TMPDIR",)


def hermetic_environment(root: Path = REPO_ROOT) -> dict[str, str]:
    """The variables of `<root>/hermetic.env`, with `${REPO}` replaced by `root`."""
    env_file = root / ENV_FILE_NAME
    variables: dict[str, str] = {}
    for number, raw in enumerate(env_file.read_text().splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        match = _LINE.match(line)
        if match is None:
            raise ValueError(f"{env_file}:{number}: expected NAME=value, got {raw!r}")
        variables[match.group(1)] = match.group(2).replace("${REPO}", str(root.resolve()))
    return variables


def apply(root: Path = REPO_ROOT) -> dict[str, str]:
    """Set the hermetic variables in this process where the user has not set them."""
    for name, value in hermetic_environment(root).items():
        os.environ.setdefault(name, value)
    for name in _CREATE:
        Path(os.environ[name]).mkdir(parents=True, exist_ok=True)
    return {name: os.environ[name] for name in hermetic_environment(root)}


def shell_exports(root: Path = REPO_ROOT) -> str:
    """`export NAME=value` lines for a POSIX shell, keeping values the user already set."""
    return "".join(
        f'export {name}="${{{name}:-{value}}}"\n'
        for name, value in hermetic_environment(root).items()
    )

"""Write each dvc.yaml stage's code deps: exactly the project files its entry point runs, read
from the imports (tests/architecture.py), so an edit reruns only the stages that run the
edited file. `python tools/dvc_deps.py` rewrites dvc.yaml in place (data deps, comments and
order kept); `--check` only reports the stages whose deps differ (exit 1). `make deps` runs it.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.architecture import code_deps, is_code_dep  # noqa: E402

STAGE = re.compile(r"^  (\w+):\s*$")
COMMAND = re.compile(r"^    cmd: python -m (stages\.\w+)")
SECTION = re.compile(r"^    (\w+):")
ITEM = re.compile(r"^      - (\S+?):?\s*$")


def rewrite(text: str, root: Path = ROOT) -> tuple[str, list[str]]:
    """dvc.yaml's text with every stage's code deps replaced by the files it runs, and the
    names of the stages that changed."""
    lines = text.split("\n")
    out: list[str] = []
    changed: list[str] = []
    stage, entry, section = None, None, None
    pending: list[str] = []       # the code deps seen in the current deps list

    def close_deps() -> None:
        if section == "deps" and entry is not None:
            wanted = code_deps(root, entry)
            out.extend(f"      - {path}" for path in wanted)
            if wanted != pending:
                changed.append(stage)

    for line in lines:
        if STAGE.match(line) or SECTION.match(line) or (line and not line.startswith(" ")):
            close_deps()
            pending, section = [], None
            if match := STAGE.match(line):
                stage, entry = match.group(1), None
            elif match := SECTION.match(line):
                section = match.group(1)
                if command := COMMAND.match(line):
                    entry = command.group(1)
            out.append(line)
            continue
        item = ITEM.match(line)
        if section == "deps" and item and is_code_dep(item.group(1)):
            pending.append(item.group(1))
            continue
        if section == "deps" and not line.strip():
            close_deps()
            pending, section = [], None
        out.append(line)
    close_deps()
    return "\n".join(out), changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="report, do not write")
    arguments = parser.parse_args(argv)
    path = ROOT / "dvc.yaml"
    text, changed = rewrite(path.read_text())
    if arguments.check:
        for stage in changed:
            print(f"dvc.yaml: stage {stage}'s code deps are not the files it runs")
        return 1 if changed else 0
    path.write_text(text)
    print(f"dvc.yaml: code deps rewritten for {', '.join(changed) or 'no stage'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

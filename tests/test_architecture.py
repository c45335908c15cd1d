"""The project's shape: imports only go downward, `stages/` holds only DVC stages, and DVC sees
every module and every catalog path a stage uses. Each check is also run on a planted
violation, so a check that cannot fail is caught too."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from adapters import catalog
from tests.architecture import (
    as_dvc_path,
    catalog_references,
    code_files,
    layer_violations,
    transitive_modules,
    uncovered,
)
from tests.conftest import REPO_ROOT

ITEM_FIELDS = {"model": "model", "delta": "delta"}
TRACKED_ROOTS = ("data/", "metrics/", "plots/")


@pytest.fixture(scope="module")
def dvc_stages() -> dict[str, dict[str, object]]:
    """Each stage of dvc.yaml as DVC resolves it: entry module, deps, outs (metrics and plots
    included), with the matrix's `${item.*}` kept as written for the `train` template."""
    from dvc.repo import Repo

    with Repo(str(REPO_ROOT)) as repo:
        resolved = {}
        for stage in repo.index.stages:
            if not hasattr(stage, "cmd") or not stage.cmd:
                continue
            name = stage.name.split("@")[0]
            entry = re.match(r"python -m (stages\.\w+)", stage.cmd)
            assert entry, f"stage {stage.name}: command {stage.cmd!r} is not python -m stages.X"
            record = resolved.setdefault(name, {"entry": entry.group(1), "deps": set(),
                                                "outs": set(), "items": []})
            record["deps"] |= {str(dep.def_path) for dep in stage.deps}
            record["outs"] |= {str(out.def_path) for out in stage.outs}
            record["items"].append(stage.name)
    return resolved


def _templated(paths: set[str], stage_names: list[str]) -> set[str]:
    """Matrix outputs with their item values put back as `${item.model}` etc."""
    templated = set(paths)
    for stage_name in stage_names:
        match = re.match(r"\w+@(\d+)-(\w+)$", stage_name)
        if match:
            delta, model = match.groups()
            templated = {p.replace(f"{model}-delta{delta}", "${item.model}-delta${item.delta}")
                         for p in templated}
    return templated


# --- imports go downward ------------------------------------------------------------------------
def test_layers_import_only_downward():
    assert [str(v) for v in layer_violations(REPO_ROOT)] == []


def _plant(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    for package in ("pasture", "adapters", "stages", "flows"):
        (root / package).mkdir(exist_ok=True)
        (root / package / "__init__.py").touch()
    return root


@pytest.mark.parametrize(("files", "expected"), [
    ({"pasture/model.py": "def f():\n    from adapters import catalog\n"},
     "pasture.model imports adapters.catalog: pasture may import only ['pasture']"),
    ({"pasture/model.py": "import mlflow\n"},
     "pasture.model imports mlflow: the domain uses no tool state"),
    ({"adapters/io.py": "from stages.weather import main\n", "stages/weather.py": ""},
     "adapters.io imports stages.weather: adapters may import only ['adapters', 'pasture']"),
    ({"stages/plan.py": "from stages import weather\n", "stages/weather.py": ""},
     "stages.plan imports stages.weather: a stage imports no other stage"),
    ({"stages/plan.py": "from flows.trials import run\n", "flows/trials.py": ""},
     "stages.plan imports flows.trials: stages may import only ['adapters', 'pasture']"),
])
def test_the_import_contract_catches_a_planted_violation(tmp_path, files, expected):
    assert expected in [str(v) for v in layer_violations(_plant(tmp_path, files))]


# --- stages/ holds only stage entry points -------------------------------------------------
def test_stages_holds_only_dvc_stage_entry_points(dvc_stages):
    modules = {f"stages.{path.stem}" for path in (REPO_ROOT / "stages").glob("*.py")
               if path.name != "__init__.py"}
    assert modules == {stage["entry"] for stage in dvc_stages.values()}


# --- DVC sees every module a stage runs -----------------------------------------------------------
def test_every_module_a_stage_imports_is_one_of_its_deps(dvc_stages):
    missing = {name: uncovered(code_files(REPO_ROOT, transitive_modules(REPO_ROOT,
                                                                         stage["entry"])),
                               stage["deps"])
               for name, stage in dvc_stages.items()}
    assert {name: files for name, files in missing.items() if files} == {}


def test_the_deps_check_catches_a_planted_gap(tmp_path):
    root = _plant(tmp_path, {
        "stages/weather.py": "from adapters.tables import write\n",
        "adapters/tables.py": "from pasture.history import weather\n",
        "pasture/history/__init__.py": "", "pasture/history/weather.py": "",
    })
    files = code_files(root, transitive_modules(root, "stages.weather"))
    assert uncovered(files, ["stages/weather.py", "adapters", "pasture/history/__init__.py"]) \
        == ["pasture/__init__.py", "pasture/history/weather.py", "stages/__init__.py"]
    assert uncovered(files, ["stages", "adapters", "pasture"]) == []


# --- DVC sees every catalog path a stage reads or writes -----------------------------------
def _stage_paths(stage: dict[str, object]) -> tuple[set[str], set[str]]:
    """The tracked catalog paths a stage's module names, and its deps and outs in dvc.yaml."""
    module = REPO_ROOT / (str(stage["entry"]).replace(".", "/") + ".py")
    named = {as_dvc_path(getattr(catalog, name), ITEM_FIELDS)
             for name in catalog_references(module)}
    named = {path for path in named if path.startswith(TRACKED_ROOTS)}
    declared = _templated(stage["deps"] | stage["outs"], stage["items"])
    declared = {path for path in declared if path.startswith(TRACKED_ROOTS)}
    return named, declared


def _under(path: str, folder: str) -> bool:
    return path == folder or path.startswith(folder.rstrip("/") + "/")


def _chosen_by_params() -> set[str]:
    """Input folders that params.yaml names (the user's own files go there)."""
    from adapters.params import load_params

    params = load_params(REPO_ROOT / catalog.PARAMS_FILE)
    return {params.weather.input_dir, params.perceive.input_dir,
            str(Path(params.growth.apsim.path).parent)}


def catalog_mismatches(named: set[str], declared: set[str], chosen: set[str],
                       ) -> dict[str, list[str]]:
    """Catalog paths a stage names that dvc.yaml does not declare (as the path or a folder
    above it), and declared paths it never names (other than folders params choose)."""
    return {"named, not declared": sorted(p for p in named
                                          if not any(_under(p, d) for d in declared)),
            "declared, not named": sorted(d for d in declared - chosen
                                          if not any(_under(p, d) for p in named))}


def test_the_catalog_paths_of_each_stage_are_its_deps_and_outs(dvc_stages):
    chosen = _chosen_by_params()
    mismatched = {}
    for name, stage in dvc_stages.items():
        problems = catalog_mismatches(*_stage_paths(stage), chosen)
        if any(problems.values()):
            mismatched[name] = problems
    assert mismatched == {}


def test_the_catalog_check_catches_planted_gaps():
    assert catalog_mismatches({"data/models/a", "metrics/x.json"}, {"data/models", "plots/p"},
                              set()) == {"named, not declared": ["metrics/x.json"],
                                         "declared, not named": ["plots/p"]}


def test_no_figure_is_declared_per_parameter_value():
    text = (REPO_ROOT / "dvc.yaml").read_text()
    assert not re.search(r"plots/\S*(w1_|delta)\d", text)


# --- method names come from the registries -------------------------------------------------------
def test_the_schema_and_the_cli_take_method_names_from_the_registries(capsys):
    from typing import get_args

    from adapters import params
    from flows.cli import main
    from pasture.perception.lidar import SENSORS
    from pasture.perception.processing import GROUND_FITS
    from pasture.planning.policies import POLICIES
    from pasture.prediction.registry import MODELS

    fields = {"models": params.TrainParams.model_fields["models"].annotation,
              "policies": params.PlanParams.model_fields["policies"].annotation}
    assert get_args(get_args(fields["models"])[0]) == MODELS.names()
    assert get_args(get_args(fields["policies"])[0]) == POLICIES.names()
    assert get_args(params.PerceiveParams.model_fields["fit"].annotation) == GROUND_FITS.names()
    sensors = get_args(params.LidarParams.model_fields["sensor"].annotation)
    assert tuple(get_args(s.model_fields["mode"].annotation)[0] for s in sensors) \
        == SENSORS.names()
    assert main(["plan", "--origin", "2020-07-01", "--days", "1", "--per-day", "1", "--out",
                 "x", "--policy", "greedy"]) == 2
    assert "invalid choice: 'greedy'" in capsys.readouterr().err
    assert "intermittent_submodular" in main.__globals__["POLICIES"].names()


#: Stages that never compute with torch: their start-up (params validation included) must not
#: import it, a few seconds of every such stage's run.
TORCH_FREE_STAGES = ("weather", "growth", "height", "crop_ensemble", "synthesize", "lidar")


def test_torch_free_stages_start_without_importing_torch():
    imports = "; ".join(f"import stages.{name}" for name in TORCH_FREE_STAGES)
    check = f"import sys; {imports}; print('torch' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", check], cwd=REPO_ROOT, capture_output=True,
                            text=True, check=True)
    assert result.stdout.strip() == "False"

"""The project's shape: imports only go downward, `stages/` holds only DVC stages, and DVC sees
every module and every catalog path a stage uses. Each check is also run on a planted
violation, so a check that cannot fail is caught too."""

from __future__ import annotations

import json
import os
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
    code_deps,
    code_files,
    import_cycles,
    import_graph,
    is_code_dep,
    layer_violations,
    subpackage_arrows,
    top_level_imports,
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


# --- DVC sees exactly the code a stage runs ------------------------------------------------------
def declared_code_deps(stage: dict[str, object]) -> list[str]:
    return sorted(dep for dep in stage["deps"] if is_code_dep(dep))


def test_each_stage_declares_exactly_the_code_it_runs(dvc_stages):
    """A file a stage runs and DVC does not see leaves a stale output; a file it declares and
    never runs reruns it for nothing. `make deps` rewrites the lists."""
    mismatched = {name: {"runs, not declared": sorted(set(wanted) - set(declared)),
                         "declared, not run": sorted(set(declared) - set(wanted))}
                  for name, stage in dvc_stages.items()
                  for wanted, declared in [(code_deps(REPO_ROOT, str(stage["entry"])),
                                            declared_code_deps(stage))]
                  if wanted != declared}
    assert mismatched == {}


def test_the_deps_check_catches_a_planted_gap(tmp_path):
    root = _plant(tmp_path, {
        "stages/weather.py": "from adapters.tables import write\n",
        "adapters/tables.py": "from pasture.history import weather\n",
        "pasture/history/__init__.py": "", "pasture/history/weather.py": "",
        "pasture/history/growth.py": "",
    })
    files = code_files(root, transitive_modules(root, "stages.weather"))
    assert uncovered(files, ["stages/weather.py", "adapters", "pasture/history/__init__.py"]) \
        == ["pasture/__init__.py", "pasture/history/weather.py", "stages/__init__.py"]
    assert "pasture/history/growth.py" not in code_deps(root, "stages.weather")


def test_a_registry_getter_makes_its_caller_depend_on_the_methods_modules(tmp_path):
    root = _plant(tmp_path, {
        "stages/plan.py": "from pasture.registry import get_policy, POLICIES\n",
        "stages/weather.py": "from pasture.registry import POLICIES\n",
        "pasture/registry.py": """
            from typing import TYPE_CHECKING
            if TYPE_CHECKING:
                from pasture.planning.greedy import Plan
            POLICIES = Registry("policy", {"a": "pasture.planning.policies:A"})
            def get_policy(name):
                return POLICIES.get(name)
        """,
        "pasture/planning/__init__.py": "", "pasture/planning/policies.py": "",
        "pasture/planning/greedy.py": "",
    })
    assert "pasture/planning/policies.py" in code_deps(root, "stages.plan")
    weather = code_deps(root, "stages.weather")
    assert "pasture/registry.py" in weather
    assert not any(path.startswith("pasture/planning") for path in weather)


def test_the_weather_stage_loads_at_most_eight_domain_modules():
    check = ("import sys, stages.weather; from adapters.params import load_params; "
             "load_params(); print(sorted(m for m in sys.modules if m.split('.')[0] == 'pasture'))")
    result = subprocess.run([sys.executable, "-c", check], cwd=REPO_ROOT, capture_output=True,
                            text=True, check=True)
    loaded = eval(result.stdout)    # a list literal of module names
    assert len(loaded) <= 8, loaded


# --- the domain: no import circles, sub-packages in a declared graph ----------------------------
#: Which domain sub-packages each may import; the top-level modules (registry, days, grid,
#: errors, intervals) every one may, and they import none. docs/architecture.md draws this graph.
DOMAIN_GRAPH: dict[str, set[str]] = {
    "history": set(), "synthesis": set(), "gp": set(), "perception": set(), "reporting": set(),
    "prediction": {"history"},
    "forecasting": {"prediction", "gp"},
    "evaluation": {"forecasting", "prediction"},
    "planning": {"forecasting", "gp"},
    "monitoring": {"forecasting", "planning", "prediction"},
}


def undeclared_arrows(root: Path, graph: dict[str, set[str]]) -> list[str]:
    return sorted(f"{source} -> {target}" for source, target in subpackage_arrows(root, graph)
                  if target not in DOMAIN_GRAPH.get(source, set()))


def test_the_domain_has_no_import_circle():
    assert import_cycles(import_graph(REPO_ROOT)) == []


def test_domain_sub_packages_import_only_along_the_declared_graph():
    graph = import_graph(REPO_ROOT)
    assert undeclared_arrows(REPO_ROOT, graph) == []
    assert top_level_imports(REPO_ROOT, graph) == set()
    found = {path.name for path in (REPO_ROOT / "pasture").iterdir()
             if path.is_dir() and (path / "__init__.py").exists()}
    assert found == set(DOMAIN_GRAPH)


def test_the_domain_checks_catch_a_planted_circle_and_arrow(tmp_path):
    root = _plant(tmp_path, {
        "pasture/planning/__init__.py": "", "pasture/history/__init__.py": "",
        "pasture/planning/greedy.py": "from pasture.planning import objectives\n",
        "pasture/planning/objectives.py": "def f():\n    from pasture.planning.greedy import g\n",
        "pasture/history/weather.py": "from pasture.planning.greedy import g\n",
        "pasture/days.py": "from pasture.history import weather\n",
    })
    graph = import_graph(root)
    assert import_cycles(graph) == [["pasture.planning.greedy", "pasture.planning.objectives"]]
    assert undeclared_arrows(root, graph) == ["history -> planning"]
    assert top_level_imports(root, graph) == {("pasture.days", "pasture.history"),
                                              ("pasture.days", "pasture.history.weather")}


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
            str(Path(params.growth.apsim.path).parent), params.validate_growth.experiments}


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
    from pasture.registry import GROUND_FITS, MODELS, POLICIES, SENSORS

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


def test_every_registered_name_resolves_and_its_facts_agree():
    import inspect

    from adapters.params import KERNEL_OPTIONS
    from pasture import registry
    from pasture.evaluation.protocol import SCORING_BY_KIND

    tables = [value for value in vars(registry).values()
              if isinstance(value, registry.Registry)]
    assert len(tables) == 12
    for table in tables:
        for name in table:
            assert table.get(name) is not None, f"{table.family} {name}"
    for name in registry.POLICIES:
        assert registry.get_policy(name).objective == registry.POLICY_OBJECTIVES[name]
    assert set(registry.POLICY_OBJECTIVES) == set(registry.POLICIES)
    assert set(KERNEL_OPTIONS) == set(registry.KERNELS)
    assert set(SCORING_BY_KIND) == set(registry.FORECASTERS)
    for kind in registry.FORECASTERS:       # the protocol's methods, with its parameters
        method = registry.get_forecaster(kind).forecast
        assert list(inspect.signature(method).parameters) == ["self", "inputs", "samples",
                                                              "seed"], kind
    for name, options in KERNEL_OPTIONS.items():
        accepted = set(inspect.signature(registry.KERNELS.get(name)).parameters)
        assert set(options.model_fields) == accepted, name


#: Stages that never compute with torch: their start-up (params validation included) must not
#: import it, a few seconds of every such stage's run.
TORCH_FREE_STAGES = ("weather", "growth", "height", "crop_ensemble", "synthesize", "lidar")


def test_torch_free_stages_start_without_importing_torch():
    imports = "; ".join(f"import stages.{name}" for name in TORCH_FREE_STAGES)
    check = f"import sys; {imports}; print('torch' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", check], cwd=REPO_ROOT, capture_output=True,
                            text=True, check=True)
    assert result.stdout.strip() == "False"


# --- an edit reruns only the stages that run the edited code -------------------------------------
#: One module of each domain sub-package and the stages that run it: after an edit of it,
#: exactly these report it as a changed dep in `dvc status`.
EDITED_MODULES: dict[str, set[str]] = {
    "pasture/history/lingra.py": {"growth", "validate_growth"},
    "pasture/synthesis/gmm.py": {"synthesize"},
    "pasture/prediction/convlstm.py": {"train", "evaluate", "perceive", "plan", "gp", "season"},
    "pasture/forecasting/network.py": {"evaluate", "perceive", "plan", "gp", "season"},
    "pasture/evaluation/metrics.py": {"evaluate", "perceive"},
    "pasture/gp/kernels.py": {"gp_fit", "evaluate", "plan", "gp", "season"},
    "pasture/perception/lidar.py": {"lidar", "season"},
    "pasture/planning/greedy.py": {"plan", "gp", "season"},
    "pasture/monitoring/season.py": {"season"},
}
UPSTREAM_OF_PLANNING = {"weather", "growth", "height", "crop_ensemble", "synthesize", "train",
                        "lidar"}


def test_dvc_status_after_an_edit_lists_only_the_stages_that_run_the_edited_module(tmp_path):
    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                            cwd=REPO_ROOT, capture_output=True, text=True, check=True)
    copy = tmp_path / "repo"
    for name in listed.stdout.splitlines():
        if (REPO_ROOT / name).is_file():
            (copy / name).parent.mkdir(parents=True, exist_ok=True)
            (copy / name).write_bytes((REPO_ROOT / name).read_bytes())
    subprocess.run(["git", "init", "-q"], cwd=copy, check=True)
    environment = {**os.environ, "DVC_SITE_CACHE_DIR": str(tmp_path / "site-cache")}

    def changed_deps() -> dict[str, set[str]]:
        """Stage (matrix items together) -> its deps `dvc status` finds changed."""
        status = subprocess.run(["dvc", "status", "--json"], cwd=copy, capture_output=True,
                                text=True, check=True, env=environment)
        changed: dict[str, set[str]] = {}
        for stage, entries in json.loads(status.stdout).items():
            for entry in entries:
                if isinstance(entry, dict) and "changed deps" in entry:   # code: data is absent
                    code = {path for path in entry["changed deps"] if is_code_dep(path)}
                    if code:
                        changed.setdefault(stage.split("@")[0], set()).update(code)
        return changed

    assert changed_deps() == {}, "dvc.lock does not record the committed code: dvc repro"
    for name in EDITED_MODULES:
        with open(copy / name, "a") as module:
            module.write("\n# an edit\n")
    reported = {name: {stage for stage, paths in changed_deps().items() if name in paths}
                for name in EDITED_MODULES}
    assert reported == EDITED_MODULES
    assert not reported["pasture/planning/greedy.py"] & UPSTREAM_OF_PLANNING

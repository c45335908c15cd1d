"""params.yaml schema: the committed file is valid; bad keys, types and ranges are named."""

from __future__ import annotations

import copy
import re

import pytest
import yaml

from adapters.params import Params, ParamsError, load_params, parse_params
from adapters.settings.growth import build_lingra_setup
from adapters.settings.planning import build_objectives
from adapters.trials import build_trial_settings
from tests.conftest import REPO_ROOT


@pytest.fixture()
def defaults() -> dict:
    return yaml.safe_load((REPO_ROOT / "params.yaml").read_text())


def test_committed_params_are_valid_and_complete(defaults):
    params = load_params(REPO_ROOT / "params.yaml")
    # every section a DVC stage declares is present in the file, not only in the schema
    assert set(defaults) == set(Params.model_fields)
    assert (params.synthesize.grid.rows, params.synthesize.grid.cols) == (50, 50)
    assert len(params.synthesize.bases) == 7


def broken(defaults: dict, path: str, value) -> dict:
    data = copy.deepcopy(defaults)
    *parents, leaf = path.split(".")
    node = data
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node[key]
    node[leaf] = value
    return data


@pytest.mark.parametrize(
    ("path", "value", "expected"),
    [
        ("synthesize.grid.colz", 5, "synthesize.grid.colz: unknown key"),
        ("synthesize.seed", "abc", "synthesize.seed: Input should be a valid integer"),
        ("synthesize.grid.rows", 1, "synthesize.grid.rows: Input should be greater than or equal to 2"),
        ("growth.backend", "wofost", "growth.backend: Input should be 'lingra' or 'apsim'"),
        ("growth.lingra.mowing.dates", ["13-01"], "growth.lingra.mowing.dates.0: String should match"),
        ("weather.gap_fill", "spline", "weather.gap_fill: Input should be 'none' or 'linear'"),
        ("height.relation", "linear", "height: Value error, relation 'linear' needs height.linear"),
        ("growth.lingra.crop", {"LUEmx": 3.0},
         "unknown LINGRA crop parameters ['LUEmx'] in growth.lingra.crop"),
        ("height.split.test_years", 0, "height.split.test_years: Input should be greater than or equal to 1"),
        ("train.simvp.hiden", 8, "train.simvp.hiden: unknown key"),
        ("train.models", ["convlstm"], "train.models.0: Input should be 'convlstm_unet' or 'simvp'"),
        ("train.convlstm_unet.loop.epochs", 3, "train.convlstm_unet.loop.epochs: unknown key"),
        ("sequences.deltas", [1, 1], "sequences.deltas: Value error, deltas must be distinct"),
        ("evaluate.mc_samples", 1, "evaluate.mc_samples: Input should be greater than or equal to 2"),
        ("evaluate.tiling", {"tile": 16, "stride": 32, "pad": 0},
         "evaluate.tiling: Value error, stride (32) must not exceed tile (16)"),
        ("sequences.condition", "none",
         "train.convlstm_unet.climatology_anchor needs a condition: climatology or crop_ensemble"),
        ("train.simvp.condition", "none",
         "train.simvp.climatology_anchor needs a condition: climatology or crop_ensemble"),
        ("train.simvp.condition", "weather", "train.simvp.condition: Input should be"),
        ("lidar.sensor.mode", "velodyne", "lidar.sensor: Input tag 'velodyne' found using 'mode'"),
        ("lidar.sensor", {"mode": "vlp16", "grid_spacing_m": 0.3},
         "lidar.sensor.vlp16.grid_spacing_m: unknown key"),
        ("lidar.sensor", {"mode": "vlp16", "lowest_deg": 10, "highest_deg": -10},
         "highest_deg must not be below lowest_deg"),
        ("lidar.ring", "grass", "lidar.ring: Input should be 'bare' or 'mowed'"),
        ("perceive.fit", "csf", "'ransac' or 'cloth'"),
        ("plan.policies", ["intermittent", "mutual_information"],
         "policy 'mutual_information' plans on 'mutual_information', which needs a fitted GP"),
        ("gp.kernels", {"product": {"temporal": "squared_exponential"}},
         "kernel 'product' with options {'temporal': 'squared_exponential'}: temporal: Input "
         "should be 'matern12', 'matern32' or 'matern52'"),
        ("gp.kernels", {"paper": {"spatial": "matern32"}},
         "kernel 'paper' with options {'spatial': 'matern32'}: spatial: unknown key"),
        ("gp.kernels", {"rbf": {}}, "gp.kernels.rbf.[key]: Input should be 'paper' or 'product'"),
        ("gp.comparison.trials", 21, "gp.comparison.trials (21) exceeds plan.trials (20)"),
        ("gp.comparison.kernel", "paper", None),
        ("gp.points", 5, "gp.points: Input should be greater than or equal to 10"),
    ],
)
def test_bad_values_are_named(defaults, path, value, expected):
    if expected is None:    # a valid change
        parse_params(broken(defaults, path, value), "params.yaml")
        return
    with pytest.raises(ParamsError) as caught:
        parse_params(broken(defaults, path, value), "params.yaml")
    assert expected in str(caught.value)
    assert str(caught.value).startswith("params.yaml is invalid:")


def test_a_vlp16_sensor_takes_its_own_defaults(defaults):
    params = parse_params(broken(defaults, "lidar.sensor", {"mode": "vlp16", "speed_m_s": 2.0}),
                          "params.yaml")
    assert params.lidar.sensor.mode == "vlp16"
    assert params.lidar.sensor.speed_m_s == 2.0 and params.lidar.sensor.channels == 16
    assert params.lidar.sensor.noise_m == 0.03                  # a real VLP-16's
    assert params.lidar.sensor.trajectory_sigma_m == 0.02 and params.lidar.sensor.wind_sway_m


def test_unknown_section_lists_allowed_sections(defaults):
    data = {**defaults, "trian": {}}
    with pytest.raises(ParamsError, match=r"trian: unknown key[\s\S]*sections allowed: weather"):
        parse_params(data)


def test_every_problem_is_reported_at_once(defaults):
    data = broken(broken(defaults, "synthesize.seed", -1), "weather.max_gap_days", 99)
    message = str(pytest.raises(ParamsError, parse_params, data).value)
    assert "synthesize.seed" in message and "weather.max_gap_days" in message


def test_yaml_syntax_error(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text("weather: [unclosed\n")
    with pytest.raises(ParamsError, match="is not valid YAML"):
        load_params(path)


def test_a_models_loop_overrides_only_what_it_names(defaults):
    data = broken(defaults, "train.convlstm_unet.loop", {"batches_per_epoch": 3})
    params = parse_params(data)
    loop = params.train.loop_for("convlstm_unet")
    assert loop.batches_per_epoch == 3
    assert loop.model_dump(exclude={"batches_per_epoch"}) == params.train.loop.model_dump(
        exclude={"batches_per_epoch"})
    assert "loop" not in params.train.hyperparameters("convlstm_unet")


def test_the_paper_profile_gives_valid_dvc_set_arguments(tmp_path):
    from adapters.profiles import set_arguments

    arguments = set_arguments(REPO_ROOT / "profiles/paper.yaml", REPO_ROOT / "params.yaml")
    assert "-S evaluate.mc_samples=500" in arguments
    assert "-S train.convlstm_unet.channels=[32,64,128]" in arguments
    assert '-S evaluate.tiling={"tile":32,"stride":16,"pad":16}' in arguments
    assert all(" " not in argument[3:] for argument in arguments)  # safe for $(...) splitting
    bad = tmp_path / "bad.yaml"
    bad.write_text("evaluate: {mc_sample: 5}\n")
    with pytest.raises(ParamsError, match="evaluate.mc_sample: unknown key"):
        set_arguments(bad, REPO_ROOT / "params.yaml")


def without(defaults: dict, path: str) -> dict:
    data = copy.deepcopy(defaults)
    *parents, leaf = path.split(".")
    node = data
    for key in parents:
        node = node[key]
    del node[leaf]
    return data


@pytest.mark.parametrize(("path", "named"), [
    ("evaluate.mc_samples", "evaluate.mc_samples"),
    ("plan.variance_reduction.footprint_m", "plan.variance_reduction.footprint_m"),
    ("lidar.sensor.noise_m", "lidar.sensor.paper.noise_m"),
    ("synthesize.bases", "synthesize.bases"), ("tracking", "tracking")])
def test_params_yaml_is_the_one_source_of_its_values(defaults, path, named):
    """A value params.yaml sets has no second default in the schema: leaving it out is an
    error naming it, never a silent fallback that DVC would not track."""
    with pytest.raises(ParamsError, match=f"{re.escape(named)}: required key is missing"):
        parse_params(without(defaults, path))


def test_domain_configs_are_built_from_the_validated_sections(defaults):
    params = parse_params(defaults)
    objectives = build_objectives(params.plan, 7.0)
    assert objectives["paper"].w1 == 7.0 and objectives["paper"].w2 == params.plan.paper.w2
    assert objectives["variance_reduction"].footprint_m == \
        params.plan.variance_reduction.footprint_m
    settings = build_trial_settings(params.plan, params.sequences.alpha)
    assert list(settings.objectives) == params.plan.paper.w1
    assert settings.policies == tuple(params.plan.policies)
    setup = build_lingra_setup(params.growth.lingra)
    assert setup.management.residual_kg_ha == params.growth.lingra.mowing.residual_kg_ha
    assert setup.management.mowing_dates[0] == (5, 15)


def test_the_paper_profile_loads_as_params():
    from adapters.profiles import load_profile

    paper = load_profile(REPO_ROOT / "profiles/paper.yaml", REPO_ROOT / "params.yaml")
    assert paper.evaluate.mc_samples == 500
    assert paper.train.convlstm_unet.channels == [32, 64, 128]
    assert (paper.synthesize.grid.rows, paper.synthesize.grid.cols) == (100, 100)  # 0.1 m
    assert paper.synthesize.grid.extent_x_m == 10.0

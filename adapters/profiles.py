"""Parameter profiles: partial params files applied on top of params.yaml with `dvc exp run -S`,
so the paper's full sizes run as a DVC experiment without editing the default profile."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from adapters.params import PARAMS_FILE, Params, ParamsError, parse_params


def flatten_profile(values: Mapping[str, Any], base: Mapping[str, Any],
                    prefix: str = "") -> dict[str, Any]:
    """Nested mappings to dotted keys where params.yaml (`base`) has a mapping too; anything
    else (lists, scalars, a mapping replacing null) is set as a whole."""
    flat: dict[str, Any] = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        below = base.get(key) if isinstance(base, Mapping) else None
        if isinstance(value, Mapping) and value and isinstance(below, Mapping):
            flat.update(flatten_profile(value, below, f"{name}."))
        else:
            flat[name] = value
    return flat


def _apply(base: dict[str, Any], dotted: str, value: Any) -> None:
    node = base
    *parents, leaf = dotted.split(".")
    for part in parents:
        node = node.setdefault(part, {})
    node[leaf] = value


def _merged(profile: Path, params_file: Path) -> tuple[Params, dict[str, Any]]:
    """params.yaml with the profile applied (validated), and the profile's dotted overrides."""
    try:
        overrides = yaml.safe_load(profile.read_text()) or {}
    except FileNotFoundError:
        raise ParamsError(f"{profile} not found") from None
    merged = yaml.safe_load(params_file.read_text()) or {}
    flat = flatten_profile(overrides, merged)
    for key, value in flat.items():
        _apply(merged, key, value)
    return parse_params(merged, f"{params_file} with {profile}"), flat


def load_profile(profile: Path, params_file: Path = PARAMS_FILE) -> Params:
    """The params a profile gives: params.yaml with the profile's values on top."""
    return _merged(profile, params_file)[0]


def is_applied(profile: Path, params: Params, params_file: Path = PARAMS_FILE) -> bool:
    """Whether `params` already are what the profile gives (applying it changes nothing)."""
    return load_profile(profile, params_file).model_dump() == params.model_dump()


def set_arguments(profile: Path, params_file: Path = PARAMS_FILE) -> list[str]:
    """`-S key=value` arguments; the profile merged into params.yaml must pass the schema."""
    flat = _merged(profile, params_file)[1]
    return [f"-S {key}={json.dumps(value, separators=(',', ':'))}" for key, value in flat.items()]

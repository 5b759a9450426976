"""Reading and writing `AggregateParams` as TOML or YAML files.

A file holds a flat table `name = value` (numbers or lists of numbers, SI units, the field names of
`AggregateParams`). Missing names keep their default, unknown names raise `ValueError`, so a user
can describe only what differs in their own tractor and machine.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import yaml

from hemp_env.physics.params import AggregateParams

SUFFIXES = (".toml", ".yaml", ".yml")


def load_params(path: str | Path) -> AggregateParams:
    """Parameters from a .toml/.yaml/.yml file; unspecified fields take the defaults."""
    path = Path(path)
    _check_suffix(path)
    if not path.is_file():
        raise FileNotFoundError(f"parameter file not found: {path}")
    text = path.read_text(encoding="utf-8")
    try:
        values = tomllib.loads(text) if path.suffix == ".toml" else yaml.safe_load(text)
    except (tomllib.TOMLDecodeError, yaml.YAMLError) as err:
        raise ValueError(f"cannot parse parameter file {path}: {err}") from err
    values = {} if values is None else values
    if not isinstance(values, dict):
        raise ValueError(f"parameter file {path} must hold a table of name = value")
    return AggregateParams.from_dict(values)


def save_params(params: AggregateParams, path: str | Path) -> Path:
    """Write every field of `params` (unbatched) to a .toml/.yaml/.yml file; returns the path."""
    path = Path(path)
    _check_suffix(path)
    values = params.to_dict()
    if path.suffix == ".toml":
        text = _to_toml(values)
    else:
        text = yaml.safe_dump(values, sort_keys=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def _check_suffix(path: Path) -> None:
    if path.suffix not in SUFFIXES:
        raise ValueError(f"parameter file must end in one of {SUFFIXES}, got '{path.name}'")


def _to_toml(values: dict[str, Any]) -> str:
    """A flat TOML table of floats and (nested) lists of floats, with units as comments."""
    import dataclasses

    units = {f.name: f.metadata["unit"] for f in dataclasses.fields(AggregateParams)}
    lines = ["# hemp_env AggregateParams (SI units)"]
    for name, value in values.items():
        lines.append(f"{name} = {_toml_value(value)}  # {units[name]}")
    return "\n".join(lines) + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(float(value))

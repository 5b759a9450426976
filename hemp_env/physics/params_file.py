"""The file format of `AggregateParams.load` and `save`: flat TOML or YAML tables.

A file holds a flat table `name = value` (numbers or lists of numbers, SI units, the field names of
`AggregateParams`). Missing names keep their default, unknown names raise `ValueError`, so a user
can describe only what differs in their own tractor and machine.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import yaml

SUFFIXES = (".toml", ".yaml", ".yml")


def read_table(path: str | Path) -> dict[str, Any]:
    """The `name = value` table of a .toml/.yaml/.yml file (`FileNotFoundError`, or
    `ValueError` naming the file for a bad suffix, syntax or layout)."""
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
    return values


def write_table(values: dict[str, Any], units: dict[str, str], path: str | Path) -> Path:
    """Write the table `values` (numbers and lists of numbers; TOML with `units` as comments)
    to a .toml/.yaml/.yml file; returns the path."""
    path = Path(path)
    _check_suffix(path)
    if path.suffix == ".toml":
        text = _to_toml(values, units)
    else:
        text = yaml.safe_dump(values, sort_keys=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def _check_suffix(path: Path) -> None:
    if path.suffix not in SUFFIXES:
        raise ValueError(f"parameter file must end in one of {SUFFIXES}, got '{path.name}'")


def _to_toml(values: dict[str, Any], units: dict[str, str]) -> str:
    """A flat TOML table of floats and (nested) lists of floats, with units as comments."""
    lines = ["# hemp_env AggregateParams (SI units)"]
    for name, value in values.items():
        lines.append(f"{name} = {_toml_value(value)}  # {units[name]}")
    return "\n".join(lines) + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(float(value))

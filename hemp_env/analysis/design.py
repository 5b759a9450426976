"""Operating point and named design variables (the scalars that analyses vary).

A design variable is a scalar name: an `AggregateParams` field (`"harvester_axle"`) or one
component of a vector field (`"a[1]"`, 0-based: `a[1]` is the paper's a2), or an operating
condition of `OperatingPoint` (`"speed"`, `"stalk_density"`, `"slope"`). `with_values` sets
them functionally, so it works on JAX tracers inside `jit`, `vmap` and `grad`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.physics.operating_point import (
    OPERATING_DOCS,
    OPERATING_NAMES,
    OPERATING_UNITS,
    OperatingPoint,
)
from hemp_env.physics.params import AggregateParams

# Fields that are numerical choices, constants or not part of the straight-motion dynamics;
# they are left out of the default sensitivity set. `drive_no_load_speed` is the trim unknown
# that sets the speed (see trim.py), so its role is taken by the operating speed.
NON_DESIGN_FIELDS = ("gravity", "speed_eps", "turn_rate_eps", "turn_slip_saturation",
                     "max_steering_angle", "drive_no_load_speed")

_NAME = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:\[\s*(\d+)\s*\])?\s*$")


class Variable(NamedTuple):
    """A parsed scalar design variable: `field` of params or operating point, optional index."""

    name: str
    field: str
    index: int | None
    operating: bool


def _field_shapes() -> dict[str, tuple[int, ...]]:
    return {f.name: f.metadata["shape"] for f in dataclasses.fields(AggregateParams)}


def parse_variable(name: str) -> Variable:
    """Parse `"field"` or `"field[k]"`; ValueError for unknown fields or bad indices."""
    match = _NAME.match(name) if isinstance(name, str) else None
    if match is None:
        raise ValueError(f"bad design variable name {name!r}: use 'field' or 'field[k]'")
    field, index = match.group(1), match.group(2)
    index = None if index is None else int(index)
    if field in OPERATING_NAMES:
        if index is not None:
            raise ValueError(f"operating condition '{field}' is a scalar; drop the index")
        return Variable(field, field, None, True)
    shapes = _field_shapes()
    if field not in shapes:
        raise ValueError(f"unknown design variable {field!r}; valid names: "
                         f"{list(OPERATING_NAMES) + list(shapes)}")
    shape = shapes[field]
    if shape == ():
        if index is not None:
            raise ValueError(f"parameter '{field}' is a scalar; drop the index in {name!r}")
        return Variable(field, field, None, False)
    if index is None:
        raise ValueError(f"parameter '{field}' has shape {shape}: name one component, "
                         f"e.g. '{field}[0]'")
    if not 0 <= index < shape[0]:
        raise ValueError(f"index {index} out of range for parameter '{field}' of shape {shape}")
    return Variable(f"{field}[{index}]", field, index, False)


def parse_variables(names: Sequence[str]) -> tuple[Variable, ...]:
    """Parse several names; duplicates raise ValueError."""
    variables = tuple(parse_variable(n) for n in names)
    canonical = [v.name for v in variables]
    duplicates = sorted({n for n in canonical if canonical.count(n) > 1})
    if duplicates:
        raise ValueError(f"design variable(s) named twice: {duplicates}")
    return variables


def default_variables(include_operating: bool = True) -> tuple[str, ...]:
    """Every scalar design parameter (all components of vector fields) and, optionally,
    the operating speed and stalk density: the default set of the sensitivity table."""
    names: list[str] = []
    for f in dataclasses.fields(AggregateParams):
        if f.name in NON_DESIGN_FIELDS:
            continue
        shape = f.metadata["shape"]
        if shape == ():
            names.append(f.name)
        else:
            names.extend(f"{f.name}[{k}]" for k in range(shape[0]))
    if include_operating:
        names.extend(["speed", "stalk_density"])
    return tuple(names)


def get_values(p: AggregateParams, op: OperatingPoint,
               variables: Sequence[Variable]) -> jax.Array:
    """Current values of `variables`, shape (len(variables),), SI units."""
    values = []
    for v in variables:
        source = op if v.operating else p
        value = jnp.asarray(getattr(source, v.field))
        values.append(value if v.index is None else value[..., v.index])
    return jnp.stack(values, axis=-1)


def with_values(p: AggregateParams, op: OperatingPoint, variables: Sequence[Variable],
                values: jax.Array) -> tuple[AggregateParams, OperatingPoint]:
    """(params, operating point) with `variables` set to `values` (len(variables),).

    Pure and traceable: the result's leaves may be tracers (no validation then).
    """
    param_changes: dict[str, jax.Array] = {}
    op_changes: dict[str, jax.Array] = {}
    for k, v in enumerate(variables):
        value = values[k]
        if v.operating:
            op_changes[v.field] = value
            continue
        current = param_changes.get(v.field, jnp.asarray(getattr(p, v.field)))
        if v.index is None:
            param_changes[v.field] = jnp.asarray(value, dtype=current.dtype)
        else:
            param_changes[v.field] = current.at[v.index].set(value)
    return dataclasses.replace(p, **param_changes), dataclasses.replace(op, **op_changes)


class Layout(NamedTuple):
    """Positions of every scalar of (AggregateParams, OperatingPoint) in one flat vector.

    entries: (field, index or None, operating) per flat position; slices: field -> slice.
    """

    entries: tuple[tuple[str, int | None, bool], ...]
    slices: dict[str, slice]


def _make_layout() -> Layout:
    entries: list[tuple[str, int | None, bool]] = []
    slices: dict[str, slice] = {}
    for f in dataclasses.fields(AggregateParams):
        shape = f.metadata["shape"]
        start = len(entries)
        if shape == ():
            entries.append((f.name, None, False))
        else:
            entries.extend((f.name, k, False) for k in range(shape[0]))
        slices[f.name] = slice(start, len(entries))
    for name in OPERATING_NAMES:
        slices[name] = slice(len(entries), len(entries) + 1)
        entries.append((name, None, True))
    return Layout(tuple(entries), slices)


LAYOUT = _make_layout()
FLAT_SIZE = len(LAYOUT.entries)


def flatten(p: AggregateParams, op: OperatingPoint) -> jax.Array:
    """All scalars of (p, op) as one vector (FLAT_SIZE,), in LAYOUT order (unbatched)."""
    parts = []
    for f in dataclasses.fields(AggregateParams):
        parts.append(jnp.ravel(jnp.asarray(getattr(p, f.name), dtype=jnp.result_type(float))))
    for name in OPERATING_NAMES:
        parts.append(jnp.ravel(jnp.asarray(getattr(op, name), dtype=jnp.result_type(float))))
    return jnp.concatenate(parts)


def unflatten(flat: jax.Array) -> tuple[AggregateParams, OperatingPoint]:
    """Inverse of `flatten` (traceable; no validation of traced values)."""
    values = {}
    for f in dataclasses.fields(AggregateParams):
        piece = flat[LAYOUT.slices[f.name]]
        values[f.name] = piece[0] if f.metadata["shape"] == () else piece
    p = _construct(AggregateParams, values)
    op = _construct(OperatingPoint, {n: flat[LAYOUT.slices[n]][0] for n in OPERATING_NAMES})
    return p, op


def _construct(cls, values: dict[str, jax.Array]):
    """Build a frozen dataclass pytree without running concrete validation twice."""
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(_TEMPLATES[cls]),
                                        [values[f.name] for f in dataclasses.fields(cls)])


def flat_index(v: Variable) -> int:
    """Position of a design variable in the flat vector."""
    return LAYOUT.slices[v.field].start + (0 if v.index is None else v.index)


def design_points(base: jax.Array | np.ndarray, variables: Sequence[Variable],
                  values: np.ndarray) -> np.ndarray:
    """Flat vectors (N, FLAT_SIZE): `base` with `variables` set to each row of values (N, k)."""
    values = np.atleast_2d(np.asarray(values, dtype=float))
    if values.shape[-1] != len(variables):
        raise ValueError(f"values must have {len(variables)} columns, got {values.shape}")
    points = np.repeat(np.asarray(base, dtype=float)[None], values.shape[0], axis=0)
    for k, v in enumerate(variables):
        points[:, flat_index(v)] = values[:, k]
    return points


def describe_variable(v: Variable) -> tuple[str, str]:
    """(unit, meaning) of a variable, for tables."""
    if v.operating:
        return OPERATING_UNITS[v.field], OPERATING_DOCS[v.field]
    md = {f.name: f.metadata for f in dataclasses.fields(AggregateParams)}[v.field]
    doc = md["doc"]
    if v.index is not None:
        doc = f"component {v.index} of: {doc}"
    return md["unit"], doc


def check_bounds(variables: Sequence[Variable], lower: Sequence[float],
                 upper: Sequence[float], start: Sequence[float] | None = None) -> None:
    """ValueError unless lower < upper (finite) for every variable and start lies within."""
    if len(lower) != len(variables) or len(upper) != len(variables):
        raise ValueError(f"need one (lower, upper) pair per variable: {len(variables)} variables, "
                         f"{len(lower)} lower and {len(upper)} upper bounds")
    for k, v in enumerate(variables):
        lo, hi = float(lower[k]), float(upper[k])
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError(f"bounds of '{v.name}' must be finite, got ({lo}, {hi})")
        if not lo < hi:
            raise ValueError(f"lower bound of '{v.name}' must be below its upper bound, "
                             f"got ({lo}, {hi})")
        if start is not None and not lo <= float(start[k]) <= hi:
            raise ValueError(f"default value {float(start[k])} of '{v.name}' lies outside its "
                             f"bounds ({lo}, {hi})")



_TEMPLATES = {AggregateParams: AggregateParams.default(), OperatingPoint: OperatingPoint()}

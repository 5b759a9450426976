"""`RowEnvParams` of HempHarvesterCurved-v2: the straight row's `EnvParams` plus the rows to follow.

    params = make_row_env_params(row="random", scenario="typical")   # or "arc:60", a file, ...

`row` names a built-in (`straight`, `arc`, `s_curve`, `clothoid`, `random`, `mixed`; the
curved ones take a radius in metres after a colon, e.g. `arc:-60` for a right-hand arc of 60 m,
default `DEFAULT_RADIUS`), a shipped example row (`field_row_3`, `field_row_7`:
`row_files.SHIPPED_ROWS`), a CSV or GeoJSON file of waypoints (repeated consecutive fixes dropped
and counted in `RowEnvParams.dropped_fixes`), an (K, 2) array of waypoints in metres, or a
`hemp_env.envs.curved.geometry.Row`. `random` is a pool of `pool_size` random rows drawn from
`row_seed`; every episode takes one of them, chosen by its reset key (`row_seed` 0 for
training; evaluations use other seeds, so held-out episodes run on rows never trained on).
`mixed` is the same pool with a quarter of it straight and a quarter arcs (`mixed_rows`: the
shapes of a field's passes, for training).
Every row is checked against the aggregate's minimum turning radius.

A pytree: the rows are a shared table (`RowSet`, never stacked per env); only `env` is
batched when a front end runs per-env parameters (`params_axes`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from hemp_env._names import suggestion
from hemp_env._pytree import pytree_dataclass
from hemp_env.envs.common.env_params import EnvParams, make_env_params
from hemp_env.envs.curved import geometry, row_files

ROW_NAMES = ("straight", "arc", "s_curve", "clothoid", "random", "mixed")
"""Built-in row names of `make_rows`."""
POOLS = ("random", "mixed")
"""Row names that are pools of many rows, drawn from `row_seed` (training and held-out pools)."""
DEFAULT_RADIUS = 40.0
"""Radius (m) of the built-in curved rows (`arc`, `s_curve`, `clothoid`) unless given."""
ROW_LENGTH = 150.0
"""Length (m) of the built-in rows: a 60 s episode at working speed covers about 95 m."""
S_CURVE_LENGTH = 90.0
"""Length (m) of the built-in `s_curve`: 10 m straight, then both bends within one 60 s
episode at working speed."""
POOL_SIZE = 256
"""Random rows in the pool of `row="random"` (and of `"mixed"`)."""
MIXED_ARC_CURVATURE = (1.0 / 200.0, 1.0 / 40.0)
"""Range (1/m) of the arcs' curvature magnitude in the `mixed` pool (uniform, either sign):
the random rows' bound down to a gentle field bend."""
PREVIEW_DISTANCES = (0.0, 2.5, 5.0, 7.5, 10.0, 15.0, 20.0)
"""Look-ahead distances (m along the row, ahead of the header's projection) of the curvature
preview in the curved row's observation."""
PROJECTION_WINDOW = 6
"""Row samples (0.1 m each) searched either side of the last arc length by the projection
(0.6 m): it follows a point that moves up to 0.6 m per control step, 6 m/s at ctrl_dt 0.1 s
(`make_row_env_params` refuses an initial speed above half of that)."""


@pytree_dataclass(meta=("preview", "window", "source", "dropped_fixes"))
class RowEnvParams:
    """env: the `EnvParams` (physics, scenario, reward, timing); rows: the `RowSet` the
    episodes follow; preview: curvature look-ahead distances (m, static); window: projection
    search half-width in samples (static); source: (row, row_seed, pool_size) of
    `make_row_env_params` when `row` was a name or a file (rebuilds the rows, e.g. from a run
    folder), () for rows given as arrays; dropped_fixes: repeated consecutive waypoints dropped
    when the row was read (static).
    """

    env: EnvParams
    rows: geometry.RowSet
    preview: tuple[float, ...] = PREVIEW_DISTANCES
    window: int = PROJECTION_WINDOW
    source: tuple = ()
    dropped_fixes: int = 0

    def replace(self, **changes: Any) -> RowEnvParams:
        return dataclasses.replace(self, **changes)


def params_axes(params: RowEnvParams, batched: bool) -> RowEnvParams | None:
    """vmap `in_axes` prefix of `params`: per-env `env` (batched) or all shared; the rows are
    always shared."""
    if not batched:
        return None
    return params.replace(env=0, rows=None)


def _radius(name: str, value: str | None) -> float:
    if value is None:
        return DEFAULT_RADIUS
    try:
        return float(value)
    except ValueError as err:
        raise ValueError(f"row {name!r}: the radius after ':' must be a number in metres, "
                         f"got {value!r}") from err


def make_rows(row: Any = "random", row_seed: int = 0, pool_size: int = POOL_SIZE,
              length: float = ROW_LENGTH) -> tuple[list[geometry.Row], str, int]:
    """The rows of `row` (see the module docstring), a name for reports and the number of
    repeated waypoints dropped from a row file or waypoints."""
    if isinstance(row, geometry.Row):
        return [row], "custom", 0
    shipped = isinstance(row, str) and row in row_files.SHIPPED_ROWS
    if shipped or isinstance(row, (str, Path)) and (Path(row).suffix.lower() in (
            ".csv", ".geojson", ".json")):
        path = row_files.SHIPPED_ROWS[row] if shipped else Path(row)
        read, dropped = row_files.read_row(path)
        return [read], str(row) if shipped else path.name, dropped
    if isinstance(row, str):
        name, _, value = row.partition(":")
        if name not in ROW_NAMES:
            valid = [*ROW_NAMES, *row_files.SHIPPED_ROWS]
            raise ValueError(f"unknown row {row!r}{suggestion(name, valid)}; valid rows: "
                             f"{valid} (curved ones with ':RADIUS'), a .csv or .geojson file, "
                             f"or (K, 2) waypoints")
        if name in ("random", "mixed"):
            if value:
                raise ValueError(f"row {name!r} takes no radius; set row_seed and pool_size")
            if isinstance(pool_size, bool) or int(pool_size) != pool_size or pool_size < 1:
                raise ValueError(f"pool_size must be a positive integer, got {pool_size!r}")
            if name == "mixed":
                return mixed_rows(int(row_seed), int(pool_size), length), "mixed", 0
            return [geometry.random_row((int(row_seed), i), length=length)
                    for i in range(int(pool_size))], "random", 0
        if name == "straight":
            if value:
                raise ValueError("row 'straight' takes no radius")
            return [geometry.straight(length)], "straight", 0
        radius = _radius(name, value or None)
        if name == "s_curve":
            return [geometry.s_curve(radius, length=S_CURVE_LENGTH, lead=10.0)], row, 0
        builder = {"arc": geometry.arc, "clothoid": geometry.clothoid}[name]
        return [builder(radius, length=length)], row, 0
    try:
        points = np.asarray(row, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"row must be a name, a file, (K, 2) waypoints or a Row, got "
                         f"{type(row).__name__}") from err
    return [geometry.from_waypoints(points)], "waypoints", geometry.drop_repeated(points)[1]


def mixed_rows(row_seed: int, pool_size: int = POOL_SIZE, length: float = ROW_LENGTH
               ) -> list[geometry.Row]:
    """The `mixed` pool: row i is straight when i % 4 == 0, an arc when i % 4 == 1 (curvature
    magnitude uniform in `MIXED_ARC_CURVATURE`, either sign, drawn from (row_seed, i)), else
    the `random` pool's row i. Whole passes are straight and headland-free fields bend gently:
    a pool of only sums of sinusoids never holds a straight line for long."""
    rows = []
    for i in range(pool_size):
        if i % 4 == 0:
            rows.append(geometry.straight(length))
        elif i % 4 == 1:
            rng = np.random.default_rng((row_seed, i))
            curvature = rng.uniform(*MIXED_ARC_CURVATURE) * rng.choice((-1.0, 1.0))
            rows.append(geometry.arc(1.0 / curvature, length=length))
        else:
            rows.append(geometry.random_row((row_seed, i), length=length))
    return rows


def make_row_env_params(row: Any = "random", scenario: str = "typical", *, row_seed: int = 0,
                        pool_size: int = POOL_SIZE, env_params: EnvParams | None = None,
                        preview: tuple[float, ...] = PREVIEW_DISTANCES,
                        **options: Any) -> RowEnvParams:
    """Validated `RowEnvParams`: `env_params`, or `make_env_params(scenario, **options)`, and
    the rows of `row`. `ValueError` for a bad row (what and where) or one the aggregate cannot
    follow (tighter than its minimum turning radius)."""
    env = make_env_params(scenario, **options) if env_params is None else env_params
    rows, _, dropped = make_rows(row, row_seed, pool_size)
    for r in rows:
        geometry.check_followable(r, env.aggregate)
    preview = tuple(float(d) for d in preview)
    if not preview or not all(np.isfinite(preview)) or min(preview) < 0:
        raise ValueError(f"preview distances must be finite and >= 0 m, got {preview}")
    reach = PROJECTION_WINDOW * geometry.SPACING / env.ctrl_dt  # m/s the projection follows
    speed = float(np.max(np.asarray(env.initial_speed)))
    if speed > 0.5 * reach:
        raise ValueError(f"initial speed {speed} m/s is above half of the {reach:.1f} m/s the "
                         f"row projection follows at ctrl_dt {env.ctrl_dt} s")
    source = ((str(row), int(row_seed), int(pool_size)) if isinstance(row, (str, Path))
              else ())
    return RowEnvParams(env=env, rows=geometry.row_set(rows), preview=preview, source=source,
                        dropped_fixes=dropped)

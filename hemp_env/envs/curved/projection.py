"""The Frenet projection onto a row inside jit.

`project(row, point, s_guess, window)`: a local search of `window` samples either side of the
previous arc length, refined on the nearest segment: (arc length s, signed lateral distance
(+ left), tangent heading, curvature). `curvature_at` reads a row's curvature ahead (the
observation's preview).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from hemp_env.envs.curved.geometry import Row, RowSet


class Projection(NamedTuple):
    """Frenet coordinates of a point: s (m), lateral (m, + left), heading and curvature of the
    row there."""

    s: jax.Array
    lateral: jax.Array
    heading: jax.Array
    curvature: jax.Array


def _rows_of(row: Row | RowSet, index: Any) -> tuple[Any, Any, Any, jax.Array]:
    """(xy (R, K, 2), heading (R, K), curvature (R, K), the row index to use)."""
    if isinstance(row, RowSet):
        return row.xy, row.heading, row.curvature, jnp.asarray(index, jnp.int32)
    return row.xy[None], row.heading[None], row.curvature[None], jnp.zeros((), jnp.int32)


def project(row: Row | RowSet, point: jax.Array, s_guess: jax.Array, window: int = 50,
            index: Any = 0) -> Projection:
    """Project `point` (2,) onto the row (row `index` of a `RowSet`), searching the `window`
    segments either side of the sample nearest `s_guess` (jit-able; `window` static). Beyond
    the ends the nearest end segment is extended (s < 0 or s > length)."""
    xy, headings, curvatures, index = _rows_of(row, index)
    k_count = row.s.shape[0]
    spacing = row.s[1] - row.s[0]
    width = min(2 * window + 1, k_count - 1)
    centre = jnp.round(s_guess / spacing).astype(jnp.int32)
    first = jnp.clip(centre - window, 0, k_count - 1 - width)
    zero = jnp.zeros((), jnp.int32)
    points = jax.lax.dynamic_slice(xy, (index, first, zero), (1, width + 1, 2))[0]
    starts, ends = points[:-1], points[1:]
    seg = ends - starts
    t = jnp.sum((point - starts) * seg, axis=1) / jnp.sum(seg * seg, axis=1)
    segment = jnp.arange(width) + first
    # segments at the row's ends extend beyond it; inner ones are clamped to themselves
    low = jnp.where(segment == 0, -jnp.inf, 0.0)
    high = jnp.where(segment == k_count - 2, jnp.inf, 1.0)
    t = jnp.clip(t, low, high)
    foot = starts + t[:, None] * seg
    distance = jnp.sum((point - foot) ** 2, axis=1)
    j = jnp.argmin(distance)
    k = first + j.astype(jnp.int32)
    tj = t[j]
    tangent = seg[j] / jnp.linalg.norm(seg[j])
    offset = point - foot[j]
    lateral = tangent[0] * offset[1] - tangent[1] * offset[0]
    w = jnp.clip(tj, 0.0, 1.0)
    heading_pair = jax.lax.dynamic_slice(headings, (index, k), (1, 2))[0]
    curvature_pair = jax.lax.dynamic_slice(curvatures, (index, k), (1, 2))[0]
    heading = (1 - w) * heading_pair[0] + w * heading_pair[1]
    curvature = (1 - w) * curvature_pair[0] + w * curvature_pair[1]
    return Projection(row.s[k] + tj * spacing, lateral, heading, curvature)


def curvature_at(rows: RowSet, index: Any, s: jax.Array) -> jax.Array:
    """Curvature (1/m) of row `index` at arc lengths `s` (n,), linearly interpolated; held at
    the first sample before the row and zero past the grid's end (rows continue straight)."""
    spacing = rows.s[1] - rows.s[0]
    k_count = rows.s.shape[0]
    position = jnp.clip(s / spacing, 0.0, k_count - 1.0)
    k = jnp.minimum(jnp.floor(position).astype(jnp.int32), k_count - 2)
    w = position - k
    return (1 - w) * rows.curvature[index, k] + w * rows.curvature[index, k + 1]

"""Crop-row geometry: a row is a smooth plane curve by arc length, the centreline of the crop
strip the header must pull (SI units, radians, + left / counter-clockwise; host-side numpy).

A `Row` holds the curve sampled every `spacing` metres of arc length: positions (K, 2),
headings (K,) and curvatures (K,). Built-ins: `straight`, `arc`, `s_curve`, `clothoid`
(straight into an arc through a linear-curvature transition) and `random_row` (smooth random
curvature, bounded curvature and curvature rate, reproducible from its seed); a user's row from
waypoints (`from_waypoints`, (K, 2) metres, a cubic spline through the points resampled by
arc length; repeated consecutive fixes, a tractor standing still, are dropped). Row files
(CSV, GeoJSON) are read by `hemp_env.envs.curved.row_files`. `check_followable` refuses a row
whose curvature is tighter than the aggregate's minimum turning radius and says where.
`row_set` stacks rows into the `RowSet` table the curved core reads inside jit
(`hemp_env.envs.curved.projection`).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

SPACING = 0.1
"""Arc-length step of the row tables (m)."""
REPEAT_TOLERANCE = 0.01
"""Distance (m) below which a waypoint repeats the previous one (a GNSS fix logged while the
tractor stands still, within RTK resolution); `from_waypoints` drops it."""


class Row(NamedTuple):
    """A row sampled by arc length: s (K,) from 0 in `spacing` steps, xy (K, 2), heading (K,)
    (rad, unwrapped), curvature (K,) (1/m)."""

    s: Any
    xy: Any
    heading: Any
    curvature: Any

    @property
    def length(self) -> float:
        return float(np.asarray(self.s)[-1])


def from_curvature(curvature: np.ndarray, spacing: float = SPACING, start: Any = (0.0, 0.0),
                   heading: float = 0.0) -> Row:
    """The row whose curvature at s_k = k spacing is `curvature[k]` (K,), integrated exactly
    for a piecewise-linear heading (midpoint heading per step, chord length)."""
    kappa = np.asarray(curvature, dtype=np.float64)
    if kappa.ndim != 1 or kappa.size < 2:
        raise ValueError("a row needs at least 2 curvature samples")
    if not np.all(np.isfinite(kappa)):
        raise ValueError("row curvature has non-finite values")
    dtheta = 0.5 * (kappa[1:] + kappa[:-1]) * spacing
    theta = heading + np.concatenate([[0.0], np.cumsum(dtheta)])
    mid = theta[:-1] + 0.5 * dtheta
    chord = spacing * np.sinc(dtheta / (2.0 * np.pi))  # chord of an arc of length `spacing`
    steps = chord[:, None] * np.stack([np.cos(mid), np.sin(mid)], axis=1)
    xy = np.asarray(start, dtype=np.float64) + np.concatenate([np.zeros((1, 2)),
                                                               np.cumsum(steps, axis=0)])
    s = spacing * np.arange(kappa.size)
    return Row(s, xy, theta, kappa)


def _samples(length: float, spacing: float) -> np.ndarray:
    if not (math.isfinite(length) and length > spacing):
        raise ValueError(f"row length must be finite and > {spacing} m, got {length}")
    return spacing * np.arange(int(round(length / spacing)) + 1)


def straight(length: float = 200.0, spacing: float = SPACING) -> Row:
    """A straight row along +x."""
    return from_curvature(np.zeros_like(_samples(length, spacing)), spacing)


def arc(radius: float, length: float = 150.0, spacing: float = SPACING) -> Row:
    """A circular arc of `radius` (m; > 0 turns left, < 0 right)."""
    if radius == 0 or not math.isfinite(radius):
        raise ValueError(f"arc radius must be finite and non-zero, got {radius}")
    return from_curvature(np.full_like(_samples(length, spacing), 1.0 / radius), spacing)


def clothoid(radius: float, straight_length: float = 30.0, transition: float = 30.0,
             length: float = 150.0, spacing: float = SPACING) -> Row:
    """Straight for `straight_length`, curvature rising linearly over `transition` metres,
    then the arc of `radius`."""
    if radius == 0 or transition <= 0:
        raise ValueError("clothoid needs a non-zero radius and a positive transition")
    s = _samples(length, spacing)
    ramp = np.clip((s - straight_length) / transition, 0.0, 1.0)
    return from_curvature(ramp / radius, spacing)


def s_curve(radius: float = 40.0, length: float = 200.0, lead: float = 20.0,
            spacing: float = SPACING) -> Row:
    """Straight lead-in, then one smooth left and one smooth right bend (curvature
    +-1/radius, a full sine period over the rest of the row)."""
    s = _samples(length, spacing)
    phase = np.clip((s - lead) / (length - lead), 0.0, 1.0)
    return from_curvature(np.sin(2.0 * np.pi * phase) / abs(radius), spacing)


def random_row(seed: int | tuple[int, ...], length: float = 200.0,
               max_curvature: float = 1.0 / 40.0, max_curvature_rate: float = 1.0 / 400.0,
               lead: float = 10.0, spacing: float = SPACING) -> Row:
    """A smooth random row: a sum of random sinusoids in curvature, scaled so that |kappa|
    <= max_curvature (1/m) and |dkappa/ds| <= max_curvature_rate (1/m^2), straight for the
    first `lead` metres (blended in smoothly). Reproducible from `seed` (an int or a tuple of
    ints, as numpy's `default_rng` takes it)."""
    rng = np.random.default_rng(seed)
    s = _samples(length, spacing)
    wavelengths = rng.uniform(40.0, 160.0, size=4)
    phases = rng.uniform(0.0, 2.0 * np.pi, size=4)
    weights = rng.normal(size=4)
    waves = np.sum(weights[:, None] * np.sin(2 * np.pi * s[None] / wavelengths[:, None]
                                             + phases[:, None]), axis=0)
    blend = 0.5 - 0.5 * np.cos(np.pi * np.clip(s / max(lead, spacing), 0.0, 1.0))
    kappa = blend * waves
    rate = np.max(np.abs(np.diff(kappa))) / spacing
    scale = min(max_curvature / max(np.max(np.abs(kappa)), 1e-12),
                max_curvature_rate / max(rate, 1e-12))
    return from_curvature(kappa * scale, spacing)


def drop_repeated(points: Any, tolerance: float = REPEAT_TOLERANCE, what: str = "row waypoints",
                  item: str = "row waypoint") -> tuple[np.ndarray, int]:
    """Waypoints (K, 2) without those within `tolerance` m of the previous kept one, and how
    many were dropped. `ValueError` for a wrong shape or non-finite values (with the index),
    naming the points `what` and one of them `item`."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"{what} must be an array of shape (K, 2) metres, got {pts.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
    if bad.size:
        raise ValueError(f"{item} {bad[0]} is not finite: {pts[bad[0]].tolist()}")
    keep = [0] if len(pts) else []
    for k in range(1, len(pts)):
        if np.linalg.norm(pts[k] - pts[keep[-1]]) >= tolerance:
            keep.append(k)
    return pts[keep], len(pts) - len(keep)


def from_waypoints(points: Any, spacing: float = SPACING) -> Row:
    """The row through waypoints (K, 2) in metres: a cubic spline through them by chord
    length, resampled every `spacing` metres of arc length. Repeated consecutive waypoints
    (closer than `REPEAT_TOLERANCE`) are dropped (`read_row` counts them). `ValueError` for
    fewer than 2 distinct points or non-finite values (with their index)."""
    from scipy.interpolate import CubicSpline

    pts, dropped = drop_repeated(points)
    if pts.shape[0] < 2:
        repeated = f" ({dropped} repeated fixes dropped)" if dropped else ""
        raise ValueError(f"a row needs at least 2 distinct waypoints, got {pts.shape[0]}"
                         f"{repeated}")
    chords = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    u = np.concatenate([[0.0], np.cumsum(chords)])
    spline = CubicSpline(u, pts, bc_type="not-a-knot")
    dense = np.linspace(0.0, u[-1], max(int(u[-1] / spacing) * 10, 20) + 1)
    d1 = spline(dense, 1)
    speed = np.linalg.norm(d1, axis=1)
    arclength = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1])
                                                 * np.diff(dense))])
    s = spacing * np.arange(int(arclength[-1] / spacing) + 1)
    u_at = np.interp(s, arclength, dense)
    xy, first, second = spline(u_at), spline(u_at, 1), spline(u_at, 2)
    heading = np.unwrap(np.arctan2(first[:, 1], first[:, 0]))
    cross = first[:, 0] * second[:, 1] - first[:, 1] * second[:, 0]
    curvature = cross / np.maximum(np.linalg.norm(first, axis=1), 1e-12) ** 3
    return Row(s, xy, heading, curvature)


def min_turning_radius(p: Any) -> float:
    """The tractor's kinematic minimum turning radius at full steering lock (m): rear-axle
    radius wheelbase / tan(max steering angle)."""
    return float(np.asarray(p.tractor_wheelbase)) / math.tan(float(np.asarray(
        p.max_steering_angle)))


def check_followable(row: Row, p: Any) -> None:
    """`ValueError` naming the first arc length where the row turns tighter than the
    aggregate can (`min_turning_radius`)."""
    limit = 1.0 / min_turning_radius(p)
    kappa = np.abs(np.asarray(row.curvature))
    too_tight = np.flatnonzero(kappa > limit)
    if too_tight.size:
        k = too_tight[0]
        raise ValueError(f"row curvature {kappa[k]:.4f} 1/m (radius {1 / kappa[k]:.2f} m) at "
                         f"arc length {float(np.asarray(row.s)[k]):.1f} m is tighter than the "
                         f"aggregate's minimum turning radius {1 / limit:.2f} m")


def as_arrays(row: Row, dtype: Any = None) -> Row:
    """The row's tables as JAX arrays (for use inside jit)."""
    return Row(*(jnp.asarray(x, dtype) for x in row))


class RowSet(NamedTuple):
    """R rows on one arc-length grid, for use inside jit: s (K,) m; xy (R, K, 2) m; heading
    (R, K) rad; curvature (R, K) 1/m; length (R,) m, each row's own length (a shorter row is
    continued straight beyond its end to fill the grid)."""

    s: Any
    xy: Any
    heading: Any
    curvature: Any
    length: Any

    @property
    def count(self) -> int:
        return int(np.shape(self.length)[0])

    def row(self, index: int) -> Row:
        """Row `index` on the host, cut to its own length."""
        k = int(round(float(np.asarray(self.length)[index]) / float(np.asarray(self.s)[1])))
        return Row(*(np.asarray(x)[..., :k + 1] if x is self.s else np.asarray(x)[index, :k + 1]
                     for x in (self.s, self.xy, self.heading, self.curvature)))


def row_set(rows: list[Row], dtype: Any = None) -> RowSet:
    """Stack rows with the same spacing into a `RowSet` of JAX arrays (`dtype`: JAX's default
    float unless given)."""
    if not rows:
        raise ValueError("a row set needs at least one row")
    spacings = {round(float(np.asarray(r.s)[1] - np.asarray(r.s)[0]), 12) for r in rows}
    if len(spacings) != 1:
        raise ValueError(f"rows of a set must share one spacing, got {sorted(spacings)}")
    spacing = spacings.pop()
    k_count = max(len(np.asarray(r.s)) for r in rows)
    xy, heading, curvature = [], [], []
    for r in rows:
        r_xy, r_heading = np.asarray(r.xy), np.asarray(r.heading)
        pad = k_count - r_xy.shape[0]
        extra = spacing * np.arange(1, pad + 1)
        tangent = np.array([np.cos(r_heading[-1]), np.sin(r_heading[-1])])
        xy.append(np.concatenate([r_xy, r_xy[-1] + extra[:, None] * tangent]))
        heading.append(np.concatenate([r_heading, np.full(pad, r_heading[-1])]))
        curvature.append(np.concatenate([np.asarray(r.curvature), np.zeros(pad)]))
    dtype = jnp.result_type(float) if dtype is None else dtype
    return RowSet(*(jnp.asarray(x, dtype) for x in (
        spacing * np.arange(k_count), np.stack(xy), np.stack(heading), np.stack(curvature),
        [r.length for r in rows])))

"""The aggregate's outlines against the field's polygons: the bodies' plan-view rectangles
placed by the model's kinematics (`hemp_env.physics.kinematics`), inside jit and, for the
planner's boundary check, on the host along whole paths (the same function, vmapped), and the
JAX form of `field.planning.polygon.signed_distance`.

    points = outline_points(p, q, footprint)            # (5, 8, 2): `BODIES` order
    d = signed_distance(edges, points.reshape(-1, 2))    # (40,) m, + inside; edges =
                                                         # polygon_edges(polygon) (M, 7)
    path_points = outlines(p, path_q, footprint)        # host numpy (K, 5, 8, 2), float64
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.physics.kinematics import axle_points, header_point, joints
from hemp_env.physics.params import AggregateParams


@dataclasses.dataclass(frozen=True)
class Footprint:
    """Plan-view outlines of the bodies as rectangles (m; estimates from the drawings the
    renderer uses and the machines' overall sizes).

    tractor_nose / tractor_tail: ahead of the front axle / behind the rear axle;
    tractor_half_width: MTZ-80 overall width 1.97 m / 2; harvester_tail: frame behind the
    harvester axle (from the hitch O2); harvester_half_width: track 1.6 m + tyres; header_depth:
    along the harvester axis; header_margin: beyond the working width on each side (dividers);
    hitch_half_length / hitch_half_width: the turntable axle's wheels about O4; trailer_nose /
    trailer_tail: ahead of the king pin / behind the trailer's axle; trailer_half_width: a
    2.2 m platform / 2. clearance: the distance every outline keeps from the field boundary."""

    tractor_nose: float = 0.7
    tractor_tail: float = 0.6
    tractor_half_width: float = 0.985
    harvester_tail: float = 0.6
    harvester_half_width: float = 0.95
    header_depth: float = 0.6
    header_margin: float = 0.05
    hitch_half_length: float = 0.5
    hitch_half_width: float = 1.05
    trailer_nose: float = 0.4
    trailer_tail: float = 1.0
    trailer_half_width: float = 1.1
    clearance: float = 0.3


BODIES = ("tractor", "harvester", "header", "hitch", "trailer")
"""The outlines checked, in `outlines` order."""


def _box(centre: jax.Array, forward: jax.Array, ahead: float, behind: float, left: float,
         right: float) -> jax.Array:
    """(8, 2) corners and edge midpoints of a rectangle about `centre` (2,) along `forward`."""
    normal = jnp.stack([-forward[1], forward[0]])
    along = jnp.array([ahead, ahead, ahead, 0.5 * (ahead - behind), -behind, -behind, -behind,
                       0.5 * (ahead - behind)], forward.dtype)
    across = jnp.array([left, 0.5 * (left - right), -right, -right, -right, 0.5 * (left - right),
                        left, left], forward.dtype)
    return centre + along[:, None] * forward + across[:, None] * normal


def outline_points(p: AggregateParams, q: jax.Array, f: Footprint) -> jax.Array:
    """Outline points (5, 8, 2) of tractor, harvester, header, hitch mechanism and trailer
    (`BODIES`) for the configuration q (6,); 8 points per rectangle (corners, edge midpoints)."""
    axles, joint, header = axle_points(p, q), joints(p, q), header_point(p, q)
    e = jnp.stack([jnp.cos(q[2:6]), jnp.sin(q[2:6])], axis=1)
    wheelbase = p.tractor_wheelbase
    half_header = 0.5 * p.working_width + f.header_margin
    return jnp.stack([
        _box(axles[0], e[0], f.tractor_nose, wheelbase + f.tractor_tail, f.tractor_half_width,
             f.tractor_half_width),
        _box(joint[0], e[1], 0.0, p.harvester_axle + f.harvester_tail, f.harvester_half_width,
             f.harvester_half_width),
        _box(header, e[1], 0.5 * f.header_depth, 0.5 * f.header_depth, half_header, half_header),
        _box(axles[3], e[2], f.hitch_half_length, f.hitch_half_length, f.hitch_half_width,
             f.hitch_half_width),
        _box(joint[2], e[3], f.trailer_nose, p.trailer_axle + f.trailer_tail,
             f.trailer_half_width, f.trailer_half_width),
    ])


HOST_BATCH = 256
"""Smallest batch of the host `outlines`; longer paths are padded to the next power of two, so
that the planner's many path lengths share a few compiled programs."""


@functools.partial(jax.jit, static_argnums=2)
def _outlines_batch(p: AggregateParams, q: jax.Array, footprint: Footprint) -> jax.Array:
    return jax.vmap(lambda one: outline_points(p, one, footprint))(q)


def outlines(p: AggregateParams, q: np.ndarray, footprint: Footprint = Footprint()
             ) -> np.ndarray:
    """`outline_points` of configurations q (K, 6) on the host: (K, 5, 8, 2) float64 numpy
    (the planner's boundary check along a path)."""
    q = np.asarray(q, np.float64).reshape(-1, 6)
    k = len(q)
    if k == 0:
        return np.zeros((0, len(BODIES), 8, 2))
    size = max(HOST_BATCH, 1 << (k - 1).bit_length())
    padded = np.concatenate([q, np.repeat(q[-1:], size - k, axis=0)])
    with jax.enable_x64(True):
        return np.asarray(_outlines_batch(p, jnp.asarray(padded), footprint), np.float64)[:k]


def polygon_edges(polygon: np.ndarray) -> np.ndarray:
    """The edge table (M, 7) of a polygon (M, 2) for `signed_distance`: start x, y, edge
    vector x, y, 1 / squared length, end y, dx/dy (0 for a horizontal edge). Host numpy."""
    a = np.asarray(polygon, np.float64)
    b = np.roll(a, -1, axis=0)
    seg = b - a
    dxdy = np.divide(seg[:, 0], seg[:, 1], out=np.zeros(len(a)), where=seg[:, 1] != 0)
    return np.stack([a[:, 0], a[:, 1], seg[:, 0], seg[:, 1], 1.0 / np.sum(seg * seg, 1),
                     b[:, 1], dxdy], axis=1)


def signed_distance(edges: jax.Array, points: jax.Array) -> jax.Array:
    """Distance (m) of each point (N, 2) to the boundary of the polygon of `edges` (M, 7,
    `polygon_edges`), + inside (even-odd rule): (N,)."""
    ax, ay, sx, sy, inv, by, dxdy = (edges[:, i] for i in range(7))
    rx = points[:, :1] - ax
    ry = points[:, 1:] - ay
    t = jnp.clip((rx * sx + ry * sy) * inv, 0.0, 1.0)
    gx, gy = rx - t * sx, ry - t * sy
    nearest = jnp.sqrt(jnp.min(gx * gx + gy * gy, axis=1))
    py = points[:, 1:]
    straddle = (ay > py) != (by > py)
    crossing = straddle & (points[:, :1] < ax + ry * dxdy)
    inside = jnp.sum(crossing.astype(jnp.int32), axis=1) % 2 == 1
    return jnp.where(inside, nearest, -nearest)

"""The aggregate's outlines against the field's polygons inside jit (JAX forms of
`field.chain.outlines` and `field.polygon.signed_distance`).

    points = outline_points(p, q, footprint)            # (5, 8, 2): `chain.BODIES` order
    d = signed_distance(edges, points.reshape(-1, 2))    # (40,) m, + inside; edges =
                                                         # polygon_edges(polygon) (M, 7)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.envs.field.planning.chain import Footprint
from hemp_env.physics.kinematics import axle_points, header_point, joints
from hemp_env.physics.params import AggregateParams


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
    """Outline points (5, 8, 2) of tractor, harvester, header, hitch mechanism and trailer for
    the configuration q (6,), as `field.chain.outlines` places them."""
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

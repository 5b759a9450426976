"""Plane kinematics of the four-body chain (seed paper eq. 3 and 8).

`q = (x1, y1, beta1, beta2, beta3, beta4)`: C1 = (x1, y1), beta_i the angle of body i's axis
with Ox. Unit vectors: `e_i = (cos beta_i, sin beta_i)` forward, `n_i = (-sin, cos)` to the left.
All positions are in metres in the field frame; functions accept a single `q` of shape (6,).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hemp_env.params import AggregateParams

# Index of the body each axle belongs to (tractor front, tractor rear, harvester, hitch, trailer).
AXLE_BODY = (0, 0, 1, 2, 3)
N_FORCE_POINTS = 10  # 5 axles, header, 4 mass centres (in this order, see force_points)


def axes(q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Forward and left unit vectors of the four bodies: two arrays of shape (4, 2)."""
    beta = q[2:6]
    forward = jnp.stack([jnp.cos(beta), jnp.sin(beta)], axis=-1)
    left = jnp.stack([-jnp.sin(beta), jnp.cos(beta)], axis=-1)
    return forward, left


def joints(p: AggregateParams, q: jax.Array) -> jax.Array:
    """Joint positions O2 (tractor hitch), O3 (harvester rear hitch), O4 (king pin): (3, 2) m."""
    e, _ = axes(q)
    c1 = q[0:2]
    o2 = c1 - (p.l[0] - p.a[0]) * e[0]
    o3 = o2 - p.l[1] * e[1]
    o4 = o3 - p.l[2] * e[2]
    return jnp.stack([o2, o3, o4])


def mass_centres(p: AggregateParams, q: jax.Array) -> jax.Array:
    """Mass centres C1..C4 (paper eq. 3): (4, 2) m."""
    e, _ = axes(q)
    o = joints(p, q)
    c1 = q[0:2]
    c2 = o[0] - p.a[1] * e[1]
    c3 = o[1] - p.a[2] * e[2]
    c4 = o[2] - p.a[3] * e[3]
    return jnp.stack([c1, c2, c3, c4])


def axle_points(p: AggregateParams, q: jax.Array) -> jax.Array:
    """Axle centres (tractor front, tractor rear, harvester, hitch, trailer rear): (5, 2) m."""
    e, _ = axes(q)
    o = joints(p, q)
    c1 = q[0:2]
    front = c1 + p.a[0] * e[0]
    rear = front - p.tractor_wheelbase * e[0]
    harvester = o[0] - p.harvester_axle * e[1]
    hitch = o[1] - p.hitch_axle * e[2]
    trailer = o[2] - p.trailer_axle * e[3]
    return jnp.stack([front, rear, harvester, hitch, trailer])


def header_point(p: AggregateParams, q: jax.Array) -> jax.Array:
    """Centre of the pulling apparatus (header), offset to the right of the harvester axis: (2,)."""
    e, n = axes(q)
    o2 = joints(p, q)[0]
    return o2 - p.header_behind * e[1] - p.header_offset * n[1]


def force_points(p: AggregateParams, q: jax.Array) -> jax.Array:
    """Every point where a force acts: 5 axles, the header, C1..C4, stacked as (10, 2) m."""
    return jnp.concatenate(
        [axle_points(p, q), header_point(p, q)[None], mass_centres(p, q)], axis=0
    )


def point_velocities(p: AggregateParams, q: jax.Array, qd: jax.Array,
                     points=force_points) -> jax.Array:
    """Field-frame velocities of `points(p, q)` for generalised velocity `qd`: (k, 2) m/s."""
    _, velocity = jax.jvp(lambda qq: points(p, qq), (q,), (qd,))
    return velocity


def joint_angles(q: jax.Array) -> jax.Array:
    """Articulation angles beta1-beta2, beta2-beta3, beta3-beta4 (rad): (..., 3)."""
    beta = q[..., 2:6]
    return beta[..., :-1] - beta[..., 1:]


def forward_speed(qd: jax.Array, q: jax.Array) -> jax.Array:
    """Speed of the tractor's mass centre along its own axis (m/s): (...,)."""
    return qd[..., 0] * jnp.cos(q[..., 2]) + qd[..., 1] * jnp.sin(q[..., 2])

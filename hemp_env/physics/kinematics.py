"""Plane kinematics of the four-body chain (seed paper eq. 3 and 8).

`q = (x1, y1, beta1, beta2, beta3, beta4)`: (x1, y1) the point of the tractor's axis a1 behind
its front axle, beta_i the angle of body i's axis with Ox. Unit vectors:
`e_i = (cos beta_i, sin beta_i)` forward, `n_i = (-sin, cos)` to the left. Each mass centre C_i
lies `mass_centre_lateral[i]` to the right of its point on the body axis (C1 = (x1, y1) when
that offset is zero). Positions are in metres in the field frame.

Layout: coordinates first, batch last. A single configuration `q` has shape (6,) and gives
e.g. `mass_centres` of shape (4, 2); a batch of configurations `q` of shape (6, *batch) gives
(4, 2, *batch). Parameters may be unbatched or carry a leading batch (`p.m` of shape
(*batch, 4)); `body_first` moves their per-body axis to the front so both broadcast.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hemp_env.physics.linalg import copied_once_if_batched
from hemp_env.physics.params import AggregateParams

# Index of the body each axle belongs to (tractor front, tractor rear, harvester, hitch, trailer).
AXLE_BODY = (0, 0, 1, 2, 3)
# Body of each force point: 5 axles, header (harvester), C1..C4.
POINT_BODY = (*AXLE_BODY, 1, 0, 1, 2, 3)
N_FORCE_POINTS = len(POINT_BODY)


def body_first(values: jax.Array, like: jax.Array | None = None) -> jax.Array:
    """A per-body/per-axle parameter (*param_batch, k) rearranged to (k, *param_batch).

    With `like` (an array of shape (n, *batch), e.g. q), unit axes are inserted after k so that
    the result broadcasts against per-item values of shape (k, *batch).
    """
    values = jnp.moveaxis(jnp.asarray(values), -1, 0)
    return values if like is None else align_items(values, like)


def align_items(values: jax.Array, like: jax.Array) -> jax.Array:
    """Per-item values (k, *param_batch) with unit axes inserted to broadcast with (n, *batch)."""
    missing = like.ndim - values.ndim
    return values.reshape(values.shape[:1] + (1,) * missing + values.shape[1:])


def body_trig(q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(cos, sin) of the body angles beta1..beta4, each (4, *batch); in a batched caller
    evaluated once for all their uses (`linalg.copied_once_if_batched`: the chain's 4 x 4
    angle matrices read each one 8 times)."""
    beta = q[2:6]
    trig = copied_once_if_batched(jnp.concatenate([jnp.cos(beta), jnp.sin(beta)]))
    return trig[:4], trig[4:]


def axes(q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Forward and left unit vectors of the four bodies: two arrays of shape (4, 2, *batch)."""
    cos, sin = body_trig(q)
    return jnp.stack([cos, sin], axis=1), jnp.stack([-sin, cos], axis=1)


def joints(p: AggregateParams, q: jax.Array) -> jax.Array:
    """Joint positions O2 (tractor hitch), O3 (harvester rear hitch), O4 (king pin): (3, 2)."""
    e, _ = axes(q)
    a, l = body_first(p.a, q), body_first(p.l, q)
    o2 = q[0:2] - (l[0] - a[0]) * e[0]
    o3 = o2 - l[1] * e[1]
    o4 = o3 - l[2] * e[2]
    return jnp.stack([o2, o3, o4])


def mass_centres(p: AggregateParams, q: jax.Array) -> jax.Array:
    """Mass centres C1..C4 (paper eq. 3, each also `mass_centre_lateral` to the right of its
    body axis): (4, 2, *batch) m."""
    e, n = axes(q)
    o = joints(p, q)
    a = body_first(p.a, q)
    on_axis = jnp.stack([q[0:2], o[0] - a[1] * e[1], o[1] - a[2] * e[2], o[2] - a[3] * e[3]])
    return on_axis - body_first(p.mass_centre_lateral, q)[:, None] * n


def axle_points(p: AggregateParams, q: jax.Array) -> jax.Array:
    """Axle centres (tractor front, tractor rear, harvester, hitch, trailer rear): (5, 2)."""
    e, _ = axes(q)
    o = joints(p, q)
    front = q[0:2] + body_first(p.a, q)[0] * e[0]
    rear = front - p.tractor_wheelbase * e[0]
    harvester = o[0] - p.harvester_axle * e[1]
    hitch = o[1] - p.hitch_axle * e[2]
    trailer = o[2] - p.trailer_axle * e[3]
    return jnp.stack([front, rear, harvester, hitch, trailer])


def header_point(p: AggregateParams, q: jax.Array) -> jax.Array:
    """Centre of the pulling apparatus (header), right of the harvester axis: (2, *batch)."""
    e, n = axes(q)
    o2 = joints(p, q)[0]
    return o2 - p.header_behind * e[1] - p.header_offset * n[1]


def force_points(p: AggregateParams, q: jax.Array) -> jax.Array:
    """Every point where a force acts: 5 axles, the header, C1..C4, stacked as (10, 2)."""
    return jnp.concatenate(
        [axle_points(p, q), header_point(p, q)[None], mass_centres(p, q)], axis=0
    )


def point_velocities(p: AggregateParams, q: jax.Array, qd: jax.Array,
                     points=force_points) -> jax.Array:
    """Field-frame velocities of `points(p, q)` for generalised velocity `qd`: (k, 2) m/s."""
    _, velocity = jax.jvp(lambda qq: points(p, qq), (q,), (qd,))
    return velocity


def coordinate_jacobian(function, q: jax.Array) -> jax.Array:
    """Per-configuration Jacobian of `function(q)` (shape (*s, *batch)): (6, *s, *batch).

    Column j is the directional derivative along the j-th coordinate (one forward-mode JVP each,
    written as a loop: faster on CPU than a vmap over tangents); configurations of a batch stay
    independent.
    """
    columns = []
    for j in range(6):
        tangent = jnp.zeros_like(q).at[j].set(1.0)
        columns.append(jax.jvp(function, (q,), (tangent,))[1])
    return jnp.stack(columns)


def joint_angles(q: jax.Array) -> jax.Array:
    """Articulation angles beta1-beta2, beta2-beta3, beta3-beta4 (rad): (..., 3), q (..., 6)."""
    beta = q[..., 2:6]
    return beta[..., :-1] - beta[..., 1:]


def forward_speed(qd: jax.Array, q: jax.Array) -> jax.Array:
    """Speed of the tractor's mass centre along its own axis (m/s): (...,), q and qd (..., 6)."""
    return qd[..., 0] * jnp.cos(q[..., 2]) + qd[..., 1] * jnp.sin(q[..., 2])

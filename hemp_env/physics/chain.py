"""Closed-form mechanics of the aggregate as a planar chain of rigid bodies (the fast path).

Every point the model uses is affine in the body axes,
`P_k(q) = r1 + sum_j (along_kj e_j + across_kj n_j)`, with r1 = (x1, y1) the tractor's mass
centre, e_j / n_j the forward / left unit vectors of body j and constant lengths
`along`, `across` (k, 4) fixed by the geometry (the table of `point_lengths`, checked against
`kinematics.force_points`). From them, exactly:

- velocities `v_k = r1' + sum_j beta_j' (along_kj n_j - across_kj e_j)`;
- virtual work `Q_xy = sum_k F_k`, `Q_beta_j = sum_k along_kj F_k.n_j - across_kj F_k.e_j`;
- with c_ij the `along` lengths of mass centre C_i, `A_j = sum_i m_i c_ij` and
  `B_jk = sum_i m_i c_ij c_ik`: `M = [[m_tot 1, G], [G^T, (B + diag I) o cos(beta_j - beta_k)]]`
  with column j of G equal to A_j n_j, and `h_xy = -sum_j A_j beta_j'^2 e_j`,
  `h_beta_k = -sum_j B_kj beta_j'^2 sin(beta_j - beta_k)`;
- `M qdd = Q - h` is solved by eliminating (x1, y1) (their block is m_tot times the identity):
  a 4 x 4 SPD solve of the Schur complement `(B + diag I - A A^T / m_tot) o cos(beta_j - beta_k)`.

`lagrangian` derives M and h from the kinetic energy by autodiff; tests/test_chain.py checks
this module against it and against forward/reverse passes through `kinematics` to round-off. It
exists for speed (benchmarks/rhs_speed.py): fewer, larger fused loops than the autodiff graph.

Layout as in `kinematics`: q, qd (6, *batch); lengths (k, 4, *param_batch).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from hemp_env.physics.kinematics import (
    N_FORCE_POINTS,
    body_first,
)
from hemp_env.physics.linalg import solve_spd, sum_items
from hemp_env.physics.params import AggregateParams

CENTRES = slice(N_FORCE_POINTS - 4, N_FORCE_POINTS)
"""Rows of the mass centres C1..C4 among `kinematics.force_points`."""


class Chain(NamedTuple):
    """Constant lengths and mass moments of the chain (a pytree).

    along, across: (10, 4, *param_batch) m, the lengths of the force points along / across the
    body axes; mass_total: (*param_batch,) kg; first_moment A: (4, *param_batch) kg m;
    second_moment B + diag(I): (4, 4, *param_batch) kg m^2; reduced: the Schur complement's
    constant factor B + diag(I) - A A^T / m_tot, (4, 4, *param_batch) kg m^2.
    """

    along: jax.Array
    across: jax.Array
    mass_total: jax.Array
    first_moment: jax.Array
    second_moment: jax.Array
    reduced: jax.Array


def point_lengths(p: AggregateParams) -> tuple[jax.Array, jax.Array]:
    """(along, across) lengths of `kinematics.force_points`, each (10, 4, *param_batch) m.

    Read off the chain of `kinematics`: O2 = C1 - (l1 - a1) e1, O3 = O2 - l2 e2,
    O4 = O3 - l3 e3; each point lies on its body's axis a fixed length from that body's front
    joint, the header also `header_offset` to the right (tests/test_chain.py checks the table
    against `force_points` at arbitrary configurations).
    """
    a, l = body_first(p.a), body_first(p.l)
    zero = jnp.zeros_like(a[0])
    to_o2 = -(l[0] - a[0])

    def row(*lengths):
        return jnp.stack(list(lengths) + [zero] * (4 - len(lengths)))

    along = jnp.stack([
        row(a[0]),                                        # front axle
        row(a[0] - p.tractor_wheelbase),                  # rear axle
        row(to_o2, -p.harvester_axle),                    # harvester axle
        row(to_o2, -l[1], -p.hitch_axle),                 # hitch axle
        row(to_o2, -l[1], -l[2], -p.trailer_axle),        # trailer axle
        row(to_o2, -p.header_behind),                     # header
        row(zero),                                        # C1
        row(to_o2, -a[1]),                                # C2
        row(to_o2, -l[1], -a[2]),                         # C3
        row(to_o2, -l[1], -l[2], -a[3]),                  # C4
    ])
    header = N_FORCE_POINTS - 5
    across = jnp.zeros_like(along).at[header, 1].set(-p.header_offset)
    return along, across


def chain_model(p: AggregateParams) -> Chain:
    """The `Chain` of parameters `p` (cheap: evaluate once per step, reuse for every stage)."""
    along, across = point_lengths(p)
    c = along[CENTRES]  # (4 bodies i, 4 angles j, *batch)
    m, inertia = body_first(p.m), body_first(p.I)
    m_i = m[:, None]
    mass_total = sum_items(m, axis=0)
    first = sum_items(m_i * c, axis=0)  # (4, *batch)
    second = sum_items(m_i[:, :, None] * c[:, :, None] * c[:, None, :], axis=0)
    eye = jnp.eye(4, dtype=second.dtype).reshape((4, 4) + (1,) * (m.ndim - 1))
    second = second + eye * inertia[None, :]
    reduced = second - first[:, None] * first[None, :] / mass_total
    return Chain(along, across, mass_total, first, second, reduced)


def _aligned(chain: Chain, q: jax.Array) -> Chain:
    """The chain's arrays with unit axes inserted so they broadcast against (…, *batch)."""
    def align(x: jax.Array, items: int) -> jax.Array:
        missing = (q.ndim - 1) - (x.ndim - items)
        return x.reshape(x.shape[:items] + (1,) * missing + x.shape[items:])

    return Chain(align(chain.along, 2), align(chain.across, 2), align(chain.mass_total, 0),
                 align(chain.first_moment, 1), align(chain.second_moment, 2),
                 align(chain.reduced, 2))


def _trig(q: jax.Array) -> tuple[jax.Array, jax.Array]:
    return jnp.cos(q[2:6]), jnp.sin(q[2:6])


def point_velocities(chain: Chain, q: jax.Array, qd: jax.Array) -> jax.Array:
    """Velocities of the force points, (10, 2, *batch) m/s."""
    ch = _aligned(chain, q)
    cos, sin = _trig(q)
    rate = qd[2:6]
    vx = qd[0] - sum_items(rate * (ch.along * sin + ch.across * cos), axis=1)
    vy = qd[1] + sum_items(rate * (ch.along * cos - ch.across * sin), axis=1)
    return jnp.stack([vx, vy], axis=1)


def virtual_work(chain: Chain, q: jax.Array, forces: jax.Array) -> jax.Array:
    """Generalised forces (6, *batch) of point forces (10, 2, *batch) N: J(q)^T F."""
    ch = _aligned(chain, q)
    cos, sin = _trig(q)
    fx, fy = forces[:, 0][:, None], forces[:, 1][:, None]  # (10, 1, *batch)
    turning = (cos * sum_items(ch.along * fy - ch.across * fx, axis=0)
               - sin * sum_items(ch.along * fx + ch.across * fy, axis=0))
    return jnp.concatenate([sum_items(forces, axis=0), turning])


def _angle_cos(cos: jax.Array, sin: jax.Array) -> jax.Array:
    """cos(beta_j - beta_k), (4, 4, *batch)."""
    return cos[:, None] * cos[None, :] + sin[:, None] * sin[None, :]


def mass_matrix(chain: Chain, q: jax.Array) -> jax.Array:
    """M(q) (6, 6, *batch) in closed form (the same matrix as `lagrangian.mass_matrix`)."""
    ch = _aligned(chain, q)
    cos, sin = _trig(q)
    batch = jnp.broadcast_shapes(q.shape[1:], ch.mass_total.shape)
    mt = jnp.broadcast_to(ch.mass_total, batch)
    zero = jnp.zeros(batch, q.dtype)
    g = jnp.stack([-ch.first_moment * sin, ch.first_moment * cos])  # (2, 4, *batch)
    top = jnp.concatenate([jnp.stack([jnp.stack([mt, zero]), jnp.stack([zero, mt])]), g], axis=1)
    bottom = jnp.concatenate([jnp.swapaxes(g, 0, 1), ch.second_moment * _angle_cos(cos, sin)],
                             axis=1)
    return jnp.concatenate([top, jnp.broadcast_to(bottom, (4, 6) + batch)], axis=0)


def bias_forces(chain: Chain, q: jax.Array, qd: jax.Array) -> jax.Array:
    """h(q, qd) (6, *batch): centrifugal terms in closed form (as `lagrangian.bias_forces`)."""
    ch = _aligned(chain, q)
    cos, sin = _trig(q)
    spin = qd[2:6] ** 2
    hx = -sum_items(ch.first_moment * spin * cos, axis=0)
    hy = -sum_items(ch.first_moment * spin * sin, axis=0)
    b = ch.second_moment  # the diagonal multiplies sin(0) = 0
    s_sum = sum_items(b * (spin * sin)[None, :], axis=1)  # sum_j B_kj w_j^2 sin_j, (4, *batch)
    c_sum = sum_items(b * (spin * cos)[None, :], axis=1)
    turning = -(cos * s_sum - sin * c_sum)
    return jnp.concatenate([jnp.stack([hx, hy]), turning])


def accelerations(chain: Chain, q: jax.Array, qd: jax.Array, Q: jax.Array) -> jax.Array:
    """qdd (6, *batch) solving M(q) qdd = Q - h(q, qd), by the Schur complement of (x1, y1)."""
    ch = _aligned(chain, q)
    cos, sin = _trig(q)
    rhs = Q - bias_forces(chain, q, qd)
    a = ch.first_moment
    reduced_rhs = rhs[2:] - a * (cos * rhs[1] - sin * rhs[0]) / ch.mass_total
    beta_dd = solve_spd(ch.reduced * _angle_cos(cos, sin), reduced_rhs)
    x_dd = (rhs[0] + sum_items(a * beta_dd * sin, axis=0)) / ch.mass_total
    y_dd = (rhs[1] - sum_items(a * beta_dd * cos, axis=0)) / ch.mass_total
    return jnp.concatenate([jnp.stack([x_dd, y_dd]), beta_dd])


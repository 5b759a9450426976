"""Closed-form mechanics of the aggregate as a planar chain of rigid bodies (the fast path).

Every point the model uses is affine in the body axes,
`P_k(q) = r1 + sum_j (along_kj e_j + across_kj n_j)`, with r1 = (x1, y1) the tractor's axis
point of `kinematics`, e_j / n_j the forward / left unit vectors of body j and constant lengths
`along`, `across` (k, 4) fixed by the geometry (the table of `point_lengths`, checked against
`kinematics.force_points`). From them, exactly:

- velocities `v_k = r1' + sum_j beta_j' (along_kj n_j - across_kj e_j)`;
- virtual work `Q_xy = sum_k F_k`, `Q_beta_j = sum_k along_kj F_k.n_j - across_kj F_k.e_j`;
- with c_ij, d_ij the `along`, `across` lengths of mass centre C_i (d_ii = -mass_centre_lateral_i,
  else 0), the moments `A_j = sum_i m_i c_ij`, `D_j = sum_i m_i d_ij`,
  `B_jk = sum_i m_i (c_ij c_ik + d_ij d_ik)` and `S_jk = sum_i m_i (c_ij d_ik - d_ij c_ik)`
  (antisymmetric), and d_jk = beta_j - beta_k:
  `M = [[m_tot 1, G], [G^T, (B + diag I) o cos d + S o sin d]]` with column j of G equal to
  `A_j n_j - D_j e_j`, `h_xy = -sum_j beta_j'^2 (A_j e_j + D_j n_j)` and
  `h_beta_k = -sum_j beta_j'^2 (B_kj sin d_jk + S_kj cos d_jk)`;
- `M qdd = Q - h` is solved by eliminating (x1, y1) (their block is m_tot times the identity):
  a 4 x 4 SPD solve of the Schur complement `R o cos d + R_s o sin d`, with
  `R = B + diag I - (A A^T + D D^T) / m_tot` and `R_s = S - (A D^T - D A^T) / m_tot`.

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
    body_trig,
)
from hemp_env.physics.linalg import solve_spd, sum_items
from hemp_env.physics.params import AggregateParams

CENTRES = slice(N_FORCE_POINTS - 4, N_FORCE_POINTS)
"""Rows of the mass centres C1..C4 among `kinematics.force_points`."""


class Chain(NamedTuple):
    """Constant lengths and mass moments of the chain (a pytree).

    along, across: (10, 4, *param_batch) m, the lengths of the force points along / across the
    body axes; mass_total: (*param_batch,) kg; first_moment A and first_moment_across D:
    (4, *param_batch) kg m; second_moment B + diag(I) and the antisymmetric second_moment_skew
    S: (4, 4, *param_batch) kg m^2; reduced R and reduced_skew R_s: the Schur complement's
    constant factors of cos and sin of the angle differences, (4, 4, *param_batch) kg m^2
    (module docstring).
    """

    along: jax.Array
    across: jax.Array
    mass_total: jax.Array
    first_moment: jax.Array
    second_moment: jax.Array
    reduced: jax.Array
    first_moment_across: jax.Array
    second_moment_skew: jax.Array
    reduced_skew: jax.Array


def point_lengths(p: AggregateParams) -> tuple[jax.Array, jax.Array]:
    """(along, across) lengths of `kinematics.force_points`, each (10, 4, *param_batch) m.

    Read off the chain of `kinematics`: O2 = r1 - (l1 - a1) e1, O3 = O2 - l2 e2,
    O4 = O3 - l3 e3; each point lies on its body's axis a fixed length from that body's front
    joint, the header also `header_offset` and each C_i `mass_centre_lateral[i]` to the right
    (tests/test_chain.py checks the table against `force_points` at arbitrary configurations).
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
    bodies = jnp.arange(4)
    across = across.at[CENTRES.start + bodies, bodies].set(-body_first(p.mass_centre_lateral))
    return along, across


def chain_model(p: AggregateParams) -> Chain:
    """The `Chain` of parameters `p` (cheap: evaluate once per step, reuse for every stage)."""
    along, across = point_lengths(p)
    c, d = along[CENTRES], across[CENTRES]  # (4 bodies i, 4 angles j, *batch)
    m, inertia = body_first(p.m), body_first(p.I)
    mass_total = sum_items(m, axis=0)
    first, first_across = _first_moment(m, c), _first_moment(m, d)  # (4, *batch)
    second = _second_moment(m, c, c) + _second_moment(m, d, d)
    skew = _second_moment(m, c, d) - _second_moment(m, d, c)
    eye = jnp.eye(4, dtype=second.dtype).reshape((4, 4) + (1,) * (m.ndim - 1))
    second = second + eye * inertia[None, :]
    reduced = second - (_outer(first, first) + _outer(first_across, first_across)) / mass_total
    reduced_skew = skew - (_outer(first, first_across) - _outer(first_across, first)) / mass_total
    return Chain(along, across, mass_total, first, second, reduced, first_across, skew,
                 reduced_skew)


def _first_moment(m: jax.Array, lengths: jax.Array) -> jax.Array:
    """sum_i m_i lengths_ij: (4, *batch) from m (4, *batch) and lengths (4, 4, *batch)."""
    return sum_items(m[:, None] * lengths, axis=0)


def _second_moment(m: jax.Array, u: jax.Array, v: jax.Array) -> jax.Array:
    """sum_i m_i u_ij v_ik: (4, 4, *batch) from m (4, *batch) and u, v (4, 4, *batch)."""
    return sum_items(m[:, None, None] * u[:, :, None] * v[:, None, :], axis=0)


def _outer(u: jax.Array, v: jax.Array) -> jax.Array:
    """u_j v_k: (4, 4, *batch) from u, v (4, *batch)."""
    return u[:, None] * v[None, :]


def _aligned(chain: Chain, q: jax.Array) -> Chain:
    """The chain's arrays with unit axes inserted so they broadcast against (…, *batch)."""
    def align(x: jax.Array, items: int) -> jax.Array:
        missing = (q.ndim - 1) - (x.ndim - items)
        return x.reshape(x.shape[:items] + (1,) * missing + x.shape[items:])

    return Chain(align(chain.along, 2), align(chain.across, 2), align(chain.mass_total, 0),
                 align(chain.first_moment, 1), align(chain.second_moment, 2),
                 align(chain.reduced, 2), align(chain.first_moment_across, 1),
                 align(chain.second_moment_skew, 2), align(chain.reduced_skew, 2))


def _trig(q: jax.Array) -> tuple[jax.Array, jax.Array]:
    return body_trig(q)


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


def _angle_sin(cos: jax.Array, sin: jax.Array) -> jax.Array:
    """sin(beta_j - beta_k), (4, 4, *batch)."""
    return sin[:, None] * cos[None, :] - cos[:, None] * sin[None, :]


def _angle_matrix(cos_factor: jax.Array, sin_factor: jax.Array, cos: jax.Array,
                  sin: jax.Array) -> jax.Array:
    """cos_factor o cos(beta_j - beta_k) + sin_factor o sin(beta_j - beta_k), (4, 4, *batch)."""
    return cos_factor * _angle_cos(cos, sin) + sin_factor * _angle_sin(cos, sin)


def mass_matrix(chain: Chain, q: jax.Array) -> jax.Array:
    """M(q) (6, 6, *batch) in closed form (the same matrix as `lagrangian.mass_matrix`)."""
    ch = _aligned(chain, q)
    cos, sin = _trig(q)
    batch = jnp.broadcast_shapes(q.shape[1:], ch.mass_total.shape)
    mt = jnp.broadcast_to(ch.mass_total, batch)
    zero = jnp.zeros(batch, q.dtype)
    a, d = ch.first_moment, ch.first_moment_across
    g = jnp.stack([-a * sin - d * cos, a * cos - d * sin])  # (2, 4, *batch)
    top = jnp.concatenate([jnp.stack([jnp.stack([mt, zero]), jnp.stack([zero, mt])]), g], axis=1)
    rotation = _angle_matrix(ch.second_moment, ch.second_moment_skew, cos, sin)
    bottom = jnp.concatenate([jnp.swapaxes(g, 0, 1), rotation], axis=1)
    return jnp.concatenate([top, jnp.broadcast_to(bottom, (4, 6) + batch)], axis=0)


def bias_forces(chain: Chain, q: jax.Array, qd: jax.Array) -> jax.Array:
    """h(q, qd) (6, *batch): centrifugal terms in closed form (as `lagrangian.bias_forces`)."""
    ch = _aligned(chain, q)
    cos, sin = _trig(q)
    spin = qd[2:6] ** 2
    a, d = ch.first_moment * spin, ch.first_moment_across * spin
    hx = -(sum_items(a * cos, axis=0) - sum_items(d * sin, axis=0))
    hy = -(sum_items(a * sin, axis=0) + sum_items(d * cos, axis=0))
    b, s = ch.second_moment, ch.second_moment_skew  # the diagonals multiply sin(0) and S_kk = 0

    def weighted(factor: jax.Array, trig: jax.Array) -> jax.Array:
        return sum_items(factor * (spin * trig)[None, :], axis=1)  # sum_j F_kj w_j^2 trig_j

    turning = (-(cos * weighted(b, sin) - sin * weighted(b, cos))
               - (cos * weighted(s, cos) + sin * weighted(s, sin)))
    return jnp.concatenate([jnp.stack([hx, hy]), turning])


def accelerations(chain: Chain, q: jax.Array, qd: jax.Array, Q: jax.Array) -> jax.Array:
    """qdd (6, *batch) solving M(q) qdd = Q - h(q, qd), by the Schur complement of (x1, y1)."""
    ch = _aligned(chain, q)
    cos, sin = _trig(q)
    rhs = Q - bias_forces(chain, q, qd)
    a, d = ch.first_moment, ch.first_moment_across
    coupling = a * (cos * rhs[1] - sin * rhs[0]) - d * (cos * rhs[0] + sin * rhs[1])  # G^T rhs
    reduced_rhs = rhs[2:] - coupling / ch.mass_total
    beta_dd = solve_spd(_angle_matrix(ch.reduced, ch.reduced_skew, cos, sin), reduced_rhs)
    x_dd = (rhs[0] + sum_items(a * beta_dd * sin, axis=0)
            + sum_items(d * beta_dd * cos, axis=0)) / ch.mass_total
    y_dd = (rhs[1] - sum_items(a * beta_dd * cos, axis=0)
            + sum_items(d * beta_dd * sin, axis=0)) / ch.mass_total
    return jnp.concatenate([jnp.stack([x_dd, y_dd]), beta_dd])


"""Trim: the steady straight motion of the aggregate at a given operating point.

In steady straight motion along +x at speed V every body keeps a constant angle beta_i (the
crab angles that let the tyres balance the yawing moment of the offset header draft), all yaw
rates are zero and the front wheels hold a constant steering angle alpha. With
`q = (0, 0, beta1..beta4)` and `qd = (V, 0, 0, 0, 0, 0)` the six equations of motion give
six conditions `qdd = 0`, i.e. `Q - h = 0` (generalised forces balance the Coriolis and
centrifugal terms), for six unknowns:

    x = (beta1, beta2, beta3, beta4, alpha, drive_no_load_speed).

The speed is imposed through the drive: `drive_no_load_speed` (the gear/throttle setting of the
falling governor characteristic) is the sixth unknown, so any speed the traction allows can be
trimmed. `hold_drive=True` instead keeps the parameter file's drive setting and solves for
the speed it gives (the sixth unknown is then V). The position (x1, y1) and the travel
direction are free by the translation and rotation invariance of level-ground motion; the
trim fixes them at the origin and +x.

The system is solved by Newton's method with the autodiff Jacobian; `jax.lax.custom_root`
makes the solution differentiable by the implicit function theorem, so gradients of anything
computed at the trim with respect to the parameters are exact and cheap.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.physics.dynamics import bias_forces, generalized_forces
from hemp_env.physics.forces import FieldConditions
from hemp_env.physics.operating_point import OperatingPoint
from hemp_env.physics.params import N_AXLES, AggregateParams
from hemp_env.physics.statics import static_axle_loads

MAX_ITERATIONS = 40
MAX_ANGLE_STEP = 0.05  # rad: Newton steps in the angles are clipped to this for robustness


class Trim(NamedTuple):
    """Steady straight motion along +x (all SI, radians).

    beta (..., 4): body angles beta1..beta4; alpha (...): steering angle;
    drive_no_load_speed (...): drive setting giving this speed (m/s); speed (...): travel speed
    of C1 (m/s); residual (...): largest generalised force imbalance |Q - h| left by the
    solver (N or N m; the forces involved are of order 1e3-1e4).
    """

    beta: jax.Array
    alpha: jax.Array
    drive_no_load_speed: jax.Array
    speed: jax.Array
    residual: jax.Array


def field_conditions(op: OperatingPoint) -> FieldConditions:
    """Constant field conditions of an operating point (no soil disturbance)."""
    density = jnp.asarray(op.stalk_density, dtype=jnp.result_type(float))
    return FieldConditions(density, jnp.asarray(op.slope, dtype=density.dtype),
                           jnp.zeros(N_AXLES, dtype=density.dtype))


def trim_state(trim: Trim) -> jax.Array:
    """Full state (12,) = (q, qd) of the trimmed motion, C1 at the origin."""
    dtype = trim.beta.dtype
    q = jnp.concatenate([jnp.zeros(2, dtype), trim.beta])
    qd = jnp.zeros(6, dtype).at[0].set(trim.speed)
    return jnp.concatenate([q, qd])


def trimmed_params(p: AggregateParams, trim: Trim) -> AggregateParams:
    """`p` with the drive setting of the trim (what the tractor driver sets for this speed)."""
    return dataclasses.replace(p, drive_no_load_speed=trim.drive_no_load_speed)


def _unpack(x: jax.Array, p: AggregateParams, speed: jax.Array, hold_drive: bool):
    """(params, state, alpha) for the unknown vector x (6,)."""
    if hold_drive:
        params, v = p, x[5]
    else:
        params, v = dataclasses.replace(p, drive_no_load_speed=x[5]), speed
    q = jnp.concatenate([jnp.zeros(2, x.dtype), x[:4]])
    qd = jnp.zeros(6, x.dtype).at[0].set(v)
    return params, jnp.concatenate([q, qd]), x[4]


def trim_residual(x: jax.Array, p: AggregateParams, op: OperatingPoint,
                  hold_drive: bool = False) -> jax.Array:
    """Generalised force imbalance Q - h (6,) [N, N, N m x 4] of the candidate steady motion
    x (6,). Zero exactly where the accelerations M^-1 (Q - h) vanish (M is invertible), and
    cheaper to differentiate than the accelerations (no derivative of the mass matrix)."""
    params, state, alpha = _unpack(x, p, jnp.asarray(op.speed, x.dtype), hold_drive)
    q, qd = state[:6], state[6:]
    return (generalized_forces(params, q, qd, alpha, field_conditions(op))
            - bias_forces(params, q, qd))


def _newton(residual, x0: jax.Array, speed_step: jax.Array, tolerance: float) -> jax.Array:
    """Newton iterations until the step is below `tolerance` (relative for the speed entry).

    Steps are scaled down (direction kept) so that no angle moves by more than MAX_ANGLE_STEP
    and the drive setting / speed by no more than `speed_step` per iteration.
    """
    limits = jnp.concatenate([jnp.full(5, MAX_ANGLE_STEP, x0.dtype), speed_step[None]])

    def step(x):
        jac, r = jax.jacfwd(lambda y: (residual(y), residual(y)), has_aux=True)(x)
        dx = -jnp.linalg.solve(jac, r)
        ratio = jnp.max(jnp.abs(dx) / limits)
        scale = jnp.minimum(1.0, 1.0 / jnp.maximum(ratio, 1e-300))
        return x + scale * dx, jnp.max(jnp.abs(dx) / (1.0 + jnp.abs(x)))

    def cond(carry):
        _, size, k = carry
        return (size > tolerance) & (k < MAX_ITERATIONS) & jnp.isfinite(size)

    def body(carry):
        x, _, k = carry
        x, size = step(x)
        return x, size, k + 1

    x, _, _ = jax.lax.while_loop(cond, body, (x0, jnp.asarray(1.0e30, x0.dtype), 0))
    return x


def _drive_guess(p: AggregateParams, op: OperatingPoint, speed: jax.Array) -> jax.Array:
    """Drive setting whose governor force balances the straight-line resistance at `speed`.

    With the bodies aligned and the drive set to the speed (no traction), the x-row of Q - h
    is minus the total resistance R; the tanh governor gives R at
    drive = speed + (limit / slope) artanh(R / limit), R / limit clipped below 1.
    """
    x = jnp.zeros(6, speed.dtype).at[5].set(speed)
    resistance = -trim_residual(x, p, op)[0]
    limit = p.adhesion * static_axle_loads(p)[1] * jnp.cos(op.slope)
    share = jnp.clip(resistance / limit, -0.99, 0.99)
    return speed + limit / p.drive_governor_slope * jnp.arctanh(share)


def solve_trim(p: AggregateParams, op: OperatingPoint | None = None,
               hold_drive: bool = False) -> Trim:
    """Trim of steady straight motion at `op` (default: 1.5 m/s, nominal yield, level).

    Traceable (jit/vmap/grad through the implicit function theorem). Check `residual`
    (or use `check_trim`) before trusting a result: a speed the traction cannot reach or a
    geometry without a straight-motion equilibrium leaves it large or non-finite.
    """
    op = OperatingPoint() if op is None else op
    dtype = jnp.result_type(float)
    speed = jnp.asarray(op.speed, dtype)
    # Initial guess: aligned bodies, straight wheels, governor balancing the resistance.
    if hold_drive:
        drive = jnp.asarray(p.drive_no_load_speed, dtype)
        last = jnp.maximum(2.0 * drive - _drive_guess(p, op, drive), 0.5 * drive)
    else:
        last = _drive_guess(p, op, speed)
    x0 = jnp.zeros(6, dtype).at[5].set(last)
    tolerance = 1e-13 if dtype == jnp.float64 else 1e-5
    speed_step = 0.1 * jnp.abs(last) + 0.05

    def residual(x):
        return trim_residual(x, p, op, hold_drive)

    def tangent_solve(linear, rhs):
        return jnp.linalg.solve(jax.jacfwd(linear)(rhs), rhs)

    x = jax.lax.custom_root(residual, x0,
                            lambda f, guess: _newton(f, guess, speed_step, tolerance),
                            tangent_solve)
    final = jnp.max(jnp.abs(residual(jax.lax.stop_gradient(x))))
    if hold_drive:
        drive, v = jnp.asarray(p.drive_no_load_speed, dtype), x[5]
    else:
        drive, v = x[5], speed
    return Trim(beta=x[:4], alpha=x[4], drive_no_load_speed=drive, speed=v, residual=final)


TRIM_VECTOR = ("beta1", "beta2", "beta3", "beta4", "alpha", "drive_no_load_speed", "speed")


def trim_vector(trim: Trim) -> jax.Array:
    """The trim as a vector (7,) in TRIM_VECTOR order (rad, m/s)."""
    return jnp.concatenate([trim.beta, jnp.stack([trim.alpha, trim.drive_no_load_speed,
                                                  trim.speed])])


def trim_from_vector(vector: jax.Array, residual: float | jax.Array = 0.0) -> Trim:
    """Inverse of `trim_vector` (e.g. for a trim from `sensitivity.metrics_jacobian`)."""
    vector = jnp.asarray(vector)
    return Trim(beta=vector[:4], alpha=vector[4], drive_no_load_speed=vector[5],
                speed=vector[6], residual=jnp.asarray(residual, vector.dtype))


TRIM_TOLERANCE = 1e-3  # N, N m: largest force imbalance a converged float64 trim may leave
TRIM_TOLERANCE_FLOAT32 = 1e-2
"""The same for a float32 trim: forces of order 1e4 N carry round-off of about 1e-3 N there."""


def check_trim(trim: Trim, tolerance: float | None = None) -> None:
    """ValueError unless the (unbatched) trim converged and the steering stays small;
    `tolerance` (N) defaults to the one of the trim's precision."""
    if tolerance is None:
        single = np.asarray(trim.residual).dtype == np.float32
        tolerance = TRIM_TOLERANCE_FLOAT32 if single else TRIM_TOLERANCE
    residual = float(np.max(np.asarray(trim.residual)))
    if not np.isfinite(residual) or residual > tolerance:
        raise ValueError(f"no steady straight motion found (largest force imbalance left "
                         f"{residual:.3g} N); the speed may exceed what the traction allows")
    if not np.all(np.abs(np.asarray(trim.alpha)) < np.pi / 4):
        raise ValueError(f"trim needs an implausible steering angle "
                         f"{np.degrees(np.asarray(trim.alpha))} deg")


def trim_table(trim: Trim) -> dict[str, float]:
    """Plain numbers for reports (angles in degrees)."""
    beta = np.degrees(np.asarray(trim.beta))
    return {
        "speed_m_s": float(trim.speed),
        "alpha_deg": float(np.degrees(trim.alpha)),
        "beta1_deg": float(beta[0]), "beta2_deg": float(beta[1]),
        "beta3_deg": float(beta[2]), "beta4_deg": float(beta[3]),
        "joint_angle_12_deg": float(beta[0] - beta[1]),
        "joint_angle_23_deg": float(beta[1] - beta[2]),
        "joint_angle_34_deg": float(beta[2] - beta[3]),
        "drive_no_load_speed_m_s": float(trim.drive_no_load_speed),
        "residual_force_N": float(trim.residual),
    }


solve_trim_jit = jax.jit(solve_trim, static_argnames="hold_drive")
"""`solve_trim` compiled once per process (shared by the CLI and `response`)."""

"""Open-loop simulation of the aggregate: `simulate(p, alpha, duration, ...)`.

The integrator is classical RK4 at a fixed step `dt` (default `SIM_DT`, chosen by the
convergence study in `benchmarks/convergence.py` against scipy's DOP853) inside `lax.scan`;
RK4 at 0.01 s is stable even at start from rest, where the tyres' lateral damping is stiffest.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env._compile import jit
from hemp_env.physics.dynamics import model_state, state_derivative
from hemp_env.physics.forces import FieldConditions
from hemp_env.physics.integrators import INTEGRATORS
from hemp_env.physics.kinematics import forward_speed, joint_angles
from hemp_env.physics.params import AggregateParams

SIM_DT = 0.01
"""Default integration step (s); see the convergence study in README / benchmarks."""


class Trajectory(NamedTuple):
    """A simulated run with n steps (n + 1 samples including t = 0).

    t (n+1,) s; q (n+1, 6) = (x1 m, y1 m, beta1..beta4 rad); qd (n+1, 6) their rates;
    alpha (n,) steering angle applied over each step (rad); speed (n+1,) tractor forward speed
    (m/s); joint_angles (n+1, 3) beta1-beta2, beta2-beta3, beta3-beta4 (rad); tyre_slip
    (n+1, 5) transient slip angles of the relaxed tyres (rad), (n+1, 0) when the parameters
    have no relaxation length.
    """

    t: jax.Array
    q: jax.Array
    qd: jax.Array
    alpha: jax.Array
    speed: jax.Array
    joint_angles: jax.Array
    tyre_slip: jax.Array


def straight_motion_state(speed: float | jax.Array) -> tuple[jax.Array, jax.Array]:
    """(q0, qd0) of the aggregate lying straight on Ox and moving along +x at `speed` (m/s)."""
    speed = jnp.asarray(speed, dtype=jnp.result_type(float))
    q0 = jnp.zeros(6, dtype=speed.dtype)
    return q0, q0.at[0].set(speed)


def simulate(p: AggregateParams, alpha: Any, duration: float, q0: Any = None, qd0: Any = None,
             external_forces: bool = True, conditions: FieldConditions | None = None,
             dt: float = SIM_DT, integrator: str = "rk4") -> Trajectory:
    """Integrate the Lagrange equations from (q0, qd0) for `duration` seconds.

    Args:
        p: parameters.
        alpha: steering angle (rad), a scalar or an array of shape (n,), one value per step,
            with n = round(duration / dt).
        duration: simulated time (s), > 0; a Python number (it fixes the number of steps).
        q0, qd0: initial coordinates and rates, (6,); default at rest on Ox (the paper's start).
            Relaxed tyres (`p.relaxation_length` > 0) start at the steady slip of (q0, qd0).
        external_forces: False simulates the free mechanical system (no tyres, drive, crop).
        conditions: field conditions held constant over the run (default nominal).
        dt: integration step (s).
        integrator: "rk4" (classical, the default) or "rkc2" (4-stage Runge-Kutta-Chebyshev,
            stable for steps up to about 0.1 s at working speed; see `integrators`).
    Raises:
        ValueError: for non-finite or wrongly shaped inputs, or a bad duration/step.
    """
    n_steps = _check_duration(duration, dt)
    if integrator not in INTEGRATORS:
        raise ValueError(f"unknown integrator '{integrator}'; valid: {sorted(INTEGRATORS)}")
    dtype = jnp.result_type(float)
    q0 = jnp.zeros(6, dtype) if q0 is None else _check_vector("q0", q0, (6,))
    qd0 = jnp.zeros(6, dtype) if qd0 is None else _check_vector("qd0", qd0, (6,))
    alpha = _check_vector("alpha", alpha, None)
    if alpha.ndim == 0:
        alpha = jnp.full((n_steps,), alpha, dtype)
    elif alpha.shape != (n_steps,):
        raise ValueError(f"alpha must be a scalar or have shape ({n_steps},) (one value per "
                         f"step of {dt} s over {duration} s), got {alpha.shape}")
    conditions = FieldConditions.nominal() if conditions is None else conditions
    state0 = jnp.concatenate([jnp.asarray(q0, dtype), jnp.asarray(qd0, dtype)])
    state0 = model_state(p, state0, alpha[0])
    states = _integrate(p, jnp.asarray(alpha, dtype), state0, conditions,
                        jnp.asarray(dt, dtype), external_forces, integrator)
    q, qd = states[:, :6], states[:, 6:12]
    t = jnp.arange(n_steps + 1, dtype=dtype) * dt
    return Trajectory(t=t, q=q, qd=qd, alpha=alpha, speed=forward_speed(qd, q),
                      joint_angles=joint_angles(q), tyre_slip=states[:, 12:])


@jit(static_argnames=("external_forces", "integrator"))
def _integrate(p: AggregateParams, alpha_steps: jax.Array, state0: jax.Array,
               conditions: FieldConditions, dt: jax.Array, external_forces: bool,
               integrator: str) -> jax.Array:
    """States (n+1, 12 or 17) from fixed steps of size dt with one alpha per step."""
    method = INTEGRATORS[integrator]

    def step(state, alpha):
        def f(s):
            return state_derivative(p, s, alpha, conditions, external_forces)

        new_state = method(f, state, dt)
        return new_state, new_state

    _, states = jax.lax.scan(step, state0, alpha_steps)
    return jnp.concatenate([state0[None], states], axis=0)


def _check_duration(duration: float, dt: float) -> int:
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite positive number of seconds, got {duration}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite positive number of seconds, got {dt}")
    n_steps = int(round(duration / dt))
    if n_steps < 1:
        raise ValueError(f"duration {duration} s is shorter than one step of {dt} s")
    return n_steps


def _check_vector(name: str, value: Any, shape: tuple[int, ...] | None) -> jax.Array:
    """Convert to an array; if concrete, check shape and finiteness with a clear error."""
    if isinstance(value, jax.core.Tracer):
        return value
    array = np.asarray(value, dtype=np.float64)
    if shape is not None and array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or infinite values: {array.tolist()}")
    return jnp.asarray(array, dtype=jnp.result_type(float))

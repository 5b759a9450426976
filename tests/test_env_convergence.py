"""The env's control step converges at RK4's order in sim_dt on drawn `hard` aggregates: the
steering actuator and the traction work are integrated with the physics (float64)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.straight import core

SEEDS = (3, 11, 29, 47)
STEPS = 15


def _final_states(sim_dt: float) -> np.ndarray:
    """(physics, steering angle, traction energy / 1e4) after STEPS control steps of a fixed
    command sequence (large steps: the actuator's rate limit binds) from each seed's reset,
    (len(SEEDS), 19)."""
    params = make_env_params("hard", sim_dt=sim_dt)
    keys = jax.vmap(jax.random.key)(jnp.asarray(SEEDS))
    _, state = jax.vmap(core.reset_env, in_axes=(0, None))(keys, params)
    commands = jnp.asarray(0.8 * np.sign(np.sin(0.9 * np.arange(STEPS) + 0.3)))

    def step(state, inputs):
        t, command = inputs
        step_keys = jax.vmap(lambda k: jax.random.fold_in(k, t))(keys)
        actions = jnp.full(len(SEEDS), command)
        _, state, *_ = jax.vmap(core.step_env, in_axes=(0, 0, 0, None))(
            step_keys, state, actions, params)
        return state, None

    state, _ = jax.jit(lambda s: jax.lax.scan(step, s, (jnp.arange(STEPS), commands)))(state)
    return np.concatenate([np.asarray(state.physics), np.asarray(state.steering_angle)[:, None],
                           np.asarray(state.traction_energy)[:, None] * 1e-4], axis=1)


def test_control_step_converges_at_fourth_order_on_hard_aggregates():
    default = make_env_params("hard")
    assert default.integrator == "rk4" and default.n_substeps == 1
    dt = default.sim_dt
    reference = _final_states(dt / 10)  # 10x finer
    errors = [np.max(np.abs(_final_states(h) - reference), axis=1) for h in (dt, dt / 2)]
    order = np.log2(errors[0] / errors[1])
    assert np.all(np.isfinite(order)) and np.all(np.abs(order - 4.0) < 0.6), order

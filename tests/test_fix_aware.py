"""Riding through GNSS faults (`agents.control.fix_aware`): without faults a fix-aware controller
is the controller; through outages and float periods the dead-reckoned position follows the
truth where the readings do not, and the closed loop keeps the header on the row; the JAX
residual core's fix-aware LQI is the numpy one; the evaluation gives the flag to those that use
it and drops it for agents trained without it."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.control.fix_aware import (
    FixAwarePolicy,
    WithFixQuality,
    WithoutFixQuality,
    fix_quality_index,
    observing_fix_quality,
)
from agents.control.lqr import LQI_WEIGHT, LQRPolicy
from agents.evaluation.policies import is_trained, resolve_policies
from hemp_env.envs import core, gnss
from hemp_env.envs.env_params import make_env_params
from hemp_env.envs.observation import OBS_INDEX

N_ENVS, STEPS = 8, 300
DENSE = {"float_rate": 0.05, "outage_rate": 0.15, "latency_rate": 0.0}
"""Frequent float periods and outages (latency steps are reported as fixed: not seen)."""


def _params(faults):
    return make_env_params("field", gnss_faults=faults, observe_fix_quality=True)


@jax.jit
def _reset(keys, params):
    return jax.vmap(core.reset_env, in_axes=(0, None))(keys, params)


@jax.jit
def _step(keys, state, actions, params):
    return jax.vmap(core.step_env, in_axes=(0, 0, 0, None))(keys, state, actions, params)


def _closed_loop(policy, params, steps=STEPS, seed=3):
    """N_ENVS envs under `policy` (no autoreset: the episodes are longer); per step the
    observation, the true header error, the fix quality, the estimate of a fix-aware policy's
    header error (NaN otherwise), the command and whether an env ended."""
    keys = jax.random.split(jax.random.key(seed), N_ENVS)
    obs, state = _reset(keys, params)
    policy_state, start = None, np.ones(N_ENVS, bool)
    record = {k: [] for k in ("obs", "truth", "quality", "estimate", "command", "done")}
    for t in range(steps):
        raw = np.asarray(obs)
        action, policy_state = policy.predict(raw, policy_state, start)
        start[:] = False
        estimate = (policy_state[0].position[:, 1] if isinstance(policy, FixAwarePolicy)
                    else np.full(N_ENVS, np.nan))
        keys = jax.vmap(lambda k, t=t: jax.random.fold_in(k, t))(keys)
        obs, state, _, terminated, truncated, info = _step(keys, state, jnp.asarray(action),
                                                           params)
        for name, value in (("obs", raw), ("estimate", estimate), ("command", action[:, 0]),
                            ("truth", info["header_error"]), ("quality", info["fix_quality"]),
                            ("done", np.asarray(terminated) | np.asarray(truncated))):
            record[name].append(np.asarray(value))
    return {k: np.stack(v) for k, v in record.items()}


@pytest.fixture(scope="module")
def lqi():
    return LQRPolicy(_params(False), integral_weight=LQI_WEIGHT)


def test_without_faults_the_fix_aware_controller_is_the_controller(lqi):
    params = _params(False)
    aware = FixAwarePolicy(LQRPolicy(params, integral_weight=LQI_WEIGHT), params)
    plain = _closed_loop(lqi, params, steps=100)
    got = _closed_loop(aware, params, steps=100)
    assert np.all(plain["quality"] == gnss.FIX_QUALITY[gnss.FIXED])
    np.testing.assert_array_equal(got["command"], plain["command"])


def test_dead_reckoning_follows_the_truth_and_keeps_the_header_on_the_row(lqi):
    """Through dense float periods and outages: where the fix is not RTK fixed the estimate's
    header error is within a fifth of the readings' error of the truth (measured: 3.5 against
    27 cm), in outages (readings held or 0) within 3 cm RMS (the last fix's 2 cm noise), and
    the fix-aware LQI's true header RMS is less than half the plain LQI's, no episode ended."""
    params = _params(DENSE)
    aware = _closed_loop(FixAwarePolicy(LQRPolicy(params, integral_weight=LQI_WEIGHT), params),
                         params)
    plain = _closed_loop(lqi, params)
    lost = aware["quality"][:-1] != gnss.FIX_QUALITY[gnss.FIXED]
    assert lost.mean() > 0.2
    # the estimate at step t is of the reading obs[t + 1] describes (before the step)
    truth = aware["truth"][:-1]
    reading = aware["obs"][1:, :, OBS_INDEX["header_error"]]
    estimate = aware["estimate"][1:]
    estimate_error = np.sqrt(np.mean((estimate - truth)[lost] ** 2))
    reading_error = np.sqrt(np.mean((reading - truth)[lost] ** 2))
    assert estimate_error < 0.2 * reading_error
    outage = aware["quality"][:-1] == 0
    outage_error = np.sqrt(np.mean((estimate - truth)[outage] ** 2))
    assert outage.sum() > 50 and outage_error < 0.03
    assert not aware["done"].any()
    rms = {name: np.sqrt(np.mean(run["truth"] ** 2)) for name, run in (("aware", aware),
                                                                       ("plain", plain))}
    assert rms["aware"] < 0.5 * rms["plain"], rms


def test_evaluation_gives_the_flag_to_whom_uses_it():
    """Observed fix quality: classical controllers play fix-aware, the fixed angle as it is; the
    shipped APG agent (trained with the flag) plays as it is, the shipped PPO (trained without
    it) gets it dropped (and stays a trained agent)."""
    from agents.jaxrl.residual import ResidualPolicy

    params = _params(True)
    assert fix_quality_index(params) == -1
    assert not observing_fix_quality(params, False).observe_fix_quality
    policies = resolve_policies(["lqi", "fixed:0", "apg_field", "ppo_field"], params)
    assert isinstance(policies["lqi"], FixAwarePolicy)
    assert not isinstance(policies["fixed 0.000 deg"], FixAwarePolicy)
    assert isinstance(policies["apg_field"], ResidualPolicy)
    assert policies["apg_field"].reckon is not None
    agent = policies["ppo_field"]
    assert isinstance(agent, WithoutFixQuality) and is_trained(agent)
    obs = np.zeros((2, 18), np.float32)
    obs[:, OBS_INDEX["speed"]], obs[:, -1] = 1.54, 5.0
    action, _ = agent.predict(obs, None, np.ones(2, bool))
    assert action.shape == (2, 1) and np.all(np.isfinite(action))
    with pytest.raises(ValueError, match="observe_fix_quality"):
        fix_quality_index(_params(True).replace(observe_fix_quality=False))


def test_an_agent_trained_with_the_flag_reads_rtk_fixed_on_an_env_without_it():
    class Echo:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return obs, state

    obs = np.arange(6, dtype=np.float32).reshape(2, 3)
    last, field = WithFixQuality(Echo()), WithFixQuality(Echo(), flag=-3)
    np.testing.assert_array_equal(last.predict(obs)[0], [[0, 1, 2, 4], [3, 4, 5, 4]])
    np.testing.assert_array_equal(field.predict(obs)[0], [[0, 4, 1, 2], [3, 4, 4, 5]])


@pytest.mark.slow
def test_the_residual_cores_fix_aware_lqi_is_the_numpy_one():
    """The residual core on an env that observes the fix quality, stepped with action 0 under
    dense faults, applies the commands of the numpy `FixAwarePolicy` around LQI (and the
    trained-policy wrapper with a zero network does too)."""
    from agents.jaxrl.residual import ResidualPolicy, residual_core

    params = _params(DENSE)
    kind = residual_core(params, 0.3)
    _, state = kind.reset_env(jax.random.key(0), params)
    raw, _ = core.reset_env(jax.random.key(0), params)
    aware = FixAwarePolicy(LQRPolicy(params, integral_weight=LQI_WEIGHT), params)

    class Zero:
        def predict(self, obs, deterministic=True):
            return np.zeros((obs.shape[0], 1), np.float32), None

    wrapper = ResidualPolicy(Zero(), params, 0.3)
    step = jax.jit(kind.step_env)
    inner_step = jax.jit(core.step_env)
    aware_state = wrapper_state = None
    lost = 0
    env = state.env
    for t in range(60):
        obs = np.asarray(raw)[None]
        want, aware_state = aware.predict(obs, aware_state, np.array([t == 0]))
        got, wrapper_state = wrapper.predict(obs, wrapper_state, np.array([t == 0]))
        np.testing.assert_allclose(got, want, atol=1e-5)
        key = jax.random.key(t + 1)
        _, state, *_ = step(key, state, jnp.zeros(1), params)
        raw, env, *_, info = inner_step(key, env, jnp.asarray(want[0]), params)
        np.testing.assert_allclose(float(state.env.last_command), want[0, 0], atol=1e-5)
        lost += int(info["fix_quality"]) != gnss.FIX_QUALITY[gnss.FIXED]
    assert lost > 5

"""Riding through GNSS faults (`agents.control.fix_aware`): without faults a fix-aware controller
is the controller; through outages and float periods the dead-reckoned position follows the
truth where the readings do not (on curved rows with the row's bend under the header), the
return from a float does not take the float's residue, a float begun in a headland turn does not
carry the turn's model error onto the pass, and the closed loop keeps the header on the row; the
JAX residual core's fix-aware LQI is the numpy one; the evaluation gives the flag to those that use
it and drops it for agents trained without it."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.control.fix_aware import (
    RECOVERY_STEPS,
    DeadReckoning,
    FixAwarePolicy,
    WithFixQuality,
    WithoutFixQuality,
    fix_quality_index,
    observing_fix_quality,
    recovery_gains,
)
from agents.control.lqr import LQI_WEIGHT, LQRPolicy
from agents.evaluation.policies import is_trained, resolve_policies
from hemp_env.envs.common import gnss
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.common.observation import OBS_INDEX
from hemp_env.envs.straight import core

N_ENVS, STEPS = 8, 300
DENSE = {"float_rate": 0.05, "outage_rate": 0.15, "latency_rate": 0.0}
"""Frequent float periods and outages (latency steps are reported as fixed: not seen)."""


def _params(faults):
    return make_env_params("typical", gnss_faults=faults, observe_fix_quality=True)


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


def _steps_since_float(quality: np.ndarray) -> np.ndarray:
    """Control steps (T, N) since the last float reading of fix qualities (T, N) (large where
    none came before)."""
    since = np.full(quality.shape, 10**6)
    last = np.full(quality.shape[1], -(10**6))
    for t, q in enumerate(quality):
        last = np.where(q == gnss.FIX_QUALITY[gnss.FLOAT], t, last)
        since[t] = t - last
    return since


def test_the_return_from_a_float_does_not_take_its_decaying_error(lqi):
    """Short float periods (3-6 s, levels 0.2-0.5 m): the fixed readings in the 1.5 s after one
    still carry its decaying error; there the estimate stays nearer the truth than half the
    readings' error (measured: 5.0 against 13.3 cm; a fixed share of 0.3 per step for 1 s, the
    former recovery, took 10.1)."""
    faults = {"float_rate": 0.15, "float_duration_min": 3.0, "float_duration_max": 6.0,
              "outage_rate": 0.0, "latency_rate": 0.0}
    params = _params(faults)
    aware = _closed_loop(FixAwarePolicy(LQRPolicy(params, integral_weight=LQI_WEIGHT), params),
                         params, steps=200)
    quality = aware["quality"][:-1]
    truth, estimate = aware["truth"][:-1], aware["estimate"][1:]
    reading = aware["obs"][1:, :, OBS_INDEX["header_error"]]
    recovering = (quality == gnss.FIX_QUALITY[gnss.FIXED]) & (
        _steps_since_float(quality) < RECOVERY_STEPS)
    errors = {name: np.sqrt(np.mean((value - truth)[recovering] ** 2))
              for name, value in (("estimate", estimate), ("reading", reading))}
    assert recovering.sum() > 60 and errors["estimate"] < 0.5 * errors["reading"], errors


def test_recovery_gains_rise_with_the_float_residues_decay_to_the_reading_itself():
    gains = recovery_gains(0.1)
    assert gains.shape == (RECOVERY_STEPS + 1,)
    assert gains[0] < 0.05 and 0.4 < gains[9] < 0.6 and gains[-1] == 1.0
    assert np.all(np.diff(gains) > 0)


def test_the_rows_bend_under_the_header_is_the_integral_of_the_preview():
    """`bend_weights` on a preview of curvature c0 + c1 a (a m ahead of the header) gives
    int_0^D u (c0 + c1 u) du = c0 D^2 / 2 + c1 D^3 / 3 (Simpson's rule is exact there)."""
    from agents.control.row_reference import RowPreview
    from hemp_env.envs.curved.params import make_row_env_params

    preview = RowPreview.of(make_row_env_params("arc", env_params=_params(False)))
    c0, c1, d = 0.02, -0.003, preview.c1_ahead
    bend = (c0 + c1 * preview.distances) @ preview.bend_weights()
    np.testing.assert_allclose(bend, c0 * d**2 / 2 + c1 * d**3 / 3, rtol=1e-12)


def test_on_a_curved_row_the_estimate_follows_the_rows_bend_through_a_float():
    """An S-curve of 40 m radii through float periods of 20-40 s: where the fix is floating the
    dead-reckoned header error of the fix-aware LQI stays within 7 cm RMS of the truth, and the
    same estimate without the bend term drifts much further (measured: 4.9 against 11.3 cm)."""
    from agents.evaluation.rollout import run_episodes
    from hemp_env.envs.curved.params import make_row_env_params

    faults = {"float_rate": 0.1, "float_duration_min": 20.0, "float_duration_max": 40.0,
              "outage_rate": 0.0, "latency_rate": 0.0}
    params = make_row_env_params("s_curve:40", env_params=make_env_params(
        "field", gnss_faults=faults, observe_fix_quality=True, max_steps=400))
    policy = FixAwarePolicy(LQRPolicy(params, integral_weight=LQI_WEIGHT), params)

    class Recorder:
        def __init__(self):
            self.obs = []

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            self.obs.append(np.array(obs))
            return policy.predict(obs, state, episode_start, deterministic)

    recorder = Recorder()
    batch = run_episodes(recorder, params, range(4))
    obs = np.stack(recorder.obs)  # (T, N, d)
    truth = batch.header_error[:, :obs.shape[0]].T
    floating = obs[..., -1] == gnss.FIX_QUALITY[gnss.FLOAT]
    assert floating.mean() > 0.4
    bent = DeadReckoning.of(params)
    straight = DeadReckoning(bent.header_row, bent.dt, bent.flag)
    errors = {}
    for name, reckon in (("bent", bent), ("straight", straight)):
        state, estimate = reckon.initial(obs[0]), []
        for step in obs:
            seen, state = reckon.update(step, state)
            estimate.append(seen[:, OBS_INDEX["header_error"]])
        errors[name] = np.sqrt(np.mean((np.stack(estimate) - truth)[floating] ** 2))
    assert errors["bent"] < 0.07 and errors["bent"] < 0.6 * errors["straight"], errors


def test_evaluation_gives_the_flag_to_whom_uses_it():
    """Observed fix quality: classical controllers play fix-aware, the fixed angle as it is; the
    shipped APG agent (trained with the flag) plays as it is, the shipped PPO (trained without
    it) gets it dropped (and stays a trained agent)."""
    from agents.control.lqi_residual import ResidualPolicy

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
    from agents.control.lqi_residual import ResidualPolicy, residual_core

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


@pytest.mark.slow
def test_a_float_begun_in_a_headland_turn_does_not_carry_the_turns_error_onto_the_pass():
    """Held-out episode 1000005 of the field random:23 (two passes, GNSS faults): an RTK float
    begins 8.5 s before the headland turn's end and lasts 36 s into the pass. Through the turn
    the linear model's estimate drifts by decimetres; out of the turn it is taken again from
    the model at its residual before the turn, so the fix-aware LQI holds the header on the
    pass (it ran 30-36 cm off for 27 s when the turn's error was carried)."""
    from agents.common.episodes import HELD_OUT_SEED
    from agents.common.tasks import task_params
    from agents.evaluation.rollout import run_episodes

    params = task_params("HempHarvesterField-v2", field="random:23", passes=2,
                         gnss_faults=True, observe_fix_quality=True)
    flag = fix_quality_index(params)
    seen: list[np.ndarray] = []

    class Recorded:
        def __init__(self, policy):
            self.policy = policy

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            seen.append(np.asarray(obs)[0, flag])
            return self.policy.predict(obs, state, episode_start, deterministic)

    policy = Recorded(resolve_policies(["lqi"], params)["lqi"])
    batch = run_episodes(policy, params, [HELD_OUT_SEED + 5])
    quality = np.asarray(seen)
    steps = quality.size
    on_pass = (batch.extra["phase"][0, :steps] == 0.0) & batch.valid[0, :steps]
    floating = quality == gnss.FIX_QUALITY[gnss.FLOAT]
    turn_end = np.flatnonzero(np.diff(batch.extra["phase"][0, :steps]) < 0)
    assert any(floating[t - 50:t].all() and floating[t:t + 200].all() for t in turn_end)
    error = np.abs(batch.header_error[0, :steps])[on_pass & floating]
    assert error.size > 200 and np.max(error) < 0.12

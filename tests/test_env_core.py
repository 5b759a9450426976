"""Pure functional core: shapes, jit/vmap, reproducibility, termination, scenarios, reward."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hemp_env.envs.common import actuator, batching
from hemp_env.envs.common.disturbances import (
    SCENARIOS,
    TERMS,
    DisturbanceParams,
    cross_slope,
    episode_aggregate,
    field_conditions,
    stalk_density,
)
from hemp_env.envs.common.env_params import EnvParams, make_env_params, stack_env_params
from hemp_env.envs.common.noise import uniform_normal
from hemp_env.envs.common.observation import OBS_INDEX, observation_bounds, observation_size
from hemp_env.envs.common.rewards import TASK_TERM_NAMES, TERM_NAMES, RewardParams, reward_terms
from hemp_env.envs.straight import core as env
from hemp_env.physics.dynamics import drive_power, steady_slip
from hemp_env.physics.forces import FieldConditions
from hemp_env.physics.integrators import rk4_step
from hemp_env.physics.kinematics import point_velocities
from hemp_env.physics.statics import static_axle_loads

N_ENVS = 4  # as in test_env_gym and test_env_sb3: one compile of the batched step


@pytest.fixture(scope="module")
def field() -> EnvParams:
    return make_env_params("typical")


@pytest.fixture(scope="module")
def nominal() -> EnvParams:
    return make_env_params("nominal")


@pytest.fixture(scope="module")
def start(field):
    return env.reset(jax.random.key(0), field)


@pytest.fixture(scope="module")
def first_step(field, start):
    _, state = start
    return env.step(jax.random.key(1), state, jnp.asarray(0.2), field)


def test_reset_shapes_and_bounds(field, start):
    obs, state = start
    assert obs.shape == (observation_size(),) == (17,)
    assert obs.dtype == jnp.float32
    low, high = observation_bounds()
    assert np.all(np.asarray(obs) >= low) and np.all(np.asarray(obs) <= high)
    assert state.physics.shape == (17,)  # (q, qd, transient slip of the 5 axles)
    # relaxed tyres start at the steady slip of the perturbed initial motion
    episode = episode_aggregate(field.aggregate, field.disturbance, state.field, 0.0)
    steady = steady_slip(episode, state.physics, jnp.asarray(0.0))
    np.testing.assert_allclose(state.physics[12:], steady, atol=1e-12)
    assert float(jnp.max(jnp.abs(state.physics[12:]))) > 1e-4
    assert state.soil_z.shape == (5,)
    assert int(state.step_count) == 0
    # starts in straight motion at working speed, perturbed in `typical` by the initial speed
    # perturbation and seen through the speed sensor's noise: within 4 standard deviations
    d = field.disturbance
    spread = math.hypot(float(d.init_speed), float(d.noise_velocity))
    assert abs(float(obs[OBS_INDEX["speed"]]) - float(field.initial_speed)) < 4.0 * spread


def test_step_outputs(field, first_step):
    obs, state, reward, terminated, truncated, info = first_step
    assert obs.shape == (17,) and obs.dtype == jnp.float32
    assert reward.shape == () and terminated.dtype == jnp.bool_ and truncated.dtype == jnp.bool_
    assert not bool(terminated) and not bool(truncated)
    assert set(env.INFO_KEYS) <= set(info) and "termination" in info
    assert set(info["reward_terms"]) == {*TASK_TERM_NAMES, "termination"}  # the task reward
    assert 0.0 <= float(reward) <= 1.0
    assert int(state.step_count) == 1
    assert math.isclose(float(info["time"]), field.ctrl_dt, rel_tol=1e-6)
    # the actuator limits the steering rate: 25 deg/s over 0.1 s at most
    assert 0.0 < float(info["steering_angle"]) <= math.radians(25.0) * 0.1 + 1e-6
    # the driven axle does positive work (its size: test_traction_balances_the_resistances)
    assert float(info["traction_energy"]) > 0.0


def test_drive_power_includes_the_drawbar_load_transfer():
    """drive_power against a hand computation from the autodiff kinematics: the rear axle's
    draft at its load, the static load plus P h / L moved by the towed units' resistance P
    (rolling resistance of axles 3-5 and the stalk pull at the header)."""
    p = make_env_params("nominal").aggregate
    physics = jnp.asarray([3.0, 0.2, 0.1, 0.05, -0.02, 0.03, 1.5, 0.2, 0.08, -0.05, 0.02, 0.1])
    conditions = FieldConditions(jnp.asarray(1.2), jnp.asarray(0.03), jnp.zeros(5))
    got = float(jax.jit(drive_power)(p, physics, 0.02, conditions))

    q, qd = physics[:6], physics[6:]
    velocity = np.asarray(point_velocities(p, q, qd))
    beta = np.asarray(q[2:6])
    axis = np.stack([np.cos(beta), np.sin(beta)], axis=1)  # (4, 2) body axes
    v_axle = np.array([velocity[j] @ axis[b] for j, b in enumerate((0, 0, 1, 2, 3))])
    header_speed = velocity[5] @ axis[1]
    loads = np.asarray(static_axle_loads(p)) * np.cos(0.03)
    eps, f_r = float(p.speed_eps), float(p.rolling_resistance)
    towed = sum(f_r * loads[j] * np.tanh(v_axle[j] / eps) for j in (2, 3, 4))
    pull = (float(p.working_width) * 1.2 * (float(p.stalk_p0) + float(p.stalk_p1)
                                            * abs(header_speed)) * np.tanh(header_speed / eps))
    rear_load = loads[1] + (towed + pull) * float(p.drawbar_height) / float(p.tractor_wheelbase)
    limit = float(p.adhesion) * rear_load
    draft = limit * np.tanh(float(p.drive_governor_slope)
                            * (float(p.drive_no_load_speed) - v_axle[1]) / limit)
    assert got == pytest.approx(draft * v_axle[1], rel=1e-6)
    assert got > 1000.0
    assert (towed + pull) * float(p.drawbar_height) / float(p.tractor_wheelbase) > 500.0


def test_traction_balances_the_resistances(nominal):
    """Energy bookkeeping against a hand computation: in steady straight motion the driven axle
    pulls against the rolling resistance of every axle, f_r (m1 + ... + m4) g, and the stalk
    draft at the header, B (p0 + p1 v) (rho = 1): 7051 N + 2543 N = 9.59 kN at 1.539 m/s.
    After 6 s with the trim steering command the traction energy per metre travelled and the
    last step's mean power equal that force (times the speed) to 0.5 %: measured 0.07 % and
    0.16 % (the first 0.1 s, while the bodies take up their crab angles, is 1.3 % low)."""
    p = nominal.aggregate
    _, state = env.reset(jax.random.key(0), nominal)
    command = jnp.asarray(-0.0267)  # the trim steering angle, -0.80 deg, over 30 deg
    for k in range(60):
        _, state, _, terminated, _, info = env.step(jax.random.key(k), state, command, nominal)
        assert not bool(terminated)
    speed = float(jnp.hypot(state.physics[6], state.physics[7]))
    weight = float(np.sum(np.asarray(p.m))) * float(p.gravity)
    force = (float(p.rolling_resistance) * weight
             + float(p.working_width) * (float(p.stalk_p0) + float(p.stalk_p1) * speed))
    assert force == pytest.approx(9594.0, rel=1e-3)
    per_metre = float(state.traction_energy) / float(state.physics[0])  # x1 starts at 0
    assert per_metre == pytest.approx(force, rel=5e-3)
    assert float(info["traction_power"]) == pytest.approx(force * speed, rel=5e-3)


def test_reproducible_and_key_dependent(field, start, first_step):
    obs, state = env.reset(jax.random.key(0), field)
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(start[0]))
    again = env.step(jax.random.key(1), state, jnp.asarray(0.2), field)
    np.testing.assert_array_equal(np.asarray(again[0]), np.asarray(first_step[0]))
    other, _ = env.reset(jax.random.key(7), field)
    assert not np.allclose(np.asarray(other), np.asarray(obs))


def test_nominal_is_deterministic(nominal):
    obs_a, state_a = env.reset(jax.random.key(0), nominal)
    obs_b, state_b = env.reset(jax.random.key(99), nominal)
    np.testing.assert_array_equal(np.asarray(obs_a), np.asarray(obs_b))
    np.testing.assert_array_equal(np.asarray(state_a.physics), np.asarray(state_b.physics))
    out_a = env.step(jax.random.key(1), state_a, jnp.asarray(0.0), nominal)
    out_b = env.step(jax.random.key(2), state_b, jnp.asarray(0.0), nominal)
    np.testing.assert_array_equal(np.asarray(out_a[0]), np.asarray(out_b[0]))
    # without noise the observation is the true state
    physics = np.asarray(out_a[1].physics)
    assert float(out_a[0][OBS_INDEX["y1"]]) == pytest.approx(physics[1], abs=1e-6)
    assert float(out_a[0][OBS_INDEX["joint1"]]) == pytest.approx(physics[2] - physics[3],
                                                                 abs=1e-6)


def test_action_is_clipped(field, start):
    _, state = start
    big = env.step(jax.random.key(1), state, jnp.asarray(5.0), field)
    one = env.step(jax.random.key(1), state, jnp.asarray(1.0), field)
    np.testing.assert_array_equal(np.asarray(big[0]), np.asarray(one[0]))
    assert float(big[1].last_command) == 1.0


def _with_q(state: env.EnvState, **coordinates: float) -> env.EnvState:
    index = {"y1": 1, "beta1": 2, "beta2": 3, "beta3": 4, "beta4": 5}
    physics = state.physics
    for name, value in coordinates.items():
        physics = physics.at[index[name]].set(value)
    return state.replace(physics=physics)


@pytest.mark.parametrize(("change", "cause"), [
    ({"y1": 2.0}, "corridor"),
    ({"beta2": -0.9, "beta3": -0.9, "beta4": -0.9}, "jackknife"),
])
def test_termination_causes(field, start, change, cause):
    _, state = start
    obs, _, reward, terminated, truncated, info = env.step(
        jax.random.key(3), _with_q(state, **change), jnp.asarray(0.0), field)
    assert bool(terminated) and not bool(truncated)
    assert env.TERMINATION_CAUSES[int(info["termination"])] == cause
    assert float(reward) == float(field.reward.termination_reward)


def test_non_finite_state_terminates_with_finite_observation(field, start):
    _, state = start
    broken = state.replace(physics=state.physics.at[7].set(jnp.nan))
    obs, _, reward, terminated, _, info = env.step(jax.random.key(3), broken,
                                                            jnp.asarray(0.0), field)
    assert bool(terminated)
    assert env.TERMINATION_CAUSES[int(info["termination"])] == "non_finite"
    assert np.all(np.isfinite(np.asarray(obs)))
    assert np.isfinite(float(reward))
    # a NaN action is a blow-up too (front ends refuse it before it gets here)
    out = env.step(jax.random.key(3), state, jnp.asarray(jnp.nan), field)
    assert env.TERMINATION_CAUSES[int(out[5]["termination"])] == "non_finite"
    assert np.all(np.isfinite(np.asarray(out[0])))


def test_truncation_at_max_steps(field, start):
    short = field.replace(max_steps=2)
    _, state = start
    flags = []
    for k in range(2):
        _, state, _, terminated, truncated, _ = env.step(jax.random.key(k), state,
                                                         jnp.asarray(0.0), short)
        flags.append((bool(terminated), bool(truncated)))
    assert flags == [(False, False), (False, True)]


def test_batched_autoreset_matches_single_core(field):
    """vmap over stacked EnvParams (domain randomisation) and over keys, with autoreset."""
    params = stack_env_params([field.replace(max_steps=2, initial_speed=s)
                               for s in (1.3, 1.5, 1.6, 1.8)])
    streams = jax.random.split(jax.random.key(11), N_ENVS)
    keys, obs, state = env.batched_reset(streams, params, params_batched=True)
    assert obs.shape == (N_ENVS, 17)
    actions = jnp.asarray([-0.5, 0.0, 0.3, 0.5], jnp.float32)  # as the front ends pass them
    out1 = env.autoreset_step(keys, state, actions, params, params_batched=True)
    out2 = env.autoreset_step(out1.keys, out1.state, actions, params, params_batched=True)
    assert not np.any(np.asarray(out1.truncated)) and np.all(np.asarray(out2.truncated))
    # after the autoreset the observation is a fresh episode, the last one kept in final_obs
    assert np.all(np.asarray(out2.state.step_count) == 0)
    assert not np.allclose(np.asarray(out2.obs), np.asarray(out2.final_obs))
    for i in range(N_ENVS):
        single = jax.tree_util.tree_map(lambda x, i=i: x[i], params)
        stream, _, reset_key = batching.split_keys(streams[i])
        obs_i, state_i = env.reset(reset_key, single)
        np.testing.assert_allclose(np.asarray(obs[i]), np.asarray(obs_i), atol=1e-5)
        for out in (out1, out2):
            stream, step_key, reset_key = batching.split_keys(stream)
            step_out = env.step(step_key, state_i, actions[i], single)
            np.testing.assert_allclose(np.asarray(out.final_obs[i]), np.asarray(step_out[0]),
                                       atol=1e-5)
            np.testing.assert_allclose(float(out.reward[i]), float(step_out[2]), atol=1e-5)
            state_i = step_out[1]
        fresh_obs, _ = env.reset(reset_key, single)
        np.testing.assert_allclose(np.asarray(out2.obs[i]), np.asarray(fresh_obs), atol=1e-5)
    # different initial speeds really differ
    speeds = np.asarray(obs[:, OBS_INDEX["speed"]])
    assert np.all(np.diff(speeds) > 0)


@pytest.mark.parametrize("finished", [(5,), (0, 13), (1, 2, 9)])
def test_autoreset_resets_exactly_the_finished_envs(field, finished):
    """16 envs (2 reset slots): up to 2 finished envs take the gather-reset-scatter path, 3
    the reset-all path; both give each finished env its own fresh reset, the rest untouched."""
    num_envs = 16
    assert batching.reset_slots(num_envs) == 2
    streams = jax.random.split(jax.random.key(3), num_envs)
    _, obs, state = env.batched_reset(streams, field)
    reset_keys = jax.random.split(jax.random.key(4), num_envs)
    done = np.zeros(num_envs, bool)
    done[list(finished)] = True
    fresh = jax.jit(env._fresh_episodes, static_argnums=5)
    new_obs, new_state = fresh(jnp.asarray(done), reset_keys, obs, state, field, False)
    for i in range(num_envs):
        expected_obs, expected_state = (env.reset(reset_keys[i], field) if done[i] else
                                        (obs[i], jax.tree_util.tree_map(lambda x, i=i: x[i],
                                                                        state)))
        np.testing.assert_array_equal(np.asarray(new_obs[i]), np.asarray(expected_obs))
        for got, want in zip(jax.tree_util.tree_leaves(new_state),
                             jax.tree_util.tree_leaves(expected_state), strict=True):
            np.testing.assert_allclose(np.asarray(got[i]), np.asarray(want), rtol=1e-6,
                                       atol=1e-6)


# per env: initial speed, initial-perturbation and sensor-noise amplitudes, row length (patch
# positions), masses and header offset; each of these changes the reset state or observation
PER_ENV = [
    dict(initial_speed=1.3, init_lateral=0.05, init_angle=0.002, noise_position=0.01,
         row_length=60.0, mass=0.8, header_offset=0.6),
    dict(initial_speed=1.5, init_lateral=0.30, init_angle=0.020, noise_position=0.05,
         row_length=100.0, mass=1.0, header_offset=1.0),
    dict(initial_speed=1.7, init_lateral=0.15, init_angle=0.010, noise_position=0.00,
         row_length=150.0, mass=1.2, header_offset=1.4),
    dict(initial_speed=1.9, init_lateral=0.00, init_angle=0.030, noise_position=0.03,
         row_length=80.0, mass=1.4, header_offset=0.3),
]


def _per_env_params(field: EnvParams, settings: dict, max_steps: int) -> EnvParams:
    d = field.disturbance.replace(init_lateral=settings["init_lateral"],
                                  init_angle=settings["init_angle"],
                                  noise_position=settings["noise_position"],
                                  row_length=settings["row_length"])
    aggregate = field.aggregate.replace(m=field.aggregate.m * settings["mass"],
                                        header_offset=settings["header_offset"])
    return field.replace(max_steps=max_steps, initial_speed=settings["initial_speed"],
                         disturbance=d, aggregate=aggregate)


def _reset_leaves(obs, state) -> list[np.ndarray]:
    return [np.asarray(obs), *(np.asarray(x) for x in jax.tree_util.tree_leaves(state))]


@pytest.mark.parametrize("finished", [(1,), (3,), (0, 2)])
def test_autoreset_resets_each_env_with_its_own_params(field, finished):
    """`autoreset_step(params_batched=True)` with per-env `EnvParams` that really differ: the
    finished envs (max_steps 1) restart from `reset_env` with their own row of the params and
    their own reset key. With 4 envs (1 reset slot) one finished env takes the gather path
    (`x[rows]` of the batched params), two the reset-all path. The reset of env i with any
    other env's params differs visibly (checked), so a wrong row cannot pass."""
    singles = [_per_env_params(field, s, 1 if i in finished else 50)
               for i, s in enumerate(PER_ENV)]
    params = stack_env_params(singles)
    streams = jax.random.split(jax.random.key(21), N_ENVS)
    keys, obs, state = env.batched_reset(streams, params, params_batched=True)
    actions = jnp.asarray([0.1, -0.2, 0.3, 0.0], jnp.float32)
    out = env.autoreset_step(keys, state, actions, params, params_batched=True)
    done = np.isin(np.arange(N_ENVS), finished)
    np.testing.assert_array_equal(np.asarray(out.truncated), done)
    assert not np.any(np.asarray(out.terminated))
    for i in range(N_ENVS):
        stream, _, first_key = batching.split_keys(streams[i])
        _, step_key, reset_key = batching.split_keys(stream)
        obs_i, state_i = env.reset(first_key, singles[i])
        np.testing.assert_allclose(np.asarray(obs[i]), np.asarray(obs_i), rtol=1e-6, atol=1e-6)
        step_out = env.step(step_key, state_i, actions[i], singles[i])
        np.testing.assert_allclose(np.asarray(out.final_obs[i]), np.asarray(step_out[0]),
                                   rtol=1e-6, atol=1e-6)
        got = _reset_leaves(out.obs[i], jax.tree_util.tree_map(lambda x, i=i: x[i], out.state))
        if done[i]:
            want = _reset_leaves(*env.reset(reset_key, singles[i]))
            for j in range(N_ENVS):  # the same key with another env's params: far off
                if j != i:
                    other = _reset_leaves(*env.reset(reset_key, singles[j]))
                    assert max(np.max(np.abs(a - b)) for a, b in zip(want, other, strict=True)
                               if a.dtype.kind == "f") > 0.01
        else:
            want = _reset_leaves(step_out[0], step_out[1])
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6)
    assert np.all(np.asarray(out.state.step_count) == np.where(done, 0, 1))


def test_default_integrator_tracks_fine_substeps():
    """The default, one RK4 step per control period with relaxed tyres, follows 10 RK4
    substeps of 0.01 s, and so does RKC2 at its default for relaxed tyres (2 steps of 0.05 s);
    the steering actuator is sampled at the integration step, hence mrad. Measured after 3 s:
    RK4 2.0 mm, 2.5 mrad, traction energy 0.007 %; RKC2 1.0 mm, 1.1 mrad, 0.003 %."""
    fast = make_env_params("nominal")
    assert fast.integrator == "rk4"
    assert fast.sim_dt == fast.ctrl_dt == 0.1 and fast.n_substeps == 1
    rkc2 = make_env_params("nominal", integrator="rkc2")
    assert rkc2.sim_dt == 0.05 and rkc2.n_substeps == 2
    fine = make_env_params("nominal", sim_dt=0.01)
    assert fine.n_substeps == 10
    lag_free = make_env_params("nominal", aggregate={"relaxation_length": (0.0,) * 5})
    assert lag_free.sim_dt == 0.025
    _, start = env.reset(jax.random.key(0), fine)
    states = {"fine": start, "rk4": start, "rkc2": start}
    params = {"fine": fine, "rk4": fast, "rkc2": rkc2}
    for k in range(30):
        command = jnp.asarray(0.3 * math.sin(0.2 * k))
        for name in states:
            states[name] = env.step(jax.random.key(k), states[name], command, params[name])[1]
    reference = states["fine"]
    for name, (position, angle, energy) in {"rk4": (3e-3, 3.5e-3, 5e-4),
                                            "rkc2": (2e-3, 2e-3, 5e-4)}.items():
        q, q_ref = np.asarray(states[name].physics[:6]), np.asarray(reference.physics[:6])
        assert np.max(np.abs(q[:2] - q_ref[:2])) < position
        assert np.max(np.abs(q[2:] - q_ref[2:])) < angle
        assert float(states[name].traction_energy) == pytest.approx(
            float(reference.traction_energy), rel=energy)
    with pytest.raises(ValueError, match="valid integrators"):
        make_env_params("nominal", integrator="euler")
    with pytest.raises(ValueError, match="unstable"):
        make_env_params("nominal", integrator="rkc2", ctrl_dt=0.2, sim_dt=0.1)


# ---------------------------------------------------------------------- scenarios and terms
def _sample(params: EnvParams, key: int = 5):
    return env.reset(jax.random.key(key), params)[1].field


def test_every_term_switches(field):
    positions = jnp.linspace(0.0, 90.0, 40)
    for term in TERMS:
        on = make_env_params("nominal", terms={term: True})
        off = make_env_params("typical", terms={term: False})
        assert on.disturbance.active_terms() == {t: t == term for t in TERMS}
        assert not off.disturbance.active_terms()[term]
        assert all(v for t, v in off.disturbance.active_terms().items() if t != term)
    d_on, d_off = field.disturbance, field.disturbance.with_terms({t: False for t in TERMS})
    sample = _sample(field)
    along_row = jax.jit(jax.vmap(lambda d, s: (stalk_density(d, sample, s),
                                                cross_slope(d, sample, s)), in_axes=(None, 0)))
    rho_on, slope_on = along_row(d_on, positions)
    rho_off, slope_off = along_row(d_off, positions)
    assert float(jnp.std(rho_on)) > 0.05 and np.all(np.asarray(rho_off) == 1.0)
    assert float(rho_on.max()) > 1.1 and float(rho_on.min()) < 0.9  # heavy and thin crop
    assert float(jnp.max(jnp.abs(slope_on))) > 1e-3
    assert np.all(np.asarray(slope_off) == 0.0)
    soil = jnp.ones(5)
    assert np.all(np.asarray(field_conditions(d_off, sample, 1.0, 1.0, soil).soil_force) == 0.0)
    assert np.all(np.asarray(field_conditions(d_on, sample, 1.0, 1.0, soil).soil_force) != 0.0)
    base = field.aggregate
    agg_on = episode_aggregate(base, d_on, sample, jnp.asarray(0.0))
    agg_off = episode_aggregate(base, d_off, sample, jnp.asarray(0.0))
    assert not np.allclose(np.asarray(agg_on.m), np.asarray(base.m))
    assert not np.allclose(np.asarray(agg_on.cornering_coeff), np.asarray(base.cornering_coeff))
    np.testing.assert_allclose(np.asarray(agg_off.m), np.asarray(base.m), rtol=1e-12)
    loaded = episode_aggregate(base, d_off, sample, jnp.asarray(500.0))
    assert float(loaded.m[3]) == pytest.approx(float(base.m[3]) + 500.0)
    assert float(loaded.I[3]) > float(base.I[3])


def test_terms_in_the_running_env(field, nominal):
    key = jax.random.key(4)
    noisy_obs, noisy_state = env.reset(key, field.replace(
        disturbance=field.disturbance.with_terms({"initial_perturbation": False})))
    quiet_obs, quiet_state = env.reset(key, field.replace(
        disturbance=field.disturbance.with_terms({"initial_perturbation": False,
                                                  "sensor_noise": False})))
    np.testing.assert_array_equal(np.asarray(noisy_state.physics),
                                  np.asarray(quiet_state.physics))
    assert not np.allclose(np.asarray(noisy_obs), np.asarray(quiet_obs))
    _, perturbed = env.reset(key, field)
    _, straight = env.reset(key, nominal)
    assert abs(float(perturbed.physics[1])) > 0.0 and float(straight.physics[1]) == 0.0
    filling = env.step(key, quiet_state, jnp.asarray(0.0), field)[1]
    empty = env.step(key, quiet_state, jnp.asarray(0.0), field.replace(
        disturbance=field.disturbance.with_terms({"trailer_fill": False})))[1]
    assert float(filling.trailer_load) > 0.0 and float(empty.trailer_load) == 0.0


def test_scenario_and_parameter_errors():
    with pytest.raises(ValueError, match="valid scenarios"):
        make_env_params("muddy")
    with pytest.raises(ValueError, match="valid disturbance terms"):
        make_env_params("typical", terms={"rain": False})
    with pytest.raises(ValueError, match="valid names"):
        make_env_params("typical", disturbance={"wind": 1.0})
    with pytest.raises(ValueError, match="valid options"):
        make_env_params("typical", top_speed=3.0)
    with pytest.raises(ValueError, match="integer"):
        make_env_params("typical", sim_dt=0.03)
    with pytest.raises(ValueError, match="unstable"):
        make_env_params("typical", ctrl_dt=0.2, sim_dt=0.2, integrator="rk4")
    with pytest.raises(ValueError, match="unstable.*without relaxation"):
        make_env_params("typical", sim_dt=0.1, integrator="rk4",
                        aggregate={"relaxation_length": (0.0,) * 5})
    with pytest.raises(ValueError, match="soil_force_std"):
        make_env_params("typical", disturbance={"soil_force_std": -1.0})
    with pytest.raises(ValueError, match="header_weight"):
        make_env_params("typical", reward={"header_weight": -0.1}, reward_form="kernels")
    with pytest.raises(ValueError, match="all be zero"):
        make_env_params("typical", reward={f"{t}_weight": 0.0 for t in TERM_NAMES},
                        reward_form="kernels")
    with pytest.raises(ValueError, match="steering_rate_weight"):
        make_env_params("typical", reward={"steering_rate_weight": -0.1})
    with pytest.raises(ValueError, match="'m'"):
        make_env_params("typical", aggregate={"m": (3700.0, -1.0, 350.0, 3000.0)})
    with pytest.raises(ValueError, match="jackknife_angle"):
        make_env_params("typical", jackknife_angle=4.0)
    with pytest.raises(ValueError, match="max_steps"):
        make_env_params("typical", max_steps=2.5)
    assert set(SCENARIOS) == {"nominal", "typical", "hard"}
    hard, fld = DisturbanceParams.preset("hard"), DisturbanceParams.preset("typical")
    for name in ("soil_force_std", "patch_amplitude", "noise_position", "range_spread"):
        assert float(getattr(hard, name)) > float(getattr(fld, name))


def test_the_former_scenario_name_field_gives_the_typical_params():
    """`field`, the former name of the `typical` scenario, is read as `typical`: the same
    params from `make_env_params`, the presets, the terms switched on, the curved row's params
    and a Gymnasium env's first observation."""
    import gymnasium as gym

    from hemp_env.envs.common.disturbances import SCENARIO_ALIASES, scenario_name
    from hemp_env.envs.curved.params import make_row_env_params

    assert SCENARIO_ALIASES == {"field": "typical"} and scenario_name("field") == "typical"
    assert "field" not in SCENARIOS

    def same(a, b):
        leaves_a, tree_a = jax.tree_util.tree_flatten(a)
        leaves_b, tree_b = jax.tree_util.tree_flatten(b)
        assert tree_a == tree_b
        for x, y in zip(leaves_a, leaves_b, strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))

    same(make_env_params("field"), make_env_params("typical"))
    same(make_env_params("field", terms={"slope": False}, max_steps=50),
         make_env_params("typical", terms={"slope": False}, max_steps=50))
    same(DisturbanceParams.preset("field"), DisturbanceParams.preset("typical"))
    nominal = DisturbanceParams.preset("nominal")
    same(nominal.with_terms({"soil_force": True}, "field"),
         nominal.with_terms({"soil_force": True}, "typical"))
    same(make_row_env_params("arc", "field"), make_row_env_params("arc", "typical"))
    obs = [gym.make("hemp_env:HempHarvesterStraight-v2", scenario=s).reset(seed=3)[0]
           for s in ("field", "typical")]
    np.testing.assert_array_equal(obs[0], obs[1])


def test_steering_actuator_rate_limit_and_lag():
    """The smooth saturating lag: never faster than the rate limit, a big step moves at about
    the limit, a small one lags with tau; `steering_update` is its exact solution (checked
    against a fine RK4 integration of `steering_rate`)."""
    rate, tau = math.radians(25.0), 0.15
    args = (jnp.asarray(rate), jnp.asarray(tau))
    alphas = np.linspace(-0.6, 0.6, 25)
    rates = np.asarray(actuator.steering_rate(jnp.asarray(alphas), jnp.asarray(0.5), *args))
    assert np.all(np.abs(rates) < rate)  # never faster than 25 deg/s
    big = float(actuator.steering_rate(jnp.asarray(0.0), jnp.asarray(0.5), *args))
    assert big == pytest.approx(rate, rel=1e-4)  # a big step is rate-limited
    small = float(actuator.steering_rate(jnp.asarray(0.0), jnp.asarray(1e-4), *args))
    assert small == pytest.approx(1e-4 / tau, rel=1e-6)  # a small one lags
    alpha, dt = jnp.asarray(-0.2), 0.001
    for _ in range(100):
        alpha = rk4_step(lambda a: actuator.steering_rate(a, jnp.asarray(0.5), *args), alpha, dt)
    exact = float(actuator.steering_update(jnp.asarray(-0.2), jnp.asarray(0.5), 0.1, *args))
    assert float(alpha) == pytest.approx(exact, abs=1e-10)
    settled = float(actuator.steering_update(jnp.asarray(0.0), jnp.asarray(0.5), 40.0, *args))
    assert settled == pytest.approx(0.5, abs=1e-6)  # and the angle arrives


_REWARD = jax.jit(jax.vmap(reward_terms, in_axes=(None, 0, 0, 0, 0, 0, 0, 0)))


def _rewards(errors, terminated):
    """Rewards and terms of a batch of error vectors (n, 11): header, lateral, heading, three
    joint angles, four yaw rates, command change."""
    e = jnp.asarray(errors, jnp.float64)
    return _REWARD(RewardParams.default(), e[:, 0], e[:, 1], e[:, 2], e[:, 3:6], e[:, 6:10],
                   e[:, 10], jnp.asarray(terminated))


@settings(max_examples=40, deadline=None)
@given(errors=st.lists(st.floats(-50.0, 50.0), min_size=11, max_size=11),
       growth=st.floats(1.0, 10.0), terminated=st.booleans())
def test_reward_is_bounded_and_falls_with_every_error(errors, growth, terminated):
    """In [0, 1] (a terminating step: exactly the termination reward), each term within its
    share of the weights, and scaling every error up never raises the reward."""
    rp = RewardParams.default()
    e = np.asarray(errors)
    reward, terms = _rewards(np.stack([e, growth * e]), np.array([terminated] * 2))
    total, larger = float(reward[0]), float(reward[1])
    assert -1.0 <= total <= 1.0
    if terminated:
        assert total == larger == float(rp.termination_reward)
        assert all(float(terms[t][0]) == 0.0 for t in TERM_NAMES)
    else:
        assert 0.0 <= larger <= total + 1e-12
        for t in TERM_NAMES:
            assert 0.0 <= float(terms[t][0]) <= float(getattr(rp, f"{t}_weight")) + 1e-12


def test_reward_of_a_hand_computed_step():
    """Each error at a chosen multiple of its scale, the kernels written out by hand: header
    0.05 m (half its 0.10 m scale), lateral 0.5 m (2 x 0.25 m), heading 0.03 rad (1 x), joint
    angles (0.03, -0.04, 0) rad (RMS 0.0289 = 0.577 x 0.05), yaw rates (0.1, 0, 0, 0) rad/s
    (RMS 0.05 = 1 x), command change 0.2 (2 x 0.10); default weights, which sum to 1."""
    errors = np.array([[0.05, 0.5, 0.03, 0.03, -0.04, 0.0, 0.1, 0.0, 0.0, 0.0, 0.2]])
    expected = {"header": 0.4 * math.exp(-0.125), "lateral": 0.15 * math.exp(-2.0),
                "heading": 0.1 * math.exp(-0.5), "joint": 0.1 * math.exp(-1.0 / 6.0),
                "rate": 0.1 * math.exp(-0.5), "smooth": 0.15 * math.exp(-2.0),
                "termination": 0.0}
    reward, terms = _rewards(errors, np.array([False]))
    for name, value in expected.items():
        assert float(terms[name][0]) == pytest.approx(value, rel=1e-12, abs=1e-15), name
    assert float(reward[0]) == pytest.approx(0.599554, abs=1e-6)
    ended, _ = _rewards(errors, np.array([True]))
    assert float(ended[0]) == -1.0


def test_reward_prefers_straight_tracking():
    rp = RewardParams.default()
    zero3, zero4 = jnp.zeros(3), jnp.zeros(4)
    perfect, _ = reward_terms(rp, 0.0, 0.0, 0.0, zero3, zero4, 0.0, jnp.asarray(False))
    off, _ = reward_terms(rp, 0.3, 0.0, 0.0, zero3, zero4, 0.0, jnp.asarray(False))
    jerky, _ = reward_terms(rp, 0.0, 0.0, 0.0, zero3, zero4, 0.5, jnp.asarray(False))
    assert float(perfect) == pytest.approx(1.0)
    assert float(off) < float(perfect) and float(jerky) < float(perfect)


def test_random_draws_are_uniform_and_normal():
    """One threefry call per draw, expanded by a hash: moments, independence, key dependence."""
    keys = jax.random.split(jax.random.key(0), 2000)
    uniform, normal = jax.jit(jax.vmap(lambda k: uniform_normal(k, 64, 67)))(keys)
    uniform, normal = np.asarray(uniform), np.asarray(normal)
    assert uniform.min() >= 0.0 and uniform.max() < 1.0
    assert abs(uniform.mean() - 0.5) < 0.005 and abs(uniform.std() - 12 ** -0.5) < 0.005
    assert abs(normal.mean()) < 0.01 and abs(normal.std() - 1.0) < 0.01
    assert abs(np.mean(normal**4) - 3.0) < 0.1
    assert abs(np.corrcoef(normal[:, :-1].ravel(), normal[:, 1:].ravel())[0, 1]) < 0.01
    assert abs(np.corrcoef(normal[:-1].ravel(), normal[1:].ravel())[0, 1]) < 0.01
    assert np.abs(normal.mean(axis=0)).max() < 4.5 / np.sqrt(len(keys))

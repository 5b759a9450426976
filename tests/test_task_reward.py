"""The task reward (`hemp_env.envs.common.rewards.TaskRewardParams`, the `-v2` ids): its optimum is
the header on the strip at a priced steering rate; the kernel reward stays on the `-v1` ids."""

from __future__ import annotations

import dataclasses
import math
import warnings

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hemp_env
from agents.common import runs
from agents.control.lqr import LQI_WEIGHT, LQRPolicy
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.common.rewards import (
    TASK_TERM_NAMES,
    RewardParams,
    TaskRewardParams,
    step_reward,
)
from hemp_env.envs.straight import core

TASK = TaskRewardParams.default()
KERNELS = RewardParams.default()
LIMITS = (math.radians(40.0), 1.5)  # the default jackknife angle (rad), corridor (m)


@jax.jit
def _task_rewards(header, lateral, joints, rate, terminated):
    """The task reward of steps (N,) and its terms (one compiled function for the file)."""
    def one(e, y, j, w, t):
        return step_reward(TASK, e, y, 0.0, j, jnp.zeros(4), 0.0, w, *LIMITS, t)
    return jax.vmap(one)(header, lateral, joints, rate, terminated)


def rewards(header, lateral=None, joints=None, rate=None, terminated=None):
    header = jnp.asarray(header, jnp.float32)
    n = header.shape[0]
    lateral = jnp.zeros(n) if lateral is None else jnp.asarray(lateral, jnp.float32)
    joints = jnp.zeros((n, 3)) if joints is None else jnp.asarray(joints, jnp.float32)
    rate = jnp.zeros(n) if rate is None else jnp.asarray(rate, jnp.float32)
    done = jnp.zeros(n, bool) if terminated is None else jnp.asarray(terminated)
    reward, terms = _task_rewards(header, lateral, joints, rate, done)
    return np.asarray(reward, np.float64), {k: np.asarray(v) for k, v in terms.items()}


finite = st.floats(-3.0, 3.0, allow_nan=False, width=32)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(finite, finite, finite, finite, st.floats(0.0, 1.0)), min_size=1,
                max_size=8))
def test_a_smaller_header_error_earns_more_everything_else_equal(cases):
    """Where two steps differ only in the header error, the smaller |error| earns more
    (strictly while the cost is not saturated), and every reward lies in [-1, 1]."""
    y = np.array([c[1] for c in cases]) * 0.5
    joints = np.array([[c[2], c[3], 0.0] for c in cases]) * 0.2
    rate = np.array([c[0] for c in cases]) * 0.1
    small = np.array([c[4] for c in cases]) * 0.2
    large = small + 0.01
    r_small, terms = rewards(small, y, joints, rate)
    r_large, _ = rewards(large, y, joints, rate)
    assert np.all(r_small > r_large)
    assert np.all(np.abs(r_small) <= 1.0) and np.all(np.abs(r_large) <= 1.0)
    total = sum(terms[k] for k in (*TASK_TERM_NAMES, "termination"))
    np.testing.assert_allclose(total, r_small, atol=1e-6)


def test_the_return_orders_episodes_as_the_evaluations_objective():
    """The return of an episode is its length minus sum(c) to third order: of two episodes,
    the one with the smaller header MSE + steering_rate_weight x steering-rate MS (the APG
    objective, the evaluation's measure) has the larger return, also when it steers more."""
    rng = np.random.default_rng(3)
    steps = 600
    tight = rng.normal(0.0, 0.019, steps)  # 1.9 cm header RMS, busy steering
    tight_rate = rng.normal(0.0, math.radians(8.0), steps)
    loose = rng.normal(0.0, 0.021, steps)  # 2.1 cm, a still wheel
    loose_rate = rng.normal(0.0, math.radians(3.0), steps)
    w = float(TASK.steering_rate_weight)

    def objective(e, rate):
        return np.mean(e ** 2) + w * np.mean(rate ** 2)

    r_tight = rewards(tight, rate=tight_rate)[0].sum()
    r_loose = rewards(loose, rate=loose_rate)[0].sum()
    assert objective(tight, tight_rate) < objective(loose, loose_rate)
    assert r_tight > r_loose
    for e, rate, r in ((tight, tight_rate, r_tight), (loose, loose_rate, r_loose)):
        expected = steps * (1.0 - objective(e, rate) / float(TASK.header_scale) ** 2)
        assert r == pytest.approx(expected, abs=0.1)  # the c^3 / 12 terms: 0.04 here


def test_tractor_offset_headings_and_joints_are_free_until_the_constraint_margin():
    """Away from the limits the reward does not see the tractor's offset or the joint angles;
    past `constraint_margin` of a limit it falls, and a terminating step earns -1 with no
    alive bonus."""
    free, _ = rewards([0.02, 0.02, 0.02], lateral=[0.0, 0.6, -1.1],
                      joints=[[0, 0, 0], [0.3, -0.2, 0.1], [-0.5, 0.0, 0.0]])
    np.testing.assert_allclose(free, free[0], atol=1e-7)
    near = math.radians(40.0) * np.array([0.8, 0.9, 0.99])
    edge, terms = rewards([0.02] * 3, joints=[[a, 0, 0] for a in near])
    assert edge[0] == pytest.approx(free[0], abs=1e-7) and edge[0] > edge[1] > edge[2]
    assert np.all(terms["constraint"][1:] < 0)
    ended, terms = rewards([0.02], terminated=[True])
    assert ended[0] == -1.0 and terms["alive"][0] == 0.0


def test_a_termination_loses_the_rest_of_the_return():
    """An episode that ends at step 300 earns less than one that runs its 600 steps at a
    header error 10x larger (the alive bonus makes the constraint binding)."""
    stable = rewards(np.full(600, 0.05))[0].sum()
    jackknifed = rewards(np.full(300, 0.005), terminated=np.arange(300) == 299)[0].sum()
    assert stable > jackknifed


def test_on_a_cross_slope_the_crabbing_state_that_keeps_the_header_on_the_strip_earns_most():
    """On a 5 deg cross-slope LQI settles into a crab: the header on the strip, the tractor
    uphill of its line. The straight row is translation invariant, so the same state moved
    sideways is the steady state a controller holding the tractor on its line keeps (same
    headings, joints and input). Over those translations the task reward is largest where
    the header is on the strip; the kernel reward's optimum is pulled towards the tractor's
    line."""
    params = make_env_params("nominal", disturbance={"slope_offset_std": math.radians(5.0)})
    obs, state = core.reset(jax.random.key(0), params)
    state = state.replace(field=dataclasses.replace(state.field, slope_offset=jnp.asarray(1.0)))
    lqi = LQRPolicy(params, integral_weight=LQI_WEIGHT)
    integral = np.zeros(1)
    key = jax.random.key(1)
    for _ in range(450):
        command, integral = lqi.predict(np.asarray(obs)[None], integral)
        obs, state, _, _, _, info = core.step(key, state, command[0, 0], params)
    crab = float(info["lateral_offset"])
    assert abs(float(info["header_error"])) < 0.002 and abs(crab) > 0.02  # crabbing
    command = lqi.predict(np.asarray(obs)[None], integral)[0][0, 0]
    kernels = params.replace(reward=KERNELS)
    shifts = np.array([-1.5, -1.0, -0.5, -0.1, 0.0, 0.1, 0.5]) * crab  # -crab: tractor line
    task, kernel, header = [], [], []
    for shift in shifts:
        moved = state.replace(physics=state.physics.at[1].add(shift))
        for p, out in ((params, task), (kernels, kernel)):
            _, _, reward, terminated, _, step_info = core.step(key, moved, command, p)
            assert not bool(terminated)
            out.append(float(reward))
        header.append(float(step_info["header_error"]))
    on_strip = int(np.argmin(np.abs(header)))
    tractor_line = int(np.argmin(np.abs(shifts + crab)))
    assert shifts[on_strip] == 0.0
    assert int(np.argmax(task)) == on_strip and task[on_strip] > task[tractor_line]
    nearer = int(np.argmin(np.abs(shifts + 0.1 * crab)))  # a tenth of the way to the line
    assert kernel[nearer] > kernel[on_strip]  # the kernels pay for leaving the strip


def test_the_ids_carry_their_reward_and_the_former_versions_warn():
    """`-v2` ids play the task reward, the still registered `-v1` ids the kernel reward
    (Gymnasium's out-of-date warning on them); `make_env_params` defaults to the task reward
    and names the valid forms for an unknown one."""
    for current, former in ((hemp_env.ENV_ID, "HempHarvesterStraight-v1"),
                            (hemp_env.ROW_ENV_ID, "HempHarvesterCurved-v1"),
                            (hemp_env.FIELD_ENV_ID, "HempHarvesterField-v1")):
        assert current.endswith("-v2") and hemp_env.canonical_env_id(former) == current
        assert gym.spec(current).kwargs["reward_form"] == "task"
        assert gym.spec(former).kwargs["reward_form"] == "kernels"
    env = gym.make(f"hemp_env:{hemp_env.ENV_ID}", scenario="nominal")
    assert isinstance(env.unwrapped.params.reward, TaskRewardParams)
    env.reset(seed=0)
    info = env.step(np.zeros(1, np.float32))[-1]
    assert set(info["reward_terms"]) == {*TASK_TERM_NAMES, "termination"}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        old = gym.make("hemp_env:HempHarvesterStraight-v1", scenario="nominal")
    assert any("out of date" in str(w.message) for w in caught)
    assert isinstance(old.unwrapped.params.reward, RewardParams)
    assert isinstance(make_env_params("nominal").reward, TaskRewardParams)
    with pytest.raises(ValueError, match="unknown reward form 'kernel'.*did you mean"):
        make_env_params("nominal", reward_form="kernel")
    with pytest.raises(ValueError, match="header_scale.*> 0"):
        make_env_params("nominal", reward={"header_scale": 0.0})


def test_run_folders_store_the_reward_form_and_older_ones_read_as_kernels():
    """A run folder's env params keep their reward (form and fields); one stored before the
    task reward (no `reward_form`) is read with the kernel reward it trained on."""
    for form in ("task", "kernels"):
        params = make_env_params("nominal", reward_form=form)
        stored = runs.env_params_to_dict(params)
        assert stored["reward_form"] == form
        back = runs.env_params_from_dict(stored)
        assert type(back.reward) is type(params.reward)
        assert runs.env_identity(back)["env_id"] == (
            hemp_env.ENV_ID if form == "task" else "HempHarvesterStraight-v1")
    older = runs.env_params_to_dict(make_env_params("nominal", reward_form="kernels"))
    del older["reward_form"]
    assert isinstance(runs.env_params_from_dict(older).reward, RewardParams)

"""HempHarvesterCurved-v2's functional core (`hemp_env.envs.curved.core`): on a straight row it
is the straight task, the off-tracking of the trailed header on an arc against the kinematic
chain (computed here from the geometry), the start on the row, the end at the row's end, the
random row pool and the batched autoreset."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hemp_env.envs.common import batching
from hemp_env.envs.curved import core as row_core
from hemp_env.envs.curved.params import make_row_env_params
from hemp_env.envs.straight import core


def _actions(n: int, seed: int = 0) -> np.ndarray:
    return np.clip(0.3 * np.random.default_rng(seed).standard_normal(n), -1, 1)


def test_a_straight_curved_row_is_the_straight_task():
    """Same key and actions: the curved-row task on a straight row has the straight task's
    physics (shifted by the header offset in y: the row is the crop line), header error, lateral
    offset, reward, termination and observation (its 17 entries), step for step until the
    straight task's hard episode ends."""
    params = make_row_env_params("straight", "hard")
    straight = params.env
    offset = float(straight.aggregate.header_offset)
    obs0, state0 = core.reset(jax.random.key(3), straight)
    obs1, state1 = row_core.reset(jax.random.key(3), params)
    np.testing.assert_allclose(obs1[:17], obs0, atol=1e-6)
    np.testing.assert_array_equal(obs1[17:], 0.0)  # no curvature ahead
    keys = jax.random.split(jax.random.key(5), 400)
    steps = 0
    for key, action in zip(keys, _actions(400), strict=True):
        obs0, state0, r0, term0, trunc0, info0 = core.step(key, state0, action, straight)
        obs1, state1, r1, term1, trunc1, info1 = row_core.step(key, state1, action, params)
        shifted = np.asarray(state1.env.physics) - np.asarray(state0.physics)
        shifted[1] -= offset
        np.testing.assert_allclose(shifted, 0.0, atol=1e-9)
        for name in ("header_error", "lateral_offset", "trailer_load", "stalk_density"):
            np.testing.assert_allclose(info1[name], info0[name], atol=1e-9, err_msg=name)
        np.testing.assert_allclose(r1, r0, atol=1e-9)
        np.testing.assert_allclose(obs1[:17], obs0, atol=1e-5)
        assert (bool(term1), bool(trunc1), int(info1["termination"])) == (
            bool(term0), bool(trunc0), int(info0["termination"]))
        steps += 1
        if term0 or trunc0:
            break
    assert steps > 50


def kinematic_header_error(p, radius: float) -> tuple[float, float]:
    """Steady header error (m, + left) and tractor heading error (rad) of the aggregate on an
    arc of `radius` (> 0 left) when C1 follows the row shifted left by the header offset and
    no tyre slips: every axle's velocity is along its body, so the turning centre is on each
    axle's line, and a body hitched at radius r with its axle L behind runs the axle at
    sqrt(r^2 - L^2)."""
    side = math.copysign(1.0, radius)
    offset = float(p.header_offset)
    wheelbase = float(p.tractor_wheelbase)
    c1_ahead_of_rear = wheelbase - float(p.a[0])          # C1 -> front axle is a1
    hitch_behind_rear = float(p.l[0] - p.a[0]) - c1_ahead_of_rear
    r_c1 = abs(radius) - side * offset
    r_rear = math.sqrt(r_c1**2 - c1_ahead_of_rear**2)
    r_hitch = math.hypot(r_rear, hitch_behind_rear)
    r_axle = math.sqrt(r_hitch**2 - float(p.harvester_axle) ** 2)
    # the header: header_behind behind the hitch, header_offset right of the harvester axis
    r_header = math.hypot(float(p.harvester_axle - p.header_behind), r_axle + side * offset)
    heading = -side * math.atan(c1_ahead_of_rear / r_rear)  # C1's velocity leads the axis
    return side * (abs(radius) - r_header), heading


def steady_arc_run(radius: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Header errors and lateral offsets (m) after 60-130 m of an arc of `radius` with stiff
    tyres (10x cornering stiffness, high adhesion) at working speed, no disturbances, the
    tractor held on its line by a PI law with the kinematic steering feed-forward; and the
    kinematic off-tracking (docs/results.md quotes `h.mean()` and `e` of
    `h, _, e = steady_arc_run(20.0)`, run with `tests/` on the path)."""
    base = make_row_env_params("straight").env.aggregate
    params = make_row_env_params(
        f"arc:{radius}", "nominal", episode_duration=120.0, sim_dt=0.025,
        aggregate={"cornering_coeff": np.asarray(base.cornering_coeff) * 10.0,
                   "lateral_friction": 3.0})
    p = params.env.aggregate
    expected, heading = kinematic_header_error(p, radius)
    r_rear = math.sqrt((abs(radius) - math.copysign(float(p.header_offset), radius)) ** 2
                       - float(p.tractor_wheelbase - p.a[0]) ** 2)
    feed_forward = math.copysign(math.atan(float(p.tractor_wheelbase) / r_rear), radius)
    feed_forward /= float(p.max_steering_angle)

    def control(carry, key):
        state, integral, lateral, heading_error = carry
        u = (feed_forward - 0.3 * lateral - 1.0 * (heading_error - heading) - 0.03 * integral)
        _, state, _, _, _, info = row_core.step_env(key, state, u, params)
        lateral = info["lateral_offset"]
        return (state, integral + 0.1 * lateral, lateral, info["heading_error"]), (
            info["header_error"], lateral, info["row_s"])

    _, state = row_core.reset(jax.random.key(0), params)
    zero = jnp.zeros(())
    run = jax.jit(lambda s, keys: jax.lax.scan(control, (s, zero, zero, zero), keys)[1])
    header, lateral, row_s = (np.asarray(x) for x in run(state, jax.random.split(
        jax.random.key(1), 900)))
    steady = (row_s > 60.0) & (row_s < 130.0)
    assert steady.sum() > 300
    return header[steady], lateral[steady], expected


@pytest.mark.parametrize("radius", [20.0, -20.0])
def test_steady_header_error_on_an_arc_is_the_kinematic_off_tracking(radius):
    """Stiff tyres at working speed, the tractor held on its line (`steady_arc_run`): after
    the transient, the header error equals the kinematic chain's off-tracking within 1 cm."""
    header, lateral, expected = steady_arc_run(radius)
    assert np.max(np.abs(lateral)) < 0.005   # the tractor is on its line
    assert abs(expected) > 0.15              # a real off-tracking to check
    np.testing.assert_allclose(header, expected, atol=0.01)


def test_start_on_the_row_and_end_at_its_end():
    """Nominal scenario: the episode starts with C1 on its line, aligned with the tangent;
    held on its line by a PD law, it is truncated (not terminated) when the header
    passes the row's end, before the time limit."""
    params = make_row_env_params("arc:60", "nominal", episode_duration=200.0)
    obs, state = row_core.reset(jax.random.key(0), params)
    physics = np.asarray(state.env.physics)
    np.testing.assert_allclose(physics[:2], [0.0, float(params.env.aggregate.header_offset)],
                               atol=1e-12)
    np.testing.assert_allclose(physics[2:6], 0.0, atol=1e-12)
    np.testing.assert_allclose(obs[17:], 1.0 / 60.0, rtol=1e-6)  # the preview sees the arc
    length = float(params.rows.length[0])
    steer = math.atan(2.37 / 59.0) / math.radians(30.0)
    key = jax.random.key(1)
    lateral = heading = 0.0
    steps = 0
    while steps < 2000:
        steps += 1
        key, step_key = jax.random.split(key)
        u = steer - 0.3 * lateral - 1.0 * heading
        _, state, _, terminated, truncated, info = row_core.step(step_key, state, u, params)
        lateral, heading = float(info["lateral_offset"]), float(info["heading_error"])
        assert not terminated
        if truncated:
            break
    assert float(info["row_s"]) >= length > float(info["row_s"]) - 0.2
    assert steps < int(params.env.max_steps)


def test_random_rows_are_drawn_per_episode_and_reproducible():
    """`random`: a pool of rows drawn from `row_seed`, one per episode from its key; the same
    key gives the same row and start, another seed another pool."""
    params = make_row_env_params("random", pool_size=8)
    again = make_row_env_params("random", pool_size=8)
    other = make_row_env_params("random", pool_size=8, row_seed=1)
    np.testing.assert_array_equal(np.asarray(params.rows.xy), np.asarray(again.rows.xy))
    assert not np.allclose(np.asarray(params.rows.xy), np.asarray(other.rows.xy))
    rows = {int(row_core.reset(jax.random.key(k), params)[1].row) for k in range(40)}
    assert len(rows) >= 6
    a = row_core.reset(jax.random.key(7), params)
    b = row_core.reset(jax.random.key(7), again)
    np.testing.assert_array_equal(np.asarray(a[0]), np.asarray(b[0]))
    curvature = np.abs(np.asarray(params.rows.curvature))
    assert curvature.max() <= 1 / 40 + 1e-9 and curvature.max() > 1 / 200


def test_batched_autoreset_matches_single_envs():
    """Three envs (one shared row set) through `autoreset_step` equal the single-env core
    with the same key streams, across an episode end (short episodes)."""
    params = make_row_env_params("random", pool_size=4, episode_duration=1.0)
    streams = jax.random.split(jax.random.key(2), 3)
    keys, obs, state = row_core.batched_reset(streams, params)
    single = []
    for i in range(3):
        k, _, reset_key = batching.split_keys(streams[i])
        single.append([k, *row_core.reset(reset_key, params)])
    actions = _actions(3 * 12, 4).reshape(12, 3)
    for t in range(12):
        out = row_core.autoreset_step(keys, state, jnp.asarray(actions[t]), params)
        keys, state = out.keys, out.state
        for i in range(3):
            k, step_key, reset_key = batching.split_keys(single[i][0])
            o, s, r, term, trunc, info = row_core.step(step_key, single[i][2], actions[t, i],
                                                       params)
            np.testing.assert_allclose(out.final_obs[i], o, atol=1e-6)
            np.testing.assert_allclose(out.reward[i], r, atol=1e-9)
            if term or trunc:
                o, s = row_core.reset(reset_key, params)
            np.testing.assert_allclose(out.obs[i], o, atol=1e-6)
            single[i] = [k, o, s]
    assert int(out.info["row_index"].max()) < 4


@pytest.mark.parametrize("row, message", [
    ("zigzag", "unknown row"),
    ("arc:abc", "radius after ':' must be a number"),
    ("arc:3", "tighter than the aggregate's minimum turning radius"),
    ("random:40", "takes no radius"),
    ("missing_row.csv", "cannot read row file"),
    ([[0.0, 0.0]], "at least 2 distinct waypoints"),
    ([[0.0, 0.0], [0.0, 0.0]], "at least 2 distinct waypoints"),  # a repeated fix only
    ([[0.0, 0.0], [np.nan, 1.0]], "not finite"),
    (object(), "row must be a name"),
])
def test_bad_rows_are_refused(row, message):
    with pytest.raises(ValueError, match=message):
        make_row_env_params(row)

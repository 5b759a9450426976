"""HempHarvesterField-v2 (hemp_env.envs.field.core) on a small field: the front ends equal the
core, a straight pass equals the curved-row env on the same row, the header is lifted in the
headland and the coverage closes per pass, the boundary termination, the geometry inside
jit against the host's, and the bad inputs."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hemp_env  # noqa: F401 - registers the ids
from hemp_env.envs.common import batching
from hemp_env.envs.common.observation import OBS_INDEX
from hemp_env.envs.curved import core as row_core
from hemp_env.envs.curved import geometry
from hemp_env.envs.curved.params import make_row_env_params
from hemp_env.envs.field import core as field_core
from hemp_env.envs.field.outlines import (
    Footprint,
    outline_points,
    outlines,
    polygon_edges,
    signed_distance,
)
from hemp_env.envs.field.params import make_field_env_params, with_field
from hemp_env.envs.field.planning.plan import default_entry_length, header_lag
from hemp_env.envs.field.planning.polygon import signed_distance as host_signed_distance
from hemp_env.physics.forces import stalk_resistance
from hemp_env.physics.params import AggregateParams

FIELD = [(0.0, 0.0), (60.0, 0.0), (60.0, 100.0), (0.0, 100.0)]
"""60 m x 100 m with a 27 m headland: four passes of 46 m, three omega turns."""
HEADLAND = 27.0
ID = "hemp_env:HempHarvesterField-v2"


def feedback(obs: np.ndarray) -> float:
    """The straight-row feedback of docs/results.md (enough on a straight pass)."""
    i = OBS_INDEX
    return float(np.clip(-(obs[i["header_error"]] + 3 * obs[i["beta1"]]
                           + 0.5 * obs[i["beta1_rate"]]), -1, 1))


@pytest.fixture(scope="module")
def params():
    """The field env on the small field, `typical` scenario, episodes from pass 0."""
    return make_field_env_params(FIELD, "typical", passes=2, start_pass=0,
                                 headland_width=HEADLAND)


def run_core(params, steps, key=0, stop=None):
    """(obs list, infos list) of `steps` core steps under the feedback from reset key `key`."""
    obs, state = field_core.reset(jax.random.key(key), params)
    stream = jax.random.key(key + 1)
    observations, infos = [np.asarray(obs)], []
    for _ in range(steps):
        stream, k = jax.random.split(stream)
        obs, state, reward, terminated, truncated, info = field_core.step(
            k, state, feedback(np.asarray(obs)), params)
        info = {name: np.asarray(v) for name, v in info.items() if name != "reward_terms"}
        info["reward"] = float(reward)
        observations.append(np.asarray(obs))
        infos.append(info)
        if stop is not None and stop(info) or bool(terminated) or bool(truncated):
            break
    return observations, infos, state


def test_the_tables_and_the_observation_layout(params):
    f = params.field
    # the header drops where C1 is an entry length (12.0 m) in, 3.32 m behind it: 8.7 m
    p = params.env.aggregate
    np.testing.assert_allclose(np.asarray(f.header_start)[0],
                               default_entry_length(p) - header_lag(p), atol=1e-6)
    # every pass works the 46 m between the headland edges (the last to the route's last
    # sample, up to one 0.1 m spacing short)
    np.testing.assert_allclose(np.asarray(f.header_end) - np.asarray(f.header_start), 46.0,
                               atol=geometry.SPACING)
    np.testing.assert_allclose(np.asarray(f.entry_start)[0], 0.0)
    obs, state = field_core.reset(jax.random.key(0), params)
    assert obs.shape == (field_core.observation_size(params),) == (26,)
    assert obs[-2] == 1.0  # the header starts in the headland
    np.testing.assert_allclose(obs[-1], float(f.header_start[0] - state.s_header), atol=1e-4)


def test_header_is_lifted_in_the_headland_and_coverage_closes_per_pass(params):
    """In the entry (headland) the stalk draft of the step's aggregate is zero and the trailer
    does not fill; on the pass it fills; at the pass's end covered + missed = B x 46 m and the
    speed is the pass speed there and 0.75 of it after the lift."""
    p = params.env.aggregate
    lifted = field_core.phase_aggregate(params, jnp.asarray(False), jnp.asarray(1.0))
    down = field_core.phase_aggregate(params, jnp.asarray(True), jnp.asarray(1.0))
    pull = [float(stalk_resistance(1.5, a.working_width, 1.0, a.stalk_p0, a.stalk_p1, 0.3))
            for a in (lifted, down, p)]
    assert pull[0] == 0.0 and pull[1] == pull[2] < -1000.0
    lifted_at = float(params.field.header_end[0])
    observations, infos, _ = run_core(params, 800,
                                      stop=lambda i: i["row_s"] > lifted_at + 12.0)
    phase = np.array([i["phase"] for i in infos])
    load = np.array([i["trailer_load"] for i in infos])
    first_cut = int(np.argmax(phase == 0.0))
    assert first_cut > 40 and np.all(load[:first_cut] == 0.0) and load[first_cut + 20] > 0.0
    end = len(phase) - 1 - int(np.argmax(phase[::-1] == 0.0))  # last step on the pass
    last = infos[end + 1]
    width = float(p.working_width)
    # the planned ground counted at the lift: the 46 m strip, to one station
    assert abs(last["pass_area"] - width * 46.0) <= width * 0.25 + 1e-9
    assert last["pass_covered"] + last["pass_missed"] <= last["pass_area"] + 1e-9
    assert last["pass_missed"] < 0.02 * width * 46.0
    assert np.all(load[end + 1:] == load[end + 1])  # lifted again: no more filling
    speed = np.array([o[OBS_INDEX["speed"]] for o in observations[1:]])
    assert speed[end - 5] > 1.45 and speed[-1] < 0.85 * speed[end - 5]


def test_the_trailer_fills_to_full_and_is_exchanged_at_a_pass_end(params):
    """At 40 kg/m a 46 m pass fills about 1.8 t: the trailer's mass (the episode's drawn m4 plus
    its load) never passes the full 5.7 t, and at the first pass's end, where the next pass
    would overfill it, it is exchanged for an empty 1.7 t trailer that the second pass fills
    again; without the exchange it stays full."""
    empty, full = params.field.trailer_masses
    assert (empty, full) == (1700.0, 5700.0)
    disturbance = dataclasses.replace(params.env.disturbance, trailer_fill=40.0)
    heavy = params.replace(env=params.env.replace(disturbance=disturbance))
    _, state = field_core.reset(jax.random.key(3), heavy)
    drawn = float(field_core.episode_aggregate(heavy.env.aggregate, disturbance,
                                               state.env.field, jnp.zeros(())).m[3])
    second = float(heavy.field.header_start[1])
    for swap in (True, False):
        _, infos, _ = run_core(with_field(heavy, trailer_swap=swap), 1500, key=3,
                               stop=lambda i: i["row_s"] > second + 30.0)
        mass = drawn + np.array([i["trailer_load"] for i in infos])
        phase = np.array([i["phase"] for i in infos])
        never_drops = bool(np.all(np.diff(mass) >= -1e-3))
        assert np.all(mass <= full + 1e-3) and never_drops == (not swap)
        lift = int(np.argmax((phase[:-1] == 0.0) & (phase[1:] == 1.0))) + 1
        if swap:
            assert mass[lift - 1] > 3.5e3 and mass[lift] == pytest.approx(empty, abs=1e-3)
            assert mass[-1] > empty + 500.0  # filled again on the second pass
        else:
            assert mass[-1] == pytest.approx(full, abs=1e-3)


def test_phase_lookup_and_speed_profile(params):
    f = params.field
    start, end = float(f.header_start[1]), float(f.header_end[1])
    first = jnp.asarray(0, jnp.int32)
    for s, (index, down, distance) in ((start - 1.0, (0, False, 1.0)),
                                       (start + 1.0, (1, True, end - start - 1.0)),
                                       (end + 2.0, (1, False, float(f.header_start[2]) - end
                                                    - 2.0))):
        i, d, dist = field_core.phase_at(params, jnp.asarray(s), first)
        assert (int(i), bool(d)) == (index, down)
        np.testing.assert_allclose(float(dist), distance, atol=1e-9)
    ratios = [float(field_core.speed_ratio(params, jnp.asarray(s)))
              for s in (start + 3.0, end + 2.5, end + 10.0, start - 1.0)]
    np.testing.assert_allclose(ratios, [1.0, 0.875, 0.75, 0.95], atol=1e-9)


def test_straight_pass_equals_the_curved_env(params):
    """With the header never lifted and one speed, the field env on pass 0 is the curved-row
    env on the same route cut before the turn: same observations (the curved env's 24), state
    and rewards where the header is on the pass (the task reward's double-cut weight off: the
    curved row has no strip cut before beside it)."""
    flat = with_field(params, lift_header=False, headland_speed_ratio=1.0)
    flat = flat.replace(env=flat.env.replace(
        reward=flat.env.reward.replace(double_cut_weight=0.0)))
    route = params.rows.row(0)
    k = 800
    curved = make_row_env_params(geometry.Row(*(np.asarray(x)[:k] for x in route)),
                                 env_params=params.env)
    obs, state = field_core.reset(jax.random.key(4), flat)
    c_obs, c_state = row_core.reset(jax.random.key(4), curved)
    np.testing.assert_array_equal(np.asarray(obs)[:24], np.asarray(c_obs))
    stream = jax.random.key(5)
    on_pass = 0
    for _ in range(200):
        stream, key = jax.random.split(stream)
        action = feedback(np.asarray(obs))
        obs, state, reward, _, _, info = field_core.step(key, state, action, flat)
        c_obs, c_state, c_reward, _, _, _ = row_core.step(key, c_state, action, curved)
        np.testing.assert_allclose(np.asarray(obs)[:24], np.asarray(c_obs), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(state.env.physics),
                                   np.asarray(c_state.env.physics), rtol=0, atol=1e-12)
        if float(info["phase"]) == 0.0:
            on_pass += 1
            np.testing.assert_allclose(float(reward), float(c_reward), atol=1e-12)
    assert on_pass > 100


def test_leaving_the_boundary_terminates(params):
    obs, state = field_core.reset(jax.random.key(0), params)
    physics = state.env.physics.at[0].set(0.5)  # C1 0.5 m from the west edge
    state = dataclasses.replace(state, env=state.env.replace(physics=physics))
    *_, terminated, _, info = field_core.step(jax.random.key(1), state, 0.0, params)
    assert bool(terminated)
    assert field_core.core.TERMINATION_CAUSES[int(info["termination"])] == "boundary"
    assert float(info["boundary_clearance"]) < 0.0


def test_outlines_and_distances_inside_jit_match_the_host():
    p = AggregateParams.default()
    rng = np.random.default_rng(0)
    q = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-0.5, 0.5, 4)])
    f = Footprint()
    points = jax.jit(outline_points, static_argnums=2)(p, jnp.asarray(q), f)
    np.testing.assert_allclose(np.asarray(points), outlines(p, q[None], f)[0], atol=1e-12)
    polygon = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 6.0], [4.0, 3.0], [0.0, 6.0]])
    points = rng.uniform(-2, 12, (200, 2))
    edges = jnp.asarray(polygon_edges(polygon))
    np.testing.assert_allclose(np.asarray(jax.jit(signed_distance)(edges, jnp.asarray(points))),
                               host_signed_distance(polygon, points), atol=1e-12)


def test_single_env_equals_the_core_and_renders_the_field(params):
    """gym.make with the same field and options: reset(seed) and the steps are the core's
    under the Gymnasium key protocol; the frame shows crop and the tractor."""
    env = gym.make(ID, field=FIELD, headland_width=HEADLAND, start_pass=0,
                   render_mode="rgb_array")
    assert env.spec.max_episode_steps == int(params.env.max_steps)
    obs, info = env.reset(seed=7)
    assert info["start_pass"] == 0
    rng, _ = gym.utils.seeding.np_random(7)
    stream = jax.random.wrap_key_data(jnp.asarray(rng.integers(0, 2**32, 2, dtype=np.uint32)))
    stream, _, reset_key = batching.split_keys(stream)
    core_obs, state = field_core.reset(reset_key, params)
    np.testing.assert_allclose(obs, core_obs, atol=1e-6)
    for _ in range(12):
        action = feedback(obs)
        obs, reward, _, _, info = env.step(np.array([action], np.float32))
        stream, step_key, _ = batching.split_keys(stream)
        core_obs, state, core_reward, *_ = field_core.step(step_key, state, action, params)
        np.testing.assert_allclose(obs, core_obs, atol=1e-5)
        np.testing.assert_allclose(reward, core_reward, atol=1e-5)
    assert info["pass_index"] == 0 and info["phase"] == 1.0
    frame = env.render()
    assert frame.shape == (480, 480, 3)
    assert np.all(frame == np.array([46, 110, 38], np.uint8), axis=-1).sum() > 500
    assert np.all(frame == np.array([200, 45, 35], np.uint8), axis=-1).sum() > 5
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan], np.float32))


@pytest.mark.slow
def test_batched_front_ends_equal_the_core(params):
    """make_vec env i = the core from seed s + i; the SB3 adapter and gymnax give the same
    observations; each episode draws its first pass when start_pass is not set."""
    from hemp_env.wrappers.gymnax_env import HempHarvesterGymnax
    from hemp_env.wrappers.sb3_vec import HempHarvesterSB3VecEnv

    venv = gym.make_vec(ID, num_envs=2, field=FIELD, headland_width=HEADLAND, start_pass=0,
                        vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=3)
    sb3 = HempHarvesterSB3VecEnv(num_envs=2, env_params=venv.unwrapped.params)
    sb3.seed(3)
    np.testing.assert_allclose(sb3.reset(), obs, atol=1e-6)
    gymnax = HempHarvesterGymnax(params)
    g_obs, g_state = jax.jit(gymnax.reset_env)(jax.random.key(1), gymnax.default_params)
    c_obs, c_state = field_core.reset(jax.random.key(1), params)
    np.testing.assert_allclose(g_obs, c_obs)
    for i in range(2):
        rng, _ = gym.utils.seeding.np_random(3 + i)
        stream = jax.random.wrap_key_data(jnp.asarray(rng.integers(0, 2**32, 2, np.uint32)))
        _, _, reset_key = batching.split_keys(stream)
        np.testing.assert_allclose(obs[i], field_core.reset(reset_key, params)[0], atol=1e-6)
    for _ in range(5):
        actions = np.array([[feedback(o)] for o in obs], np.float32)
        obs, *_ = venv.step(actions)
        sb3.step_async(actions)
        np.testing.assert_allclose(sb3.step_wait()[0], obs, atol=1e-6)
    g_obs, *_ = jax.jit(gymnax.step_env)(jax.random.key(2), g_state, jnp.array([0.1]),
                                         gymnax.default_params)
    np.testing.assert_allclose(g_obs, field_core.step(jax.random.key(2), c_state, 0.1,
                                                      params)[0], atol=1e-6)
    drawn = with_field(params, start_pass=-1)
    firsts = {int(field_core.reset(jax.random.key(k), drawn)[1].start_pass) for k in range(12)}
    assert firsts == {0, 1, 2}


@pytest.mark.parametrize("options, message", [
    ({"field": "meadow"}, "unknown field 'meadow'"),
    ({"field": "missing.geojson"}, "does not exist"),
    ({"passes": 0}, "passes must be a positive integer"),
    ({"passes": 5}, "more than the 4 passes"),
    ({"start_pass": 3}, r"start_pass must be in \[0, 2\]"),
    ({"headland_width": 15.0}, "narrower than the aggregate needs"),
    ({"headland_speed_ratio": 0.0}, "headland_speed_ratio"),
    ({"trailer_swap": "yes"}, "trailer_swap must be True or False"),
])
def test_bad_inputs_are_refused_with_one_line(options, message):
    settings = {"field": FIELD, "headland_width": HEADLAND, **options}
    with pytest.raises(ValueError, match=message) as err:
        make_field_env_params(settings.pop("field"), "nominal", **settings)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="unknown option"):
        gym.make(ID, field=FIELD, headland_width=HEADLAND, header_lift=False)


def test_settling_distance_hand_case():
    """The header drops at s = 10 m with 30 cm error decaying linearly to 0 at s = 16 m: it is
    within 5 cm from s = 15 m on (2.5 cm error at 15.5 m), held for 5 m: 5 m from the drop
    (the first sample at or after 15 m within 5 cm); a pass that never holds 5 m gives NaN."""
    from agents.evaluation.field_metrics import settling_distance

    s = np.arange(10.0, 40.0, 0.5)
    error = np.clip(0.3 * (16.0 - s) / 6.0, 0.0, None)
    assert settling_distance(s, error, 10.0) == 5.0
    wobbly = np.where((s > 18) & (s < 18.6), 0.08, error)  # out again at 18.5 m
    assert settling_distance(s, wobbly, 10.0) == 9.0
    assert np.isnan(settling_distance(s, np.full_like(s, 0.2), 10.0))


def test_a_curved_row_agent_follows_the_route(params):
    """The shipped curved-row agent plays the field task as a `RouteFollower` (the field's two
    phase elements dropped): a trained agent, 80 steps on the first pass without a termination
    and within 10 cm of the pass line."""
    from agents.evaluation.policies import RouteFollower, is_trained, resolve_policies

    agent = resolve_policies(["apg_curved"], params)["apg_curved"]
    assert isinstance(agent, RouteFollower) and is_trained(agent)
    obs, state = field_core.reset(jax.random.key(3), params)
    policy_state, stream = None, jax.random.key(4)
    for t in range(80):
        action, policy_state = agent.predict(np.asarray(obs)[None], policy_state,
                                             np.array([t == 0]))
        stream, k = jax.random.split(stream)
        obs, state, _, terminated, truncated, info = field_core.step(
            k, state, float(action[0, 0]), params)
        assert not bool(terminated) and abs(float(info["header_error"])) < 0.10
    # the agent's dead reckoning reads the fix quality where its layout has it: all RTK fixed
    from agents.control.fix_aware import RECOVERY_STEPS, DeadReckoningState

    reckoning = policy_state[0]
    assert isinstance(reckoning, DeadReckoningState)
    assert np.all(reckoning.since_float == RECOVERY_STEPS)

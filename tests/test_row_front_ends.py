"""HempHarvesterCurved-v2 through its front ends: `gymnasium.make`, `make_vec`, the SB3 adapter, the
gymnax env and the curved-row rendering, all against the functional core."""

from __future__ import annotations

import json

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hemp_env  # noqa: F401 - registers the ids
from hemp_env.envs.common import batching
from hemp_env.envs.curved import core as row_core
from hemp_env.envs.curved.params import PREVIEW_DISTANCES, make_row_env_params
from hemp_env.wrappers.gymnax_env import HempHarvesterGymnax
from hemp_env.wrappers.sb3_vec import HempHarvesterSB3VecEnv

ACTIONS = np.clip(0.4 * np.sin(np.arange(40) / 4.0), -1, 1).astype(np.float32)


def test_make_gives_the_row_env_with_its_spaces_and_info():
    env = gym.make("hemp_env:HempHarvesterCurved-v2", row="arc:50")
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert obs.shape == (17 + len(PREVIEW_DISTANCES),) == env.observation_space.shape
    np.testing.assert_allclose(obs[17:], 1 / 50, rtol=1e-6)
    assert info["row_index"] == 0 and info["row_s"] < 0  # the header starts behind the row
    obs, reward, terminated, truncated, info = env.step(np.array([0.1], np.float32))
    for key in ("header_error", "lateral_offset", "heading_error", "row_s", "row_curvature"):
        assert np.isfinite(info[key])
    assert info["header_xy"].shape == info["tractor_xy"].shape == (2,)
    assert abs(info["row_curvature"] - 1 / 50) < 1e-6
    assert env.spec.max_episode_steps == 600
    with pytest.raises(ValueError, match="unknown row"):
        gym.make("hemp_env:HempHarvesterCurved-v2", row="spiral")


def test_single_env_equals_the_core():
    """The single env's reset(seed) and steps are the core's with the Gymnasium key protocol."""
    env = gym.make("hemp_env:HempHarvesterCurved-v2", row="random", pool_size=16).unwrapped
    params = env.params
    obs, _ = env.reset(seed=11)
    rng, _ = gym.utils.seeding.np_random(11)
    stream = jax.random.wrap_key_data(jnp.asarray(rng.integers(0, 2**32, 2, dtype=np.uint32)))
    stream, _, reset_key = batching.split_keys(stream)
    core_obs, state = row_core.reset(reset_key, params)
    np.testing.assert_allclose(obs, core_obs, atol=1e-6)
    for action in ACTIONS[:10]:
        obs, reward, *_ , info = env.step(np.array([action]))
        stream, step_key, _ = batching.split_keys(stream)
        core_obs, state, core_reward, *_ = row_core.step(step_key, state, action, params)
        np.testing.assert_allclose(obs, core_obs, atol=1e-5)
        np.testing.assert_allclose(reward, core_reward, atol=1e-5)


def test_vector_env_env_i_is_the_single_env_with_seed_s_plus_i():
    venv = gym.make_vec("hemp_env:HempHarvesterCurved-v2", num_envs=3, row="random", pool_size=16,
                        vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=20)
    singles = [gym.make("hemp_env:HempHarvesterCurved-v2", row="random", pool_size=16)
               for _ in range(3)]
    single_obs = [e.reset(seed=20 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_allclose(obs, np.stack(single_obs), atol=1e-6)
    for action in ACTIONS[:8]:
        obs, reward, _, _, infos = venv.step(np.full((3, 1), action, np.float32))
        for i, e in enumerate(singles):
            o, r, _, _, info = e.step(np.array([action]))
            np.testing.assert_allclose(obs[i], o, atol=1e-5)
            np.testing.assert_allclose(infos["header_xy"][i], info["header_xy"], atol=1e-4)
            assert infos["row_index"][i] == info["row_index"]
    with pytest.raises(ValueError, match="does not render"):
        gym.make_vec("hemp_env:HempHarvesterCurved-v2", num_envs=2, render_mode="rgb_array",
                     vectorization_mode="vector_entry_point")


def test_sb3_adapter_runs_curved_rows_and_ends_episodes_at_the_row_end():
    """A short row: the header passes its end before the time limit; SB3's info marks the
    truncation and keeps the terminal observation."""
    params = make_row_env_params([[0.0, 0.0], [10.0, 0.0], [20.0, 0.5]], "nominal")
    venv = HempHarvesterSB3VecEnv(num_envs=2, env_params=params, seed=0)
    obs = venv.reset()
    assert obs.shape == (2, 24)
    for _ in range(300):
        venv.step_async(np.zeros((2, 1), np.float32))
        obs, reward, dones, infos = venv.step_wait()
        if dones.any():
            break
    assert dones.all()
    assert infos[0]["TimeLimit.truncated"] and "terminal_observation" in infos[0]
    assert venv.last_info["row_s"][0] > 20.0


def test_gymnax_curved_rows_match_the_core():
    env = HempHarvesterGymnax.from_row("s_curve", "typical")
    params = env.default_params
    assert env.name == "HempHarvesterCurved-v2"
    assert env.observation_space(params).shape == (24,)
    obs, state = jax.jit(env.reset_env)(jax.random.key(1), params)
    core_obs, core_state = row_core.reset(jax.random.key(1), params.env)
    np.testing.assert_allclose(obs, core_obs)
    obs, state, reward, terminated, info = jax.jit(env.step_env)(
        jax.random.key(2), state, jnp.array([0.2]), params)
    core_obs, *_ = row_core.step(jax.random.key(2), core_state, 0.2, params.env)
    np.testing.assert_allclose(obs, core_obs, atol=1e-6)
    assert int(state.time) == 1


def test_render_draws_the_curved_strip_and_follows_the_aggregate():
    """On a left arc the frame shows crop (dark green) and the view moves with the aggregate:
    after 20 s the tractor is still in the frame (its red body)."""
    env = gym.make("hemp_env:HempHarvesterCurved-v2", row="arc:30", scenario="nominal",
                   render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(200):
        env.step(np.array([0.25], np.float32))
    frame = env.render()
    assert frame.shape == first.shape == (400, 640, 3)
    crop = np.all(frame == np.array([46, 110, 38], np.uint8), axis=-1).mean()
    tractor = np.all(frame == np.array([200, 45, 35], np.uint8), axis=-1).sum()
    assert crop > 0.02 and tractor > 100
    assert not np.array_equal(first, frame)


def test_rows_from_files_through_make(tmp_path):
    """A CSV of waypoints (metres) and a GeoJSON LineString (WGS84) give followable curved rows: the
    curvature preview sees the waypoints' bend."""
    s = np.linspace(0.0, 120.0, 25)
    xy = np.stack([s, 0.002 * s**2], axis=1)  # a gentle left bend, curvature ~0.004 1/m
    csv = tmp_path / "row.csv"
    csv.write_text("x,y\n" + "\n".join(f"{x},{y}" for x, y in xy))
    lon0, lat0 = 30.5, 50.4
    lonlat = [[float(lon0 + x / (111_320.0 * np.cos(np.radians(lat0)))),
               float(lat0 + y / 110_540.0)] for x, y in xy]
    geojson = tmp_path / "row.geojson"
    geojson.write_text(json.dumps({"type": "Feature", "geometry": {
        "type": "LineString", "coordinates": lonlat}}))
    for path in (csv, geojson):
        env = gym.make("hemp_env:HempHarvesterCurved-v2", row=str(path), scenario="nominal")
        obs, _ = env.reset(seed=0)
        assert 0.002 < obs[-1] < 0.006 and obs[17] > 0.0
        assert env.unwrapped.params.rows.length[0] > 119.0

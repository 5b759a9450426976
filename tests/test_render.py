"""Rendering: rgb_array frames, human window, RecordVideo."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import hemp_env  # noqa: E402, F401
from hemp_env.wrappers.render import Renderer, geometry  # noqa: E402

ENV_ID = "hemp_env:HempHarvesterStraight-v2"


@pytest.fixture(scope="module")
def env():
    environment = gym.make(ENV_ID, render_mode="rgb_array")
    yield environment
    environment.close()


def test_rgb_frame_is_not_blank_and_follows_the_state(env):
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (400, 640, 3) and first.dtype == np.uint8
    colours = np.unique(first.reshape(-1, 3), axis=0)
    assert len(colours) > 8 and first.std() > 10
    for _ in range(15):
        env.step(np.array([1.0], np.float32))
    later = env.render()
    assert later.shape == first.shape
    assert np.mean(np.any(later != first, axis=-1)) > 0.01


def test_renderer_draws_what_the_geometry_says():
    p = hemp_env.AggregateParams.default()
    renderer = Renderer(float(p.header_offset), float(p.working_width))
    straight = np.zeros(12)
    turned = straight.copy()
    turned[2] = 0.3  # tractor heading
    frame_a = renderer.draw(geometry(p, straight, 0.0))
    frame_b = renderer.draw(geometry(p, turned, 0.2))
    changed = np.any(frame_a != frame_b, axis=-1)
    assert changed.mean() > 0.005
    # the tractor is at the front (right of the frame): that is where the pictures differ
    columns = np.flatnonzero(changed.any(axis=0))
    assert columns.mean() > frame_a.shape[1] / 2
    with pytest.raises(ValueError, match="pixels"):
        Renderer(1.0, 1.9, width=10, height=10)


def test_human_mode_runs_headless():
    environment = gym.make(ENV_ID, render_mode="human")
    environment.reset(seed=0)
    environment.step(np.zeros(1, np.float32))
    assert environment.render() is None
    window = environment.unwrapped._window
    assert window is not None and window.image is not None
    environment.close()


def test_record_video(tmp_path):
    pytest.importorskip("moviepy")
    environment = gym.make(ENV_ID, render_mode="rgb_array", max_episode_steps=8)
    folder = tmp_path / "videos"
    recorder = gym.wrappers.RecordVideo(environment, str(folder), episode_trigger=lambda _: True,
                                        disable_logger=True)
    recorder.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = recorder.step(np.zeros(1, np.float32))
        done = terminated or truncated
    recorder.close()
    videos = list(folder.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_geometry_is_computed_only_when_a_frame_is_drawn(monkeypatch):
    """Steps in rgb_array mode keep the states; `render` computes the trail for all of them,
    and the trail's header points are the header positions of those states."""
    from hemp_env.physics.kinematics import header_point
    from hemp_env.wrappers import gym_env

    calls = []
    original = gym_env.geometry
    monkeypatch.setattr(gym_env, "geometry", lambda *a: calls.append(1) or original(*a))
    environment = gym.make(ENV_ID, render_mode="rgb_array")
    environment.reset(seed=3)
    headers = []
    for _ in range(12):
        environment.step(np.array([0.5], np.float32))
        state = environment.unwrapped._state_layout.host_unflatten(
            tuple(np.asarray(c) for c in environment.unwrapped._state_flat))
        headers.append(np.asarray(header_point(environment.unwrapped.params.aggregate,
                                               state.physics[:6])))
    assert calls == []
    environment.render()
    assert len(calls) == 13  # the reset state and 12 steps
    trace = np.stack(environment.unwrapped._trace)
    np.testing.assert_allclose(trace[1:, 1], np.stack(headers), rtol=1e-6, atol=1e-6)
    environment.render()
    assert len(calls) == 13  # nothing new to compute
    environment.close()

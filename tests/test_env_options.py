"""The `gymnasium.make` options: one episode length, the spec records the options, ranges with
their reasons, parameter files, "did you mean" for misspelt names, the options table."""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hemp_env
from hemp_env.envs.common.env_params import FIELD_RANGES, make_env_params
from hemp_env.physics.params import AggregateParams
from hemp_env.wrappers.field_env import FIELD_OPTIONS
from hemp_env.wrappers.gym_env import OPTIONS
from hemp_env.wrappers.row_env import ROW_OPTIONS

DOCS = Path(__file__).resolve().parents[1] / "docs" / "straight.md"


def _episode_length(env: gym.Env) -> int:
    env.reset(seed=0)
    for n in range(1, 10_000):
        *_, terminated, truncated, _ = env.step(np.zeros(1, np.float32))
        if terminated or truncated:
            assert not terminated
            return n
    raise AssertionError("no episode end")


@pytest.mark.parametrize("options, steps", [
    ({"episode_duration": 3.0}, 30),
    ({"max_steps": 25}, 25),
    ({"max_episode_steps": 40}, 40),
    ({"episode_duration": 2.0, "max_steps": 20}, 20),            # agreeing values
    ({"episode_duration": 2.0, "max_episode_steps": 20}, 20),
])
def test_one_episode_length(options, steps):
    env = gym.make(hemp_env.ENV_ID, scenario="nominal", **options)
    assert env.spec.max_episode_steps == steps == env.unwrapped.max_steps
    assert _episode_length(env) == steps
    assert env.spec.kwargs["max_steps"] == steps and env.spec.kwargs["scenario"] == "nominal"
    again = gym.make(env.spec)  # the spec recreates the env
    assert again.spec.max_episode_steps == steps and _episode_length(again) == steps


def test_default_length_and_long_episodes():
    env = gym.make(hemp_env.ENV_ID)
    assert env.spec.max_episode_steps == 600 == env.unwrapped.max_steps
    assert env.spec.kwargs == {"scenario": "typical", "reward_form": "task", "max_steps": 600}
    long = gym.make(hemp_env.ENV_ID, episode_duration=100)
    assert long.spec.max_episode_steps == 1000 == long.unwrapped.max_steps
    assert gym.make(hemp_env.ENV_ID, max_episode_steps=1000).unwrapped.max_steps == 1000
    row = gym.make(hemp_env.ROW_ENV_ID, row="arc:50", max_episode_steps=12)
    assert row.spec.kwargs["row"] == "arc:50" and _episode_length(row) == 12


@pytest.mark.parametrize("options", [
    {"episode_duration": 100, "max_episode_steps": 500},
    {"episode_duration": 10, "max_steps": 20},
    {"max_steps": 30, "max_episode_steps": 31},
])
def test_conflicting_lengths(options):
    with pytest.raises(ValueError, match="give one of them"):
        gym.make(hemp_env.ENV_ID, **options)


def test_vector_envs_share_the_rule():
    venv = gym.make_vec(hemp_env.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                        episode_duration=7.0)
    assert int(np.asarray(venv.params.max_steps)) == 70
    sync = gym.make_vec(hemp_env.ENV_ID, num_envs=2, vectorization_mode="sync",
                        max_episode_steps=9)
    assert sync.envs[0].unwrapped.max_steps == 9
    with pytest.raises(ValueError, match="give one of them"):
        gym.make_vec(hemp_env.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                     episode_duration=7.0, max_episode_steps=8)


@pytest.mark.parametrize("name, value, reason", [
    ("initial_speed", 50.0, "saturates at 10 m/s"),
    ("initial_speed", 0.0, "move forward"),
    ("corridor_half_width", 12.0, "saturate at 10 m"),
    ("jackknife_angle", 4.0, "pi"),
    ("steering_time_constant", -0.1, "lag"),
    ("steering_rate_limit", 0.0, "never steers"),
])
def test_ranges_name_the_physical_reason(name, value, reason):
    assert name in FIELD_RANGES
    with pytest.raises(ValueError, match=f"'{name}' = .*outside.*{reason}"):
        gym.make(hemp_env.ENV_ID, **{name: value})


def test_aggregate_from_a_file(tmp_path):
    path = tmp_path / "machine.toml"
    path.write_text("header_offset = 1.2\n")
    for given in (str(path), path):
        env = gym.make(hemp_env.ENV_ID, aggregate=given).unwrapped
        assert float(env.params.aggregate.header_offset) == pytest.approx(1.2)
    assert float(make_env_params(aggregate=str(path)).aggregate.header_offset) == float(
        AggregateParams.load(path).header_offset)
    with pytest.raises(ValueError, match="parameter file"):
        gym.make(hemp_env.ENV_ID, aggregate=3)


@pytest.mark.parametrize("env_id, options, expected", [
    (hemp_env.ENV_ID, {"scenaro": "hard"}, "'scenario'"),
    (hemp_env.ENV_ID, {"scenario": "typcal"}, "'typical'"),
    (hemp_env.ENV_ID, {"integrator": "rk5"}, "'rk4'"),
    (hemp_env.ENV_ID, {"terms": {"slop": False}}, "'slope'"),
    (hemp_env.ENV_ID, {"reward": {"header_scael": 0.5}}, "'header_scale'"),
    ("HempHarvesterStraight-v1", {"reward": {"header_wieght": 0.5}}, "'header_weight'"),
    (hemp_env.ROW_ENV_ID, {"rwo": "arc"}, "'row'"),
    (hemp_env.ROW_ENV_ID, {"row": "s_curv"}, "'s_curve'"),
])
def test_did_you_mean(env_id, options, expected):
    with pytest.raises(ValueError, match=f"did you mean {expected}") as info:
        gym.make(env_id, **options)
    if "scenaro" in options:
        assert "'scenario'" in str(info.value).split("valid")[1]  # listed among the valid


def test_every_option_in_the_docs_table():
    text = DOCS.read_text()
    table = text[text.index("## Arguments"):]
    table = table[:table.index("\n## ", 4)]
    names = set(re.findall(r"^\| `(\w+)`", table, flags=re.MULTILINE))
    assert set(ROW_OPTIONS) | {"max_episode_steps"} <= names
    for name, (low, high, _, _) in FIELD_RANGES.items():
        row = next(line for line in table.splitlines() if line.startswith(f"| `{name}`"))
        assert f"({low:g}," in row or f"[{low:g}," in row, row
        assert f"{high:g}" in row, row


def test_every_field_option_in_the_field_page_table():
    """docs/field.md's arguments table lists every option the field task adds."""
    text = (DOCS.parent / "field.md").read_text()
    table = text[text.index("## Arguments"):]
    table = table[:table.index("\n## ", 4)]
    names = set(re.findall(r"^\| `(\w+)`", table, flags=re.MULTILINE))
    assert set(FIELD_OPTIONS) - set(OPTIONS) <= names

"""The shipped PPO residual still beats the calibrated fixed steering angle and LQI (guards against
physics or env changes breaking it silently)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.common.episodes import HELD_OUT_SEED
from agents.common.runs import portable_path, read_config
from agents.control.baselines import FixedAlpha
from agents.evaluation.metrics import policy_metrics
from agents.evaluation.policies import PRETRAINED, load_trained_policy, make_baseline
from agents.evaluation.rollout import run_episodes
from hemp_env import canonical_env_id
from hemp_env.envs.common.env_params import make_env_params

SEEDS = list(range(HELD_OUT_SEED, HELD_OUT_SEED + 4))
LEAD = {"apg_field": {False: 0.95, True: 0.84}, "apg_hard": {False: 0.93, True: 0.86},
        "apg_curved": {False: 0.95, True: 0.86}}
"""Largest header RMS of the shipped agents against LQI's (nominal, through faults) on these
four 30 s episodes, just above today's (the GRU agents 0.926 / 0.820 and 0.924 / 0.840,
`apg_hard`, a GRU too since this round, 0.906 / 0.827: the steering-priced agents gain less
in the first seconds than the earlier ones did; through faults on curved rows the fix-aware
LQI has the row's bend in its estimate since the agents were re-trained, and the agent's lead
over it is smaller)."""
HEADER_RMS_M, LQI_RATIO = 0.0185, 0.98
"""Bounds on the shipped PPO residual's header RMS on these four episodes (today 0.0180 m,
0.959x LQI's 0.0187; return 581.2 against LQI's 578.7, steering rate 5.7 against 7.1 deg/s)."""
DENSE_FAULTS = {"float_rate": 1 / 40, "outage_rate": 1 / 10}
"""GNSS faults 3x as frequent as the default process (a 30 s episode has ~3 outages and
~0.7 float periods; the first 30 s of these seeds have few under the default rates)."""


@pytest.fixture(scope="module")
def field():
    return make_env_params("typical")


def test_shipped_run_folder_is_complete():
    config = read_config(PRETRAINED)
    assert config["algo"] == "ppo" and config["status"] == "complete"
    for name in ("model.zip", "vecnormalize.pkl", "env_params.json", "hyperparams.yml"):
        assert (PRETRAINED / name).is_file(), name


def test_shipped_configs_name_no_folder_outside_the_project():
    """A run records a shipped file's path relative to the project (`runs.portable_path`), so
    no shipped config names the folder it was trained in."""
    for config in sorted(PRETRAINED.parent.glob("*/config.json")):
        for value in read_config(config.parent)["args"].values():
            assert not (isinstance(value, str) and value.startswith("/")), (config, value)
    inside = PRETRAINED.parent / "apg_field" / "hyperparams.yml"
    assert portable_path(inside) == "agents/pretrained/apg_field/hyperparams.yml"
    assert portable_path("/elsewhere/h.yml") == "/elsewhere/h.yml"
    assert portable_path(None) is None


def test_shipped_ppo_beats_the_calibrated_fixed_angle_and_its_lqi(field):
    """The shipped SB3 PPO, a residual on LQI, on four held-out seeds (float64 suite): no
    termination where the calibrated fixed angle leaves the corridor in three of the four,
    header RMS under `HEADER_RMS_M` and `LQI_RATIO` x LQI's, mean return above LQI's under
    the task reward."""
    from agents.control.lqi_residual import ResidualPolicy

    policy = load_trained_policy(PRETRAINED, field)
    assert isinstance(policy, ResidualPolicy)
    agent = run_episodes(policy, field, SEEDS)
    fixed = run_episodes(FixedAlpha.calibrated(field), field, SEEDS)
    lqi = run_episodes(make_baseline("lqi", field), field, SEEDS)
    ppo, reference, base = policy_metrics(agent), policy_metrics(fixed), policy_metrics(lqi)
    assert ppo["terminated"] == 0
    assert ppo["header_rms_m"] < 0.075 * reference["header_rms_m"]
    assert ppo["header_rms_m"] < HEADER_RMS_M
    assert ppo["header_rms_m"] < LQI_RATIO * base["header_rms_m"], (ppo, base)
    assert ppo["mean_return"] > base["mean_return"], (ppo, base)
    assert np.all(np.abs(agent.header_error[agent.valid]) < 0.15)


def _against_lqi(name: str, faults: bool) -> tuple[dict, dict]:
    """(the shipped agent's metrics, LQI's) on the first 30 s of `SEEDS` of the task it trained
    on (curved rows: random rows of the held-out pool), through `DENSE_FAULTS` against the
    fix-aware LQI where `faults`; the agent must play as a `ResidualPolicy`."""
    from agents.common.episodes import HELD_OUT_ROW_SEED
    from agents.control.fix_aware import FixAwarePolicy
    from agents.control.lqi_residual import ResidualPolicy
    from agents.control.lqr import LQRPolicy
    from agents.evaluation.policies import PRETRAINED_DIR
    from hemp_env.envs.curved.params import make_row_env_params

    folder = PRETRAINED_DIR / name
    config = read_config(folder)
    flag = "fix_quality" in config["env"]["observation"]
    params = make_env_params(config["scenario"], max_steps=300,
                             gnss_faults=DENSE_FAULTS if faults else False,
                             observe_fix_quality=flag)
    if canonical_env_id(config["env_id"]) == "HempHarvesterCurved-v2":
        params = make_row_env_params("random", env_params=params, row_seed=HELD_OUT_ROW_SEED)
    policy = load_trained_policy(folder, params)
    assert isinstance(policy, ResidualPolicy)
    lqi = LQRPolicy(params, integral_weight=1.0)
    if faults:
        lqi = FixAwarePolicy(lqi, params)
    return (policy_metrics(run_episodes(policy, params, SEEDS)),
            policy_metrics(run_episodes(lqi, params, SEEDS)))


@pytest.mark.parametrize("faults", [False, True], ids=["nominal", "gnss_faults"])
@pytest.mark.parametrize("name", ["apg_field", "apg_hard", "apg_curved"])
def test_shipped_apg_agents_beat_lqi_on_their_task(name, faults):
    """The recommended agents (APG residuals on LQI) play as `ResidualPolicy` and keep their lead
    over LQI on the first 30 s of four held-out episodes of the task they trained on (curved rows:
    random rows of the held-out pool; `LEAD`, no termination), and through GNSS faults against the
    fix-aware LQI (`agents.control.fix_aware`, the fix quality observed); the 50-episode figures are
    in the README."""
    from agents.evaluation.policies import PRETRAINED_DIR

    config = read_config(PRETRAINED_DIR / name)
    assert config["algo"] == "apg" and config["status"] == "complete"
    agent, reference = _against_lqi(name, faults)
    assert agent["terminated"] == 0
    assert agent["header_rms_m"] < LEAD[name][faults] * reference["header_rms_m"]


def test_the_default_evaluation_plays_every_shipped_agent():
    """`python -m agents.evaluate` without policies takes the shipped agents of the env id:
    each folder exists and loads on that env's evaluation params."""
    from agents.common.tasks import ENV_IDS, task_params
    from agents.evaluation.policies import resolve_policies, shipped_specs

    for env_id in ENV_IDS:
        specs = shipped_specs(env_id)
        assert specs and any(s.startswith("apg") for s in specs)
        policies = resolve_policies(specs, task_params(env_id))
        assert list(policies) == [s.split("=", 1)[0] for s in specs]
    # a former name plays today's agent, on its task
    from agents.evaluation.policies import (
        FORMER_NAMES,
        PRETRAINED_DIR,
        SHIPPED_AGENTS,
        trained_path,
    )

    for former, folder in FORMER_NAMES.items():
        assert not (PRETRAINED_DIR / former).exists()
        assert trained_path(former) == PRETRAINED_DIR / folder
        env_id = next(e for e, agents in SHIPPED_AGENTS.items() if folder in agents.values())
        assert list(resolve_policies([former], task_params(env_id))) == [former]
    # one name per agent: its folder's, in the tables and as `--recipe`
    from agents.training.settings import RECIPES

    for agents in SHIPPED_AGENTS.values():
        assert all(name == folder for name, folder in agents.items())
        assert set(agents) <= set(RECIPES)


@pytest.mark.slow
def test_the_shipped_field_agent_cuts_closer_than_lqi_on_an_unseen_field():
    """`apg_whole_field` (trained on the field task of random:100, half its episodes through
    GNSS faults) on a field it never saw, 60 m x 100 m with omega turns, four held-out episodes
    of two passes: every episode completes inside the boundary, and it misses and double-cuts
    less area than LQI and enters the next pass in a shorter distance (on the ground: 0.48 /
    0.25 against LQI's 0.56 / 0.27 m^2 per pass, settling 0.10 against 0.12 m)."""
    from agents.evaluation.field_metrics import field_policy_metrics
    from agents.evaluation.policies import resolve_policies
    from hemp_env.envs.field.params import make_field_env_params
    from tests.test_field_env import FIELD, HEADLAND

    params = make_field_env_params(FIELD, "typical", passes=2, headland_width=HEADLAND)
    policies = resolve_policies(["apg_whole_field", "lqi"], params)
    agent, lqi = (field_policy_metrics(run_episodes(policies[name], params, SEEDS))
                  for name in ("apg_whole_field", "lqi"))
    assert agent["completed"] == lqi["completed"] == len(SEEDS)
    assert agent["missed_m2_per_pass"] < 0.95 * lqi["missed_m2_per_pass"]
    assert agent["double_cut_m2_per_pass"] < 0.95 * lqi["double_cut_m2_per_pass"]
    assert agent["settling_m"] <= lqi["settling_m"]


SB3_LEAD = {"ppo_hard": 0.98, "ppo_curved": 0.98}
"""Largest header RMS of the shipped SB3 residuals on `hard` and on curved random rows against
LQI's on the first 30 s of these four held-out episodes, just above the measured 0.968 and
0.969 (float64 suite)."""


@pytest.mark.parametrize("name", sorted(SB3_LEAD))
def test_shipped_sb3_residuals_beat_lqi_on_their_task(name):
    """The SB3 PPO residuals of `hard` and of curved rows play as `ResidualPolicy` and lead
    LQI on their task's held-out episodes (curved: random rows of the held-out pool) with no
    termination; the 50-episode figures are in the README."""
    from agents.evaluation.policies import PRETRAINED_DIR

    config = read_config(PRETRAINED_DIR / name)
    assert config["algo"] == "ppo" and config["status"] == "complete"
    agent, reference = _against_lqi(name, faults=False)
    assert agent["terminated"] == 0
    assert agent["header_rms_m"] < SB3_LEAD[name] * reference["header_rms_m"]

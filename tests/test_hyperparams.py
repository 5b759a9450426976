"""agents.common.hyperparams and agents.sb3.algorithms: files, overrides, schedules, the safe
policy_kwargs parser and SB3's constructor keywords."""

from __future__ import annotations

import pytest
import torch
import yaml

from agents.common.hyperparams import HYPERPARAMS_DIR, apply_override, load_hyperparams
from agents.sb3.algorithms import (
    ALGORITHM_NAMES,
    SPECIAL_KEYS,
    algorithm_class,
    algorithm_kwargs,
    normalize_kwargs,
    parse_policy_kwargs,
    parse_schedule,
)

nn, optim = torch.nn, torch.optim


# ------------------------------------------------------------------ files and overrides
def test_shipped_files_are_package_resources():
    for algo in ALGORITHM_NAMES:
        assert (HYPERPARAMS_DIR / f"{algo}.yml").is_file()
        params = load_hyperparams(algo, "HempHarvesterStraight-v2")
        kwargs = algorithm_kwargs(algo, params)
        assert "n_timesteps" in params and not set(SPECIAL_KEYS) & set(kwargs)
        assert algorithm_class(algo).__name__ == algo.upper()
    assert algorithm_kwargs("ppo", load_hyperparams("ppo", "HempHarvesterStraight-v2"))[
        "policy_kwargs"]["activation_fn"] is nn.Tanh
    assert "action_noise" in algorithm_kwargs("td3", load_hyperparams(
        "td3", "HempHarvesterStraight-v2"))


def test_file_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        load_hyperparams("ppo", "HempHarvesterStraight-v2", tmp_path / "missing.yml")
    bad = tmp_path / "bad.yml"
    bad.write_text("a: [1,\n")
    with pytest.raises(ValueError, match="is not valid YAML"):
        load_hyperparams("ppo", "HempHarvesterStraight-v2", bad)
    with pytest.raises(ValueError, match=r"no entry for env id 'CartPole-v1' \(entries: \["):
        load_hyperparams("ppo", "CartPole-v1")
    with pytest.raises(ValueError, match="unknown algorithm 'dqn'"):
        algorithm_class("dqn")


def test_overrides_with_dotted_keys(tmp_path):
    file = tmp_path / "ppo.yml"
    file.write_text("Env-v0:\n  n_steps: 8\n  policy_kwargs: {net_arch: [4]}\n")
    params = load_hyperparams("ppo", "Env-v0", str(file), [
        "n_steps=16", "gamma=0.9", "policy_kwargs.net_arch=[8, 8]",
        "policy_kwargs.optimizer_kwargs.eps=1.0e-5", "normalize=false", "note=a=b",
        "learning_rate=1e-4", "ent_coef=5E-3"])
    assert params == {"n_steps": 16, "gamma": 0.9, "normalize": False, "note": "a=b",
                      "learning_rate": 1e-4, "ent_coef": 5e-3,
                      "policy_kwargs": {"net_arch": [8, 8], "optimizer_kwargs": {"eps": 1e-5}}}
    assert isinstance(params["learning_rate"], float)  # YAML 1.1 alone reads "1e-4" as text
    assert load_hyperparams("ppo", "Env-v0", file)["n_steps"] == 8  # the file is not changed
    target: dict = {"gamma": 0.9}
    for text, message in [("gamma", "must be KEY=VALUE"), ("=1", "has no key"),
                          ("gamma.x=1", "'gamma' is not a mapping")]:
        with pytest.raises(ValueError, match=message):
            apply_override(target, text)


def test_override_with_an_rl_zoo_string():
    params = load_hyperparams("ppo", "HempHarvesterStraight-v2", overrides=[
        "policy_kwargs=dict(net_arch=dict(pi=[32], vf=[16]), activation_fn=nn.ReLU)"])
    kwargs = algorithm_kwargs("ppo", params)["policy_kwargs"]
    assert kwargs == {"net_arch": {"pi": [32], "vf": [16]}, "activation_fn": nn.ReLU}


# ------------------------------------------------------------------ schedules and kwargs
def test_linear_schedules():
    schedule = parse_schedule("learning_rate", "lin_3e-4")
    assert schedule(1.0) == pytest.approx(3e-4) and schedule(0.25) == pytest.approx(7.5e-5)
    assert schedule(0.0) == 0.0
    assert parse_schedule("learning_rate", 1e-3) == 1e-3
    assert parse_schedule("ent_coef", "auto") == "auto"
    with pytest.raises(ValueError, match="clip_range 'lin_x': lin_X needs a number X"):
        parse_schedule("clip_range", "lin_x")
    kwargs = algorithm_kwargs("ppo", {"learning_rate": "lin_1e-3", "clip_range": "lin_0.2",
                                      "clip_range_vf": 0.5})
    assert kwargs["learning_rate"](0.5) == pytest.approx(5e-4)
    assert kwargs["clip_range"](0.5) == pytest.approx(0.1) and kwargs["clip_range_vf"] == 0.5


def test_algorithm_kwargs_errors():
    with pytest.raises(ValueError, match=r"unknown hyperparameter\(s\) \['learning_rat'\]"):
        algorithm_kwargs("ppo", {"learning_rat": 1e-3})
    with pytest.raises(ValueError, match="noise_type 'ou' is not supported"):
        algorithm_kwargs("td3", {"noise_type": "ou"})
    noise = algorithm_kwargs("td3", {"noise_type": "normal", "noise_std": 0.3}, n_actions=2)
    assert noise["action_noise"]().shape == (2,)


def test_normalize_kwargs():
    assert normalize_kwargs({}, 0.9) == {"norm_obs": True, "norm_reward": True, "gamma": 0.9}
    assert normalize_kwargs({"normalize": False}, 0.9) is None
    assert normalize_kwargs({"normalize": {"norm_reward": False, "clip_obs": 5.0}}, 0.99) == {
        "norm_obs": True, "norm_reward": False, "gamma": 0.99, "clip_obs": 5.0}
    with pytest.raises(ValueError, match=r"normalize: unknown key\(s\) \['gamma'\]"):
        normalize_kwargs({"normalize": {"gamma": 0.5}}, 0.99)
    with pytest.raises(ValueError, match="must be true, false or a mapping, got 'yes'"):
        normalize_kwargs({"normalize": "yes"}, 0.99)


# ------------------------------------------------------------------ policy_kwargs
@pytest.mark.parametrize("text, expected", [
    ("dict(net_arch=dict(pi=[256], vf=[256]))", {"net_arch": {"pi": [256], "vf": [256]}}),
    ("dict(log_std_init=-2, ortho_init=False, net_arch=[dict(pi=[64, 64], vf=[64, 64])])",
     {"log_std_init": -2, "ortho_init": False, "net_arch": [{"pi": [64, 64], "vf": [64, 64]}]}),
    ("dict(net_arch=dict(pi=[8], qf=[8]), activation_fn=nn.ReLU, use_expln=True, "
     "optimizer_kwargs=dict(eps=1e-5, betas=(0.9, 0.999), weight_decay=0.0), "
     "squash_output=None)",
     {"net_arch": {"pi": [8], "qf": [8]}, "activation_fn": nn.ReLU, "use_expln": True,
      "optimizer_kwargs": {"eps": 1e-5, "betas": (0.9, 0.999), "weight_decay": 0.0},
      "squash_output": None}),
    ("  {'net_arch': {'pi': [32]}, 'log_std_init': -0.5, 'features': dict(a=dict(b=[-1]))} ",
     {"net_arch": {"pi": [32]}, "log_std_init": -0.5, "features": {"a": {"b": [-1]}}}),
    ("dict()", {}),
])
def test_rl_zoo_strings(text, expected):
    assert parse_policy_kwargs(text) == expected


def test_mappings_from_yaml():
    raw = yaml.safe_load("net_arch: {pi: [64, 64], vf: [64]}\nactivation_fn: nn.ELU\n"
                         "optimizer_class: th.optim.AdamW\nlog_std_init: -1.0\n")
    kwargs = parse_policy_kwargs(raw)
    assert kwargs == {"net_arch": {"pi": [64, 64], "vf": [64]}, "activation_fn": nn.ELU,
                      "optimizer_class": optim.AdamW, "log_std_init": -1.0}
    assert raw["activation_fn"] == "nn.ELU"  # the input is not modified
    assert parse_policy_kwargs(None) == {}
    assert parse_policy_kwargs(kwargs) == kwargs  # classes pass through
    with pytest.raises(ValueError, match="unknown activation_fn 'swish'"):
        parse_policy_kwargs({"activation_fn": "swish"})
    with pytest.raises(ValueError, match="unknown optimizer_class <class 'torch.nn"):
        parse_policy_kwargs({"optimizer_class": nn.ReLU})
    with pytest.raises(ValueError, match="key 1 is not a string"):
        parse_policy_kwargs({1: 2})
    with pytest.raises(ValueError, match=r"must be a mapping, got \[64, 64\]"):
        parse_policy_kwargs([64, 64])


@pytest.mark.parametrize("spelling, cls", [
    ("nn.ReLU", nn.ReLU), ("th.nn.ReLU", nn.ReLU), ("torch.nn.ReLU", nn.ReLU),
    ("nn.Tanh", nn.Tanh), ("nn.LeakyReLU", nn.LeakyReLU), ("torch.nn.GELU", nn.GELU),
    ("th.nn.SiLU", nn.SiLU), ("nn.ELU", nn.ELU),
    ("'relu'", nn.ReLU), ("'ReLU'", nn.ReLU), ("'nn.Tanh'", nn.Tanh), ("'tanh'", nn.Tanh),
    ("'leaky_relu'", nn.LeakyReLU), ("'th.nn.gelu'", nn.GELU), ("'torch.nn.SiLU'", nn.SiLU),
])
def test_activation_spellings(spelling, cls):
    assert parse_policy_kwargs(f"dict(activation_fn={spelling})")["activation_fn"] is cls
    name = yaml.safe_load(spelling)
    assert parse_policy_kwargs({"activation_fn": name})["activation_fn"] is cls


@pytest.mark.parametrize("spelling, cls", [
    ("th.optim.Adam", optim.Adam), ("torch.optim.RMSprop", optim.RMSprop),
    ("optim.SGD", optim.SGD), ("th.optim.AdamW", optim.AdamW),
    ("'adam'", optim.Adam), ("'RMSprop'", optim.RMSprop), ("'rmsprop'", optim.RMSprop),
    ("'th.optim.AdamW'", optim.AdamW), ("'torch.optim.SGD'", optim.SGD),
])
def test_optimizer_spellings(spelling, cls):
    assert parse_policy_kwargs(f"dict(optimizer_class={spelling})")["optimizer_class"] is cls
    name = yaml.safe_load(spelling)
    assert parse_policy_kwargs({"optimizer_class": name})["optimizer_class"] is cls


@pytest.mark.parametrize("text, message", [
    ("dict(activation_fn=lambda x: x)", "lambda 'lambda x: x' is not allowed"),
    ("dict(net_arch=[n for n in range(3)])", "comprehension '[n for n in range(3)]'"),
    ("dict(net_arch={k: [8] for k in 'ab'})", "comprehension"),
    ("dict(net_arch=list(range(3)))", "call 'list(range(3))' is not allowed"),
    ("__import__('os').system('true')", "call \"__import__('os').system('true')\""),
    ("dict(activation_fn=nn.ReLU())", "call 'nn.ReLU()' is not allowed"),
    ("dict([('a', 1)])", "positional argument \"[('a', 1)]\" is not allowed"),
    ("dict(**base, net_arch=[8])", "** unpacking '**base' is not allowed"),
    ("{**base, 'net_arch': [8]}", "** unpacking '**base' is not allowed"),
    ("dict(net_arch=[*sizes])", "unpacking '*sizes' is not allowed"),
    ("dict(net_arch=sizes)", "name 'sizes' is not allowed"),
    ("dict(net_arch=nn.ReLU)", "name 'nn.ReLU' is not allowed"),
    ("dict(net_arch=dict(activation_fn=nn.ReLU))", "name 'nn.ReLU' is not allowed"),
    ("dict(activation_fn=ReLU)", "name 'ReLU' is not allowed"),
    ("dict(activation_fn=os.path.ReLU)", "unknown activation_fn 'os.path.ReLU'"),
    ("dict(activation_fn=nn.Softmax)", "unknown activation_fn 'nn.Softmax'"),
    ("dict(activation_fn='sigmoid')", "unknown activation_fn 'sigmoid'"),
    ("dict(activation_fn=th.optim.Adam)", "unknown activation_fn 'th.optim.Adam'"),
    ("dict(optimizer_class=nn.ReLU)", "unknown optimizer_class 'nn.ReLU'"),
    ("dict(activation_fn=f().ReLU)", "call 'f()' is not allowed"),
    ("dict(log_std_init=-x)", "operator '-x' is not allowed"),
    ("dict(log_std_init=-True)", "operator '-True' is not allowed"),
    ("dict(log_std_init=+1)", "operator '+1' is not allowed"),
    ("dict(log_std_init=1 + 2)", "operator '1 + 2' is not allowed"),
    ("dict(net_arch={8, 8})", "set '{8, 8}' is not allowed"),
    ("dict(a=b'x')", "expression \"b'x'\" is not allowed"),
    ("dict(a=1j)", "expression '1j' is not allowed"),
    ("dict(a=...)", "expression '...' is not allowed"),
    ("{1: [8]}", "key '1' is not allowed (keys must be strings)"),
    ("dict(a=1, a=2)", "duplicate key 'a'"),
    ("{'a': 1, 'a': 2}", "duplicate key 'a'"),
    ("[64, 64]", "must be a mapping, got [64, 64]"),
    ("dict(net_arch=[64", "is not a Python expression"),
    ("net_arch = [64]", "is not a Python expression"),
    ("dict(a=1)\x00", "is not a Python expression"),
])
def test_rejections_name_the_offending_piece(text, message):
    with pytest.raises(ValueError, match="policy_kwargs") as error:
        parse_policy_kwargs(text)
    assert message in str(error.value)


def test_parsed_kwargs_build_the_sb3_policy():
    from stable_baselines3 import PPO

    kwargs = parse_policy_kwargs("dict(net_arch=dict(pi=[16], vf=[8]), activation_fn=nn.ReLU, "
                                 "optimizer_class=th.optim.RMSprop, "
                                 "optimizer_kwargs=dict(eps=1e-5))")
    model = PPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=64, policy_kwargs=kwargs,
                device="cpu")
    assert isinstance(model.policy.optimizer, optim.RMSprop)
    assert model.policy.optimizer.defaults["eps"] == 1e-5
    layers = list(model.policy.mlp_extractor.policy_net)
    assert isinstance(layers[0], nn.Linear) and layers[0].out_features == 16
    assert isinstance(layers[1], nn.ReLU)

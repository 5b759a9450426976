"""Hyperparameters of a training run, rl-baselines3-zoo style.

A YAML file per algorithm (default: the package's `agents/hyperparams/ALGO.yml`) maps env ids
to hyperparameters. `SPECIAL_KEYS` are read by the training script; every other key is a
constructor argument of the SB3 algorithm. Values as in rl-zoo: `lin_X` is a linear schedule
from X to 0, `policy_kwargs` a mapping or a `dict(...)` string, parsed without evaluating code
(`parse_policy_kwargs`).
"""

from __future__ import annotations

import ast
import copy
import importlib
import inspect
from collections.abc import Callable, Mapping, Sequence
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ALGORITHM_NAMES = ("ppo", "sac", "td3")
SPECIAL_KEYS = ("n_timesteps", "n_envs", "policy", "normalize", "noise_type", "noise_std")
"""Hyperparameter-file keys that are not arguments of the algorithm's constructor."""
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
"""Keys whose value may be a `lin_X` schedule."""
HYPERPARAMS_DIR: Traversable = resources.files("agents") / "hyperparams"
"""The shipped hyperparameter files, `ALGO.yml`."""
TORCH_CLASSES = {
    "activation_fn": ("torch.nn", ("Tanh", "ReLU", "ELU", "LeakyReLU", "GELU", "SiLU")),
    "optimizer_class": ("torch.optim", ("Adam", "AdamW", "Adamax", "NAdam", "RAdam", "RMSprop",
                                        "SGD", "Adagrad")),
}
"""`policy_kwargs` entries that name a torch class: (module, accepted class names)."""


def algorithm_class(name: str) -> type:
    """The SB3 class of an algorithm name; `ValueError` listing the valid names otherwise."""
    if name not in ALGORITHM_NAMES:
        raise ValueError(f"unknown algorithm {name!r}; valid: {list(ALGORITHM_NAMES)}")
    import stable_baselines3

    return getattr(stable_baselines3, name.upper())


# ------------------------------------------------------------------ files and overrides
def load_hyperparams(algo: str, env_id: str, path: str | Path | None = None,
                     overrides: Sequence[str] = ()) -> dict[str, Any]:
    """The hyperparameters of `env_id` in the algorithm's file, with `overrides` applied."""
    file = Path(path) if path else HYPERPARAMS_DIR / f"{algo}.yml"
    if not file.is_file():
        raise FileNotFoundError(f"hyperparameter file {str(file)!r} not found")
    try:
        content = yaml.safe_load(file.read_text()) or {}
    except yaml.YAMLError as err:
        raise ValueError(f"{str(file)!r} is not valid YAML: {err}") from err
    if env_id not in content:
        raise ValueError(f"{str(file)!r} has no entry for env id {env_id!r} "
                         f"(entries: {sorted(content)})")
    params = copy.deepcopy(content[env_id])
    for text in overrides:
        apply_override(params, text)
    return params


def apply_override(params: dict[str, Any], text: str) -> None:
    """Set `KEY=VALUE` in `params` in place: VALUE read by `yaml_value`, a dotted KEY for
    nested entries (missing levels are created)."""
    if "=" not in text:
        raise ValueError(f"hyperparameter override {text!r} must be KEY=VALUE")
    key, value = text.split("=", 1)
    if not key:
        raise ValueError(f"hyperparameter override {text!r} has no key")
    *parents, last = key.split(".")
    target = params
    for name in parents:
        target = target.setdefault(name, {})
        if not isinstance(target, dict):
            raise ValueError(f"override {text!r}: {name!r} is not a mapping")
    target[last] = yaml_value(value)


def yaml_value(text: str) -> Any:
    """`text` read as YAML, where a number in exponent notation without a dot (`1e-4`, which
    YAML 1.1 reads as a string) is a float."""
    value = yaml.safe_load(text)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


# ------------------------------------------------------------------ algorithm arguments
def linear_schedule(start: float) -> Callable[[float], float]:
    """rl-zoo's `lin_X`: `start` times SB3's progress remaining (1 at the start, 0 at the end)."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * start

    return schedule


def parse_schedule(key: str, value: Any) -> Any:
    """A `lin_X` string as `linear_schedule(X)`; any other value unchanged."""
    if not (isinstance(value, str) and value.startswith("lin_")):
        return value
    try:
        return linear_schedule(float(value[4:]))
    except ValueError as err:
        raise ValueError(f"{key} {value!r}: lin_X needs a number X") from err


def algorithm_kwargs(algo: str, hyperparams: dict[str, Any], n_actions: int = 1
                     ) -> dict[str, Any]:
    """Constructor keywords of the SB3 algorithm from the hyperparameters; `ValueError` for
    names the algorithm does not take. `n_actions`: size of the action noise of `noise_type`."""
    cls = algorithm_class(algo)
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}
    kwargs = {k: v for k, v in hyperparams.items() if k not in SPECIAL_KEYS}
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise ValueError(f"{algo}: unknown hyperparameter(s) {unknown}; valid: "
                         f"{sorted(accepted | set(SPECIAL_KEYS))}")
    for key in SCHEDULE_KEYS:
        if key in kwargs:
            kwargs[key] = parse_schedule(key, kwargs[key])
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = parse_policy_kwargs(kwargs["policy_kwargs"])
    noise = hyperparams.get("noise_type")
    if noise is not None:
        from stable_baselines3.common.noise import NormalActionNoise

        if noise != "normal":
            raise ValueError(f"noise_type {noise!r} is not supported (use 'normal')")
        std = float(hyperparams.get("noise_std", 0.1))
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n_actions), std * np.ones(n_actions))
    return kwargs


def normalize_kwargs(hyperparams: dict[str, Any], gamma: float) -> dict[str, Any] | None:
    """VecNormalize keywords from the `normalize` entry (True, False or a mapping); None for
    no normalisation."""
    value = hyperparams.get("normalize", True)
    if value is False:
        return None
    kwargs = {"norm_obs": True, "norm_reward": True, "gamma": gamma}
    if isinstance(value, dict):
        unknown = sorted(set(value) - {"norm_obs", "norm_reward", "clip_obs", "clip_reward"})
        if unknown:
            raise ValueError(f"normalize: unknown key(s) {unknown}")
        kwargs.update(value)
    elif value is not True:
        raise ValueError(f"normalize must be true, false or a mapping, got {value!r}")
    return kwargs


# ------------------------------------------------------------------ policy_kwargs
def parse_policy_kwargs(raw: Any) -> dict[str, Any]:
    """`policy_kwargs` as SB3 takes them, from a mapping (YAML) or an rl-zoo string such as
    `"dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.ReLU)"`; None gives `{}`.

    Strings may hold only dict literals, `dict(key=value, ...)`, lists, tuples, numbers,
    strings, booleans, None and negative numbers, plus torch names as the values of
    `TORCH_CLASSES` entries. Those entries (from strings or mappings) name the class as
    `nn.ReLU`, `th.nn.ReLU`, `torch.nn.ReLU` or a string (`"relu"`, `"ReLU"`, `"nn.ReLU"`;
    optimizers likewise with `optim.`) and become the torch class. Anything else is a
    `ValueError` naming it.
    """
    return {key: torch_class(key, value) if key in TORCH_CLASSES else value
            for key, value in policy_kwargs_literal(raw).items()}


def policy_kwargs_literal(raw: Any) -> dict[str, Any]:
    """`policy_kwargs` as a plain mapping, from a mapping or a string (read as
    `parse_policy_kwargs` does), with torch names left as written; None gives `{}`."""
    if raw is None:
        return {}
    if isinstance(raw, str):
        raw = _PolicyKwargsParser(raw).parse()
    if not isinstance(raw, Mapping):
        raise ValueError(f"policy_kwargs must be a mapping, got {raw!r}")
    for key in raw:
        if not isinstance(key, str):
            raise ValueError(f"policy_kwargs: key {key!r} is not a string")
    return dict(raw)


def torch_class(key: str, value: Any) -> type:
    """The torch class that `value` names for the `TORCH_CLASSES` entry `key` (the class
    itself, or a name with or without its module prefix, in any case, `_` ignored)."""
    module_name, names = TORCH_CLASSES[key]
    if isinstance(value, type) and value.__name__ in names:
        module = importlib.import_module(module_name)
        if getattr(module, value.__name__) is value:
            return value
    return getattr(importlib.import_module(module_name), class_name(key, value))


def class_name(key: str, value: Any) -> str:
    """The canonical class name (e.g. `Tanh`) that `value` names for the `TORCH_CLASSES` entry
    `key`, as `torch_class` reads it, without importing torch; `ValueError` otherwise."""
    module_name, names = TORCH_CLASSES[key]
    short = module_name.removeprefix("torch.")
    if isinstance(value, str):
        name = value.strip()
        prefix = next((p for p in (f"{module_name}.", f"th.{short}.", f"{short}.")
                       if name.startswith(p)), "")
        by_key = {n.lower(): n for n in names}
        found = by_key.get(name[len(prefix):].lower().replace("_", ""))
        if found is not None:
            return found
    raise ValueError(f"policy_kwargs: unknown {key} {value!r}; valid: {list(names)}, written "
                     f"{short}.NAME, th.{short}.NAME, {module_name}.NAME or as a string")


_FORBIDDEN = ((ast.Lambda, "lambda"), (ast.Call, "call"), (ast.Name, "name"),
              (ast.Attribute, "name"), (ast.Starred, "unpacking"), (ast.Set, "set"),
              ((ast.UnaryOp, ast.BinOp, ast.BoolOp, ast.Compare), "operator"),
              ((ast.ListComp, ast.SetComp, ast.DictComp, ast.GeneratorExp), "comprehension"))


class _PolicyKwargsParser:
    """Walks the syntax tree of one `policy_kwargs` string; nothing of it is evaluated."""

    def __init__(self, text: str) -> None:
        self.text = text

    def parse(self) -> Any:
        try:
            tree = ast.parse(self.text.strip(), mode="eval")
        except (SyntaxError, ValueError) as err:
            reason = err.msg if isinstance(err, SyntaxError) else str(err)
            raise ValueError(f"policy_kwargs {self.text!r} is not a Python expression: "
                             f"{reason}") from err
        return self.value(tree.body, top=True)

    def value(self, node: ast.expr, key: str | None = None, top: bool = False) -> Any:
        """The literal `node` stands for; `key`: the top-level entry whose value it is."""
        if isinstance(node, ast.Constant) and _is_literal(node.value):
            return node.value
        if (isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub)
                and isinstance(node.operand, ast.Constant) and _is_number(node.operand.value)):
            return -node.operand.value
        if isinstance(node, ast.List | ast.Tuple):
            items = [self.value(item) for item in node.elts]
            return items if isinstance(node, ast.List) else tuple(items)
        if isinstance(node, ast.Dict):
            return self.mapping(list(zip(node.keys, node.values, strict=True)), top)
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id == "dict"):
            return self.dict_call(node, top)
        if key in TORCH_CLASSES and isinstance(node, ast.Attribute):
            return self.dotted_name(node)
        raise self.error(node)

    def dict_call(self, node: ast.Call, top: bool) -> dict[str, Any]:
        if node.args:
            raise self.error(node.args[0], "positional argument",
                             " (dict() takes key=value only)")
        pairs = []
        for keyword in node.keywords:
            if keyword.arg is None:
                raise self.error(keyword.value, "** unpacking", prefix="**")
            pairs.append((ast.Constant(keyword.arg), keyword.value))
        return self.mapping(pairs, top)

    def mapping(self, pairs: list[tuple[ast.expr | None, ast.expr]], top: bool
                ) -> dict[str, Any]:
        result: dict[str, Any] = {}
        for key_node, value_node in pairs:
            if key_node is None:
                raise self.error(value_node, "** unpacking", prefix="**")
            if not (isinstance(key_node, ast.Constant) and isinstance(key_node.value, str)):
                raise self.error(key_node, "key", " (keys must be strings)")
            key = key_node.value
            if key in result:
                raise ValueError(f"policy_kwargs: duplicate key {key!r} in {self.text!r}")
            result[key] = self.value(value_node, key if top else None)
        return result

    def dotted_name(self, node: ast.Attribute) -> str:
        """`nn.ReLU`-like attribute chains as their text (checked by `torch_class`)."""
        parts: list[str] = []
        part: ast.expr = node
        while isinstance(part, ast.Attribute):
            parts.insert(0, part.attr)
            part = part.value
        if not isinstance(part, ast.Name):
            raise self.error(part)
        return ".".join([part.id, *parts])

    def error(self, node: ast.expr, what: str | None = None, hint: str = "",
              prefix: str = "") -> ValueError:
        if what is None:
            what = next((name for kinds, name in _FORBIDDEN if isinstance(node, kinds)),
                        "expression")
            if what == "name":
                hint = (" (torch names only as the value of "
                        f"{' or '.join(TORCH_CLASSES)}, e.g. nn.ReLU, th.optim.Adam)")
        piece = prefix + ast.unparse(node)
        return ValueError(f"policy_kwargs: {what} {piece!r} is not allowed{hint} "
                          f"(in {self.text!r})")


def _is_literal(value: Any) -> bool:
    return value is None or isinstance(value, bool | int | float | str)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)

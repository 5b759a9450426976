"""Hyperparameter files and the values in them, rl-baselines3-zoo style, for every backend.

A YAML file per algorithm (default: the package's `agents/hyperparams/ALGO.yml`) maps env ids
to hyperparameters; `--hyperparams KEY=VALUE` overrides entries (`apply_override`). The value
forms every backend reads the same way are parsed here, once: `lin_X` (a linear schedule from X
to 0, `parse_linear`), `normalize` (true, false or a mapping, `normalize_settings`),
`policy_kwargs` (a mapping or a `dict(...)` string, read without evaluating code,
`policy_kwargs_literal`) and the torch class names in it (`class_name`, `ACTIVATION_NAMES`).
The SB3 constructor keywords built from them are `agents.sb3.algorithms`; the JAX PPO's are
`agents.jaxrl.config`.
"""

from __future__ import annotations

import ast
import copy
from collections.abc import Mapping, Sequence
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

import yaml

from hemp_env import canonical_env_id

HYPERPARAMS_DIR: Traversable = resources.files("agents") / "hyperparams"
"""The shipped hyperparameter files, `ALGO.yml`."""
ACTIVATION_NAMES = ("Tanh", "ReLU", "ELU", "LeakyReLU", "GELU", "SiLU")
"""Hidden-layer activations every backend implements (torch class names)."""
TORCH_CLASSES = {
    "activation_fn": ("torch.nn", ACTIVATION_NAMES),
    "optimizer_class": ("torch.optim", ("Adam", "AdamW", "Adamax", "NAdam", "RAdam", "RMSprop",
                                        "SGD", "Adagrad")),
}
"""`policy_kwargs` entries that name a torch class: (module, accepted class names)."""
NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward")
"""Keys of a `normalize` mapping (VecNormalize's names)."""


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
    env_id = canonical_env_id(env_id)
    content = {canonical_env_id(key): value for key, value in content.items()}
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


# ------------------------------------------------------------------ value forms
def parse_linear(key: str, value: Any) -> tuple[Any, bool]:
    """(start value, whether it is a `lin_X` schedule) of a hyperparameter value: `lin_X`
    gives (X, True), any other value (value, False); `ValueError` for `lin_` without a
    number."""
    if not (isinstance(value, str) and value.startswith("lin_")):
        return value, False
    try:
        return float(value[4:]), True
    except ValueError as err:
        raise ValueError(f"{key} {value!r}: lin_X needs a number X") from err


def normalize_settings(value: Any) -> dict[str, Any] | None:
    """The `normalize` entry (true, false or a mapping of `NORMALIZE_KEYS`) as VecNormalize's
    settings: norm_obs and norm_reward (on unless set) and the clips that are set (VecNormalize's
    default 10 otherwise); None for false."""
    if value is False:
        return None
    settings: dict[str, Any] = {"norm_obs": True, "norm_reward": True}
    if isinstance(value, dict):
        unknown = sorted(set(value) - set(NORMALIZE_KEYS))
        if unknown:
            raise ValueError(f"normalize: unknown key(s) {unknown}; valid: "
                             f"{list(NORMALIZE_KEYS)}")
        settings.update({k: (float(v) if k.startswith("clip") else bool(v))
                         for k, v in value.items()})
    elif value is not True:
        raise ValueError(f"normalize must be true, false or a mapping, got {value!r}")
    return settings


# ------------------------------------------------------------------ policy_kwargs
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

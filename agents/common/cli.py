"""The flag vocabulary every command shares (`docs/cli.md`), and its one error line.

`--env-id`, `--scenario` (choices shown), `--gnss-faults`, `--row` (HempHarvesterCurved-v2
only: an error on the straight row), `--aggregate FILE`, `--episodes`, `--episode-seed` (the
first held-out episode; `--seed` is training's seed only), `--out`, `--progress/--no-progress`,
`--reward NAME=VALUE`. A command prints `error: ...` and exits 2 on bad input (`fail`).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from typing import Any

from agents.common.tasks import DEFAULT_FIELD, ENV_IDS, EVAL_ENV_IDS, FIELD_ENV_ID
from hemp_env import canonical_env_id
from hemp_env._names import check_names
from hemp_env.envs.common.disturbances import SCENARIO_ALIASES, SCENARIOS
from hemp_env.envs.common.rewards import REWARD_FORMS
from hemp_env.envs.field.params import GUIDANCE_MODES

DEFAULT_ROW = "random"
"""The row of HempHarvesterCurved-v2 when `--row` is not given."""


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Help with each flag's default (unless its text already tells it, or it is None) and
    the description as written."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text or action.default in (None, argparse.SUPPRESS, []) or (
                not action.option_strings):
            return text
        return text + " (default: %(default)s)"


def fail(message: Any) -> int:
    """Print `error: message` to stderr; the exit status 2 of bad input."""
    print(f"error: {message}", file=sys.stderr)
    return 2


def scenario_arg(text: str) -> str:
    """A `--scenario` value: a former name (`SCENARIO_ALIASES`: `field`) read as the current
    one, anything else as given (the parser's `choices` refuse an unknown one)."""
    return SCENARIO_ALIASES.get(text, text)


def add_task(parser: argparse.ArgumentParser, *, env_id: bool = True, row: bool = True,
             aggregate: bool = True, field: bool = False) -> None:
    """`--env-id`, `--scenario`, `--row` and `--aggregate` of the task to play; with `field`
    also the field task's id, `--field`, `--passes` and `--guidance`."""
    if env_id:
        ids = EVAL_ENV_IDS if field else ENV_IDS
        parser.add_argument("--env-id", default=ENV_IDS[0], choices=ids, type=canonical_env_id,
                            help=f"{ENV_IDS[0]} (straight row) or {ENV_IDS[1]} (curved rows)"
                                 + (f" or {FIELD_ENV_ID} (a whole field)" if field else "")
                                 + " (default: %(default)s)")
    if field:
        parser.add_argument("--field", default=None, metavar="FIELD",
                            help=f"{FIELD_ENV_ID} only: a shipped field (rectangle, trapezoid, "
                                 f"concave_edge), random:SEED (a random field) or a "
                                 f".geojson/.csv boundary file (default: {DEFAULT_FIELD})")
        parser.add_argument("--passes", type=int, default=2,
                            help=f"{FIELD_ENV_ID} only: passes per episode, from a drawn pass; "
                                 f"0: the whole field (default: %(default)s)")
        parser.add_argument("--guidance", default="gnss", choices=GUIDANCE_MODES,
                            help=f"{FIELD_ENV_ID} only: what the header-error channel reads on "
                                 f"passes: the GNSS's offset from the planned line or the edge "
                                 f"sensor's distance to the standing crop's edge (default: "
                                 f"%(default)s)")
    parser.add_argument("--scenario", default="typical", type=scenario_arg,
                        choices=list(SCENARIOS),
                        help="disturbance scenario; field is read as typical (default: "
                             "%(default)s)")
    if row:
        parser.add_argument("--row", default=None,
                            help=f"{ENV_IDS[1]} only: straight, arc[:R], s_curve[:R], "
                                 f"clothoid[:R], random, mixed (random rows with straights "
                                 f"and arcs), a shipped row (field_row_3, field_row_7) or a "
                                 f".csv/.geojson file (default: "
                                 f"{DEFAULT_ROW})")
    if aggregate:
        parser.add_argument("--aggregate", default=None, metavar="FILE",
                            help="the machine's parameter file (.toml, .json, .yaml; "
                                 "hemp_env.AggregateParams.load; default: the default machine)")


def task_row(env_id: str, row: str | None) -> str:
    """The row of the task: `row` (`DEFAULT_ROW` when None) on curved rows; `ValueError` for a row
    given on the straight task."""
    if env_id in (ENV_IDS[0], FIELD_ENV_ID):
        if row is not None:
            raise ValueError(f"--row {row} needs --env-id {ENV_IDS[1]}: {env_id} is "
                             + ("the straight row" if env_id == ENV_IDS[0] else "a field"))
        return DEFAULT_ROW
    return DEFAULT_ROW if row is None else row


def add_gnss_faults(parser: argparse.ArgumentParser) -> None:
    """`--gnss-faults`: the GNSS fix faults (`hemp_env.envs.common.gnss`) over the scenario."""
    parser.add_argument("--gnss-faults", action="store_true",
                        help="add GNSS fix faults to the scenario: RTK float periods, outages "
                             "(fix held or missing) and latency steps (hemp_env.envs.common.gnss)")


def add_episodes(parser: argparse.ArgumentParser, episodes: int, episode_seed: int,
                 seed_alias: bool = True) -> None:
    """`--episodes` and `--episode-seed` (episode i uses seed + i); with `seed_alias` the old
    `--seed` of the first episode is accepted with a deprecation line (commands that do not
    train)."""
    parser.add_argument("--episodes", type=int, default=episodes,
                        help="held-out episodes, per policy and evaluation (default: "
                             "%(default)s)")
    parser.add_argument("--episode-seed", type=int, default=episode_seed,
                        help="seed of the first held-out episode, episode i uses seed + i "
                             "(default: %(default)s)")
    if seed_alias:
        add_old_name(parser, "--seed", "--episode-seed", "episode_seed", type=int)


class DeprecatedAlias(argparse.Action):
    """An old flag that sets its new one's value and says so on stderr."""

    def __init__(self, option_strings: Sequence[str], dest: str, new: str,
                 **kwargs: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        print(f"warning: {option_string} is deprecated here; use {self.new}", file=sys.stderr)
        setattr(namespace, self.dest, values)


def add_old_name(parser: argparse.ArgumentParser, old: str, new: str, dest: str,
                 **kwargs: Any) -> None:
    """The old flag name `old` of `new` (its `dest`, with `new`'s `type`): still parsed, with a
    `DeprecatedAlias` line, never shown in the help."""
    parser.add_argument(old, dest=dest, action=DeprecatedAlias, new=new, help=argparse.SUPPRESS,
                        **kwargs)


def add_out(parser: argparse.ArgumentParser, default: str | None, what: str,
            aliases: Sequence[str] = ()) -> None:
    """`--out` for the output folder or file (old names `aliases` still accepted, not shown,
    with a line naming `--out`)."""
    shown = "" if default is None or "default" in what else " (default: %(default)s)"
    parser.add_argument("--out", default=default, help=what + shown)
    for alias in aliases:
        add_old_name(parser, alias, "--out", "out")


def add_progress(parser: argparse.ArgumentParser, default: bool = True,
                 aliases: Sequence[str] = ()) -> None:
    """`--progress/--no-progress` (argparse.BooleanOptionalAction)."""
    parser.add_argument("--progress", *aliases, dest="progress", default=default,
                        action=argparse.BooleanOptionalAction,
                        help="show progress (default: %(default)s)")


def add_reward(parser: argparse.ArgumentParser) -> None:
    """`--reward NAME=VALUE ...`: env reward overrides."""
    parser.add_argument("--reward", nargs="*", default=[], metavar="NAME=VALUE",
                        help="env reward overrides (fields of hemp_env.envs.common.rewards."
                             "TaskRewardParams, or RewardParams with the kernel reward), e.g. "
                             "header_scale=0.05 (default: none)")


def reward_overrides(texts: Sequence[str]) -> dict[str, float] | None:
    """`--reward NAME=VALUE` texts as a dict of floats (None when empty); `ValueError` for
    another form or an unknown name (with the closest one)."""
    values = {}
    for text in texts:
        name, sep, value = text.partition("=")
        try:
            values[name] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name:
            raise ValueError(f"reward override {text!r} must be NAME=NUMBER")
    check_names("reward field", values, sorted({f.name for form in REWARD_FORMS.values()
                                                for f in dataclasses.fields(form)}))
    return values or None

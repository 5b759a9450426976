"""The settings of a training run: `TrainArgs`, one field per `train.py` flag, and how a
resumed run takes them back.

`TrainArgs` is what every trainer reads (`agents.training.experiment`); the command line
(`agents.train`) builds its parser from the fields. The defaults are the recommended agent's
(`agents/pretrained/apg_field`: APG residual on LQI, `typical`); `RECIPES` name the shipped
agents, whose settings `recipe_args` reads back from their config.json. With `--resume` the
run's stored settings win, but for `RESUME_OVERRIDES` given anew (`resolve_args`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from agents.common import runs
from agents.common.cli import reward_overrides, task_row
from agents.common.tasks import (
    ENV_IDS,
    FIELD_ENV_ID,
    TRAINING_ENV_IDS,
    start_perturbation,
    training_params,
)
from agents.sb3.algorithms import ALGORITHM_NAMES
from hemp_env import canonical_env_id, reward_form_of
from hemp_env._names import suggestion, unknown_name
from hemp_env.envs.common.disturbances import SCENARIO_ALIASES, SCENARIOS, scenario_name
from hemp_env.envs.common.rewards import REWARD_FORMS
from hemp_env.envs.field.params import DEFAULT_PASSES, GUIDANCE_MODES

BACKENDS = ("sb3", "jax")
JAX_ALGORITHMS = ("ppo", "apg")
"""Algorithms of the jax backend: PPO (`agents.jaxrl.ppo`) and the analytic policy gradient
through the simulator (`agents.jaxrl.apg`)."""
RESUME_OVERRIDES = ("total_timesteps", "final_eval_episodes", "baselines", "evaluate_best",
                    "animate", "progress_bar", "verbose", "torch_threads", "mesh")
"""Flags that `--resume` takes from the command line; every other setting is the run's own."""
RECIPES = ("apg_field", "apg_hard", "apg_curved", "apg_whole_field", "ppo_field", "ppo_hard",
           "ppo_curved")
"""`--recipe NAME`: the shipped agents (`agents/pretrained/NAME`) whose settings a run takes."""
STUDY_RECIPES: dict[str, tuple[str, float, tuple[str, ...]]] = {
    "apg_field_stack": ("apg_field", 0.002, ("layers=[64,64]", "gru_size=0", "history=4")),
}
"""`--recipe NAME` of the study agents, not shipped: name -> (the shipped recipe they
start from, `--steering-rate-weight` (m^2 per (rad/s)^2), `--hyperparams` overrides added to
that recipe's). The 4-observation frame stack (on the former 64x64 MLP) on `typical`, at the
weight 0.002 that the front on `typical` put at LQI's steering rate (`python -m agents.front`,
docs/results.md). The agents of `typical`, `hard` and curved rows with the GRU residual
(`agents.jaxrl.recurrent`: a 64-unit trunk, 32 GRU units) and that weight are shipped
(`apg_field`, `apg_hard`, `apg_curved`)."""
NOT_RECIPE = ("run_dir", "resume", "recipe", "progress_bar", "verbose", "torch_threads")
"""Settings of a stored run that are not part of its recipe (where and how it ran)."""
DEFAULT_BASELINES = ["fixed:0", "calibrated", "lqi", "lqi_tuned", "mpc_of", "stanley_header",
                     "pure_pursuit_header"]
"""Baselines of the final comparison: the fixed angle, LQI, the strongest classical designs
(the gradient-tuned LQI, the offset-free MPC) and the header-targeting geometric
controllers."""


def _field(default: Any, help: str, **kwargs: Any) -> Any:  # noqa: A002
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default),
                                 metadata={"help": help, **kwargs})
    return dataclasses.field(default=default, metadata={"help": help, **kwargs})


@dataclasses.dataclass
class TrainArgs:
    """Arguments of a training run (each field is a `train.py` flag, `_` written `-`)."""

    recipe: str | None = _field(None, "train a shipped agent again: its settings from "
                                "agents/pretrained/NAME/config.json, or a study agent's "
                                "(agents.training.settings.STUDY_RECIPES) (flags given as well "
                                "win)", choices=(*RECIPES, *STUDY_RECIPES))
    algo: str = _field("apg", "algorithm: apg (analytic policy gradient through the simulator, "
                       "a residual on LQI: the recommended agent; jax backend), ppo, sac or td3 "
                       "(sb3 backend; ppo also on the jax backend)",
                       choices=("apg", *ALGORITHM_NAMES))
    backend: str | None = _field(None, "sb3 (stable-baselines3 + torch) or jax (compiled end "
                                 "to end with the env, agents.jaxrl) (default: jax for apg, "
                                 "sb3 for ppo, sac, td3)", choices=BACKENDS)
    seeds: str | None = _field(None, "jax backend: several seeds trained together in one "
                               "vmapped program, e.g. 0-7 or 0,3,5 (default: --seed)")
    residual_scale: float = _field(0.0, "learn a correction on top of LQI with this "
                                   "authority in command units (agents.control.lqi_residual; 0: "
                                   "the residual_scale of the hyperparameter file, or the "
                                   "policy steers alone)")
    steering_rate_weight: float | None = _field(
        None, "apg: weight of the steering-rate mean square ((rad/s)^2, the actual front-wheel "
        "angle's rate) against the header mean square (m^2) in the objective, in m^2 per "
        "(rad/s)^2; 0.01 prices 5.7 deg/s of RMS steering rate like 1 cm of header RMS "
        "(default: steering_rate_weight of the hyperparameter file, 0)")
    mesh: str = _field("auto", "jax backend: device layout SEEDSxENVS, e.g. 2x1 (auto: the "
                       "devices that divide the seed count, on the seed axis)")
    env_id: str = _field(ENV_IDS[0], "env id (also the key looked up in the hyperparameter "
                         f"file; {FIELD_ENV_ID}: a whole field, --algo apg)",
                         choices=TRAINING_ENV_IDS)
    field: str | None = _field(None, f"{FIELD_ENV_ID} only: the field to train on (a shipped "
                               "field, random:SEED or a boundary file; default: rectangle), or "
                               "several separated by commas (--algo apg: each update's batch "
                               "shared evenly among them; the first is validated and "
                               "evaluated)", metavar="FIELD")
    passes: int = _field(DEFAULT_PASSES, f"{FIELD_ENV_ID} only: passes per episode (and the "
                         "turns between), from a pass drawn per episode")
    guidance: str = _field("gnss", f"{FIELD_ENV_ID} only: what the header-error channel reads "
                           "on passes (gnss: the offset from the planned line; edge: the edge "
                           "sensor's distance to the standing crop's edge)",
                           choices=GUIDANCE_MODES)
    row: str | None = _field(None, f"{ENV_IDS[1]} only: the row to train on (a built-in name "
                             "such as random, mixed, arc:60, s_curve, a shipped row or a "
                             ".csv/.geojson file; default: random)")
    scenario: str = _field("typical", "env scenario for training and evaluation (field is read "
                           "as typical)",
                           choices=tuple(SCENARIOS))
    aggregate: str | None = _field(None, "the machine's parameter file (.toml, .json, .yaml; "
                                   "default: the default machine)", metavar="FILE")
    gnss_faults: bool = _field(False, "train and evaluate through GNSS fix faults over the "
                               "scenario: RTK float periods, outages, latency steps "
                               "(hemp_env.envs.common.gnss; the run folder's scenario part gets "
                               "_gnss)")
    observe_fix_quality: bool = _field(False, "append the fix quality (NMEA GGA code) to the "
                                       "observation")
    observe_header_integral: bool = _field(False, "append the integral of the observed header "
                                           "error (m s) to the observation: what a memory-less "
                                           "learner needs to reject a constant disturbance")
    gnss_fault_share: float = _field(1.0, "--algo apg with --gnss-faults: share of each "
                                     "batch's training episodes played with the faults (the "
                                     "rest without, the fix quality still observed); the "
                                     "validation and the final comparison keep the faults")
    seed: int = _field(0, "training seed: torch, numpy and the training envs (env i gets seed "
                       "+ i); held-out episodes have their own seeds")
    total_timesteps: int | None = _field(None, "env steps to train for (default: n_timesteps "
                                         "of the hyperparameter file); with --resume the new "
                                         "total")
    n_envs: int | None = _field(None, "parallel envs in the batched VecEnv (default: n_envs of "
                                "the hyperparameter file)")
    hyperparams_file: str | None = _field(None, "YAML file of hyperparameters keyed by env id "
                                          "(default: agents/hyperparams/ALGO.yml)")
    hyperparams: list[str] = _field([], "overrides KEY=VALUE (YAML values, dotted keys for "
                                    "nested entries), e.g. learning_rate=1e-4 "
                                    "policy_kwargs.net_arch=[128,128]", nargs="*")
    reward: list[str] = _field([], "env reward overrides (fields of "
                               "hemp_env.envs.common.rewards.TaskRewardParams, or RewardParams "
                               "with --reward-form kernels), e.g. header_scale=0.05",
                               nargs="*", metavar="NAME=VALUE")
    reward_form: str = _field("task", "env reward: task (the -v2 ids: the header's error and "
                              "the steering rate, hemp_env.envs.common.rewards) or kernels (the "
                              "-v1 ids' six kernels)", choices=tuple(REWARD_FORMS))
    episode_steps: int | None = _field(None, "episode length in control steps (default 600 = "
                                       "60 s)")
    initial_perturbation: float = _field(1.0, "scale of the scenario's initial perturbation "
                                         "(lateral offset, headings, speed stds) in training; "
                                         "below 1 the episodes start nearer the settled "
                                         "motion a field pass starts in; evaluations keep "
                                         "the scenario's")
    run_dir: str | None = _field(None, "run folder (default: runs/ALGO_SCENARIO_seedSEED)",
                                 flag="--out", aliases=("--run-dir",))
    resume: str | None = _field(None, "continue the run in this folder from its latest "
                                "checkpoint with its own settings; --total-timesteps (a new "
                                "total), the final-evaluation flags, --progress, --verbose "
                                "and --torch-threads may be given anew")
    eval_freq: int = _field(96_000, "env steps between periodic evaluations (0: none)")
    eval_episodes: int = _field(32, "held-out episodes per periodic evaluation")
    checkpoint_freq: int = _field(250_000, "env steps between checkpoints (0: none)")
    final_eval_episodes: int = _field(50, "held-out episodes of the final comparison (0: skip "
                                      "it)")
    baselines: list[str] = _field(DEFAULT_BASELINES, "baselines of the final comparison "
                                  "(policy specs of agents.evaluate)", nargs="*")
    evaluate_best: bool = _field(True, "also evaluate the best model of the periodic "
                                 "evaluation (row ALGO_best) in the final comparison")
    animate: bool = _field(False, "render GIFs of one episode of the agent and of the "
                           "calibrated fixed angle in the final report")
    progress_bar: bool = _field(True, "show progress (SB3's bar, the final comparison's)",
                                flag="--progress", aliases=("--progress-bar",))
    torch_threads: int = _field(1, "torch CPU threads")
    device: str = _field("cpu", "torch device")
    verbose: int = _field(0, "SB3 verbosity (0, 1, 2)")

    @property
    def resolved_backend(self) -> str:
        """`backend`, or when unset the algorithm's: jax for apg, sb3 otherwise."""
        return self.backend or ("jax" if self.algo == "apg" else "sb3")

    def __post_init__(self) -> None:
        # a former scenario name (a shipped agent's config.json, a run folder's) is today's
        self.scenario = SCENARIO_ALIASES.get(self.scenario, self.scenario)

    def validate(self) -> None:
        """`ValueError` naming the first invalid argument."""
        backend = self.resolved_backend
        if backend not in BACKENDS:
            raise unknown_name("backend", backend, BACKENDS)
        if backend == "sb3" and (self.seeds is not None or self.mesh != "auto"):
            raise ValueError("--seeds and --mesh need --backend jax")
        if self.steering_rate_weight is not None and (
                self.algo != "apg" or not self.steering_rate_weight >= 0):
            raise ValueError(f"--steering-rate-weight needs --algo apg and a value >= 0, got "
                             f"{self.steering_rate_weight} with --algo {self.algo}")
        if not 0.0 <= self.residual_scale <= 2.0:
            raise ValueError(f"--residual-scale must lie in [0, 2], got {self.residual_scale}")
        valid = ALGORITHM_NAMES if backend == "sb3" else JAX_ALGORITHMS
        if self.algo not in valid:
            raise ValueError(f"unknown algorithm {self.algo!r}{suggestion(self.algo, valid)} "
                             f"for the {backend} backend; valid: {list(valid)}")
        self.env_id = canonical_env_id(self.env_id)
        if self.env_id not in TRAINING_ENV_IDS:
            raise unknown_name("env id", self.env_id, TRAINING_ENV_IDS)
        if self.env_id == FIELD_ENV_ID and self.algo != "apg":
            raise ValueError(f"{FIELD_ENV_ID} trains with --algo apg, got --algo {self.algo}")
        if self.field is not None and self.env_id != FIELD_ENV_ID:
            raise ValueError(f"--field {self.field} needs --env-id {FIELD_ENV_ID}")
        if len(field_names(self)) > 1 and self.algo != "apg":
            raise ValueError(f"several fields ({self.field}) train with --algo apg only")
        if self.passes < 1:
            raise ValueError(f"--passes must be >= 1, got {self.passes}")
        if self.guidance != "gnss" and self.env_id != FIELD_ENV_ID:
            raise ValueError(f"--guidance {self.guidance} needs --env-id {FIELD_ENV_ID}")
        self.scenario = scenario_name(self.scenario)
        task_row(self.env_id, self.row)
        reward_overrides(self.reward)
        for name in ("total_timesteps", "n_envs", "episode_steps"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {value}")
        for name in ("eval_freq", "checkpoint_freq", "final_eval_episodes"):
            if getattr(self, name) < 0:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 0")
        if self.eval_episodes < 1 or self.torch_threads < 1:
            raise ValueError("--eval-episodes and --torch-threads must be >= 1")
        if not 0.0 < self.gnss_fault_share <= 1.0 or (self.gnss_fault_share != 1.0 and not (
                self.gnss_faults and self.algo == "apg")):
            raise ValueError(f"--gnss-fault-share must lie in (0, 1] and needs --gnss-faults and "
                             f"--algo apg below 1, got {self.gnss_fault_share}")
        if not 0.0 <= self.initial_perturbation <= 1.0:
            raise ValueError(f"--initial-perturbation must lie in [0, 1], got "
                             f"{self.initial_perturbation}")


def stored_args(config: dict[str, Any]) -> dict[str, Any]:
    """The `TrainArgs` fields of a run's config.json, in today's form: a run stored before a
    setting existed gets the value it ran with (sb3 backend, no row on the straight task,
    PPO's periodic evaluation and its full baseline set), a former env id the current one."""
    stored = dict(config["args"])
    stored.setdefault("backend", config.get("backend", "sb3"))
    # a run stored before the task reward trained on its id's kernel reward
    stored.setdefault("reward_form", reward_form_of(stored.get("env_id", ENV_IDS[0])))
    stored["env_id"] = canonical_env_id(stored.get("env_id", ENV_IDS[0]))  # a former id
    if stored["env_id"] == ENV_IDS[0] and stored.get("row") == "random":
        stored["row"] = None  # stored before --row became an error on the straight task
    names = {f.name for f in dataclasses.fields(TrainArgs)}
    return {k: v for k, v in stored.items() if k in names}


def recipe_args(name: str) -> dict[str, Any]:
    """The settings (`TrainArgs` fields) of the shipped agent `name` (`RECIPES`), with its
    own hyperparameter file, or of a study agent (`STUDY_RECIPES`): its base recipe's with its
    weight and overrides."""
    from agents.evaluation.policies import PRETRAINED_DIR

    if name in STUDY_RECIPES:
        base, weight, overrides = STUDY_RECIPES[name]
        settings = recipe_args(base)
        settings.update(recipe=name, steering_rate_weight=weight,
                        hyperparams=[*settings.get("hyperparams", []), *overrides])
        return settings
    if name not in RECIPES:
        raise unknown_name("recipe", name, (*RECIPES, *STUDY_RECIPES))
    folder = PRETRAINED_DIR / name
    settings = {k: v for k, v in stored_args(runs.read_config(folder)).items()
                if k not in NOT_RECIPE}
    settings["reward_form"] = "task"  # a recipe trains on the task's current version
    settings["hyperparams_file"] = str(folder / runs.HYPERPARAMS)
    return settings


def resolve_args(args: TrainArgs) -> TrainArgs:
    """`args`, or with `--resume` the run's stored arguments, with the `RESUME_OVERRIDES`
    flags that `args` sets to other than their defaults."""
    if not args.resume:
        return args
    run_dir = Path(args.resume)
    resumed = type(args)(**stored_args(runs.read_config(run_dir)))
    resumed.resume = resumed.run_dir = str(run_dir)
    defaults = type(args)()
    for name in RESUME_OVERRIDES:
        if getattr(args, name) != getattr(defaults, name):
            setattr(resumed, name, getattr(args, name))
    return resumed


def field_names(args: TrainArgs) -> list[str | None]:
    """The fields a run trains on: `--field` split at its commas ([None]: the default)."""
    if args.field is None:
        return [None]
    names = [name.strip() for name in args.field.split(",")]
    if not all(names):
        raise ValueError(f"--field {args.field!r} holds an empty field name")
    return names


def make_params(args: TrainArgs) -> Any:
    """The env params of the run's env id, scenario, row (random rows: the training pool) or
    field (the first of `field_names`) and passes, machine, reward overrides, episode length
    and initial perturbation."""
    options: dict[str, Any] = {"reward": reward_overrides(list(args.reward)),
                               "reward_form": args.reward_form,
                               "gnss_faults": args.gnss_faults,
                               "observe_fix_quality": args.observe_fix_quality,
                               "observe_header_integral": args.observe_header_integral}
    if args.episode_steps is not None:
        options["max_steps"] = args.episode_steps
    if args.initial_perturbation != 1.0:
        options["disturbance"] = start_perturbation(args.scenario, args.initial_perturbation)
    if args.env_id == FIELD_ENV_ID:
        options.update(field=field_names(args)[0], passes=args.passes, guidance=args.guidance)
    return training_params(args.env_id, args.scenario, task_row(args.env_id, args.row),
                           aggregate=args.aggregate, **options)

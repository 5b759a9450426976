"""Run folders: the files a training run writes, their names, and reading them back.

A run folder of either backend holds:

- `config.json`: algorithm, backend, env id and version, observation layout, seed(s), the
  resolved hyperparameters, the training arguments, package versions, status, step count,
  wall time, compile time (JAX) and peak memory;
- `env_params.json`: the full `EnvParams` of training (aggregate, disturbances, reward,
  actuator, timing; on curved rows the row that rebuilds them);
- `hyperparams.yml`: the resolved hyperparameters, in the hyperparameter-file format;
- the final model and the best model of the periodic evaluation on held-out seeds: SB3
  `model.zip`, `best_model.zip` with `vecnormalize.pkl`, `best_vecnormalize.pkl` (and
  `replay_buffer.pkl` for SAC/TD3, `agents.sb3.checkpoints`); JAX `model.npz`,
  `best_model.npz` (`agents.jaxrl.policy`);
- `checkpoints/`: periodic checkpoints of the whole training state;
- `evaluations.npz`: the periodic evaluation log; APG's `progress.csv`;
- `tb/`: TensorBoard logs;
- `report/`: the final evaluation against the baselines (`agents.evaluation`).

Loading a trained policy from a folder is `agents.evaluation.policies.load_trained_policy`.
"""

from __future__ import annotations

import json
import platform
import warnings
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

import hemp_env
from hemp_env import canonical_env_id
from hemp_env.envs.common.env_params import EnvParams, make_env_params
from hemp_env.envs.common.observation import FIX_QUALITY_NAME, HEADER_INTEGRAL_NAME, OBS_NAMES
from hemp_env.envs.common.rewards import form_of
from hemp_env.envs.curved.params import RowEnvParams
from hemp_env.envs.field.params import FieldEnvParams

FIELD_OBSERVATIONS = ("phase", "phase_distance")
"""What the field task's observation adds after the curved row's (`hemp_env.envs.field.core`):
the phase (0 pass, 1 headland) and the distance to the next phase change (m)."""
CONFIG = "config.json"
ENV_PARAMS = "env_params.json"
HYPERPARAMS = "hyperparams.yml"
MODEL = "model.zip"
VECNORMALIZE = "vecnormalize.pkl"
BEST_MODEL = "best_model.zip"
JAX_MODEL = "model.npz"
JAX_BEST_MODEL = "best_model.npz"
CHECKPOINTS = "checkpoints"
REPORT = "report"
ENV_FIELDS = ("steering_rate_limit", "steering_time_constant", "corridor_half_width",
              "jackknife_angle", "initial_speed")

PACKAGES = ("hemp_env", "jax", "jaxlib", "numpy", "scipy", "gymnasium", "stable_baselines3",
            "torch", "tensorboard")


PROJECT_ROOT = Path(__file__).resolve().parents[2]
"""The checkout's top folder: paths inside it are recorded relative to it (`portable_path`)."""


def portable_path(path: str | Path | None) -> str | None:
    """`path` as a run records it: relative to `PROJECT_ROOT` when it lies inside it (a shipped
    hyperparameter file), so that a config names no machine's folders; else as given."""
    if path is None:
        return None
    try:
        return Path(path).resolve().relative_to(PROJECT_ROOT).as_posix()
    except ValueError:
        return str(path)


def default_run_dir(algo: str, backend: str, scenario: str, seeds: list[int]) -> Path:
    """`runs/ALGO_SCENARIO_seedS` (SB3) or `runs/ALGO_jax_SCENARIO_seedS`, with
    `seedsFIRST-LAST` for several seeds trained together."""
    tag = f"seed{seeds[0]}" if len(seeds) == 1 else f"seeds{seeds[0]}-{seeds[-1]}"
    middle = "_jax" if backend == "jax" else ""
    return Path("runs") / f"{algo}{middle}_{scenario}_{tag}"


def package_versions() -> dict[str, str]:
    """Versions of Python and the packages a run depends on."""
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def observation_layout(params: EnvParams | RowEnvParams) -> list[str]:
    """Names of the observation components, in order (curved rows: the row-frame layout, the
    header's arc length `row_s` with `include_x1`, then the curvature preview; last `fix_quality`
    with `observe_fix_quality`)."""
    env = params.env if isinstance(params, RowEnvParams) else params
    flag = ([HEADER_INTEGRAL_NAME] if getattr(env, "observe_header_integral", False) else []) + (
        [FIX_QUALITY_NAME] if env.observe_fix_quality else [])
    if isinstance(params, RowEnvParams):
        names = [*OBS_NAMES, "row_s"] if params.env.include_x1 else list(OBS_NAMES)
        names += [f"curvature_{d:g}m" for d in params.preview] + flag
        return names + list(FIELD_OBSERVATIONS) if isinstance(params, FieldEnvParams) else names
    return ([*OBS_NAMES, "x1"] if params.include_x1 else list(OBS_NAMES)) + flag


def env_identity(params: EnvParams | RowEnvParams) -> dict[str, Any]:
    """What a trained model is tied to: env id (the version of the task whose reward the params
    have), package version and observation layout."""
    env_id = (hemp_env.FIELD_ENV_ID if isinstance(params, FieldEnvParams)
              else hemp_env.ROW_ENV_ID if isinstance(params, RowEnvParams) else hemp_env.ENV_ID)
    env = params.env if isinstance(params, RowEnvParams) else params
    if form_of(env.reward) == "kernels":
        env_id = {v: k for k, v in hemp_env.FORMER_VERSIONS.items()}[env_id]
    return {"env_id": env_id, "hemp_env_version": hemp_env.__version__,
            "observation": observation_layout(params)}


def _plain(value: Any) -> Any:
    array = np.asarray(value)
    if np.issubdtype(array.dtype, np.integer):
        return array.tolist()
    return array.astype(np.float64).tolist()


def env_params_to_dict(params: EnvParams | RowEnvParams) -> dict[str, Any]:
    """Every field of concrete, unbatched `EnvParams` as plain JSON-able values (SI units); curved
    rows' `RowEnvParams` add `row` (the row, pool seed and pool size that rebuild the rows), the
    field task's `FieldEnvParams` `field` (the field's name or file and the episode options that
    rebuild it with the plan's default headland)."""
    import dataclasses

    if isinstance(params, FieldEnvParams):
        if not params.source:
            raise ValueError("a field given as an array or a Field cannot be stored in a run "
                             "folder: pass a field name, random:SEED or a boundary file")
        f = params.field
        return {**env_params_to_dict(params.env),
                "field": {"field": params.source[0], "passes": f.passes or None,
                          "start_pass": None if f.start_pass < 0 else f.start_pass,
                          "headland_speed_ratio": f.headland_speed_ratio,
                          "speed_ramp": f.speed_ramp, "lift_header": f.lift_header,
                          "preview": list(params.preview)}}
    if isinstance(params, RowEnvParams):
        if not params.source:
            raise ValueError("rows given as arrays cannot be stored in a run folder: pass a "
                             "row name or a .csv/.geojson file")
        row, row_seed, pool_size = params.source
        return {**env_params_to_dict(params.env),
                "row": {"row": row, "row_seed": row_seed, "pool_size": pool_size,
                        "preview": list(params.preview)}}
    def fields(obj: Any) -> dict[str, Any]:
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}

    return {
        "aggregate": params.aggregate.to_dict(),
        "disturbance": fields(params.disturbance),
        "reward": fields(params.reward), "reward_form": form_of(params.reward),
        "max_steps": int(np.asarray(params.max_steps)),
        **{name: float(np.asarray(getattr(params, name))) for name in ENV_FIELDS},
        "ctrl_dt": params.ctrl_dt, "sim_dt": params.sim_dt, "include_x1": params.include_x1,
        "integrator": getattr(params, "integrator", "rk4"),
        "gnss": fields(params.gnss), "observe_fix_quality": params.observe_fix_quality,
        "observe_header_integral": params.observe_header_integral,
    }


def env_params_from_dict(values: dict[str, Any]) -> EnvParams | RowEnvParams:
    """Inverse of `env_params_to_dict` (a `ValueError` names missing or invalid entries)."""
    if "field" in values:
        from hemp_env.envs.field.params import make_field_env_params

        field = dict(values["field"])
        env = env_params_from_dict({k: v for k, v in values.items() if k != "field"})
        return make_field_env_params(field.pop("field"), env_params=env, auto_length=False,
                                     **{**field, "preview": tuple(field["preview"])})
    if "row" in values:
        from hemp_env.envs.curved.params import make_row_env_params

        row = values["row"]
        env = env_params_from_dict({k: v for k, v in values.items() if k != "row"})
        return make_row_env_params(row["row"], env_params=env, row_seed=row["row_seed"],
                                   pool_size=row["pool_size"], preview=tuple(row["preview"]))
    required = ("aggregate", "disturbance", "reward", "max_steps", *ENV_FIELDS, "ctrl_dt",
                "sim_dt", "include_x1")
    missing = [k for k in required if k not in values]
    if missing:
        raise ValueError(f"env params are missing {missing}")
    extra = {"integrator": values["integrator"]} if "integrator" in values else {}
    # runs stored before the GNSS faults existed had none
    extra["gnss_faults"] = values.get("gnss", False)
    extra["observe_fix_quality"] = bool(values.get("observe_fix_quality", False))
    extra["observe_header_integral"] = bool(values.get("observe_header_integral", False))
    # runs stored before the task reward had the kernel reward and no reward_form
    extra["reward_form"] = values.get("reward_form", "kernels")
    return make_env_params("typical", disturbance=values["disturbance"], reward=values["reward"],
                           aggregate=values["aggregate"], max_steps=int(values["max_steps"]),
                           ctrl_dt=float(values["ctrl_dt"]), sim_dt=float(values["sim_dt"]),
                           include_x1=bool(values["include_x1"]),
                           **extra, **{k: values[k] for k in ENV_FIELDS})


def write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n")


def read_config(run_dir: str | Path) -> dict[str, Any]:
    """The run's `config.json`; `FileNotFoundError` / `ValueError` with the path otherwise."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run folder {str(run_dir)!r} does not exist")
    path = run_dir / CONFIG
    if not path.is_file():
        raise FileNotFoundError(f"{str(path)!r} not found: {str(run_dir)!r} is not a run folder "
                                f"written by train.py")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{str(path)!r} is not valid JSON: {err}") from err


def check_identity(stored: dict[str, Any], params: EnvParams, source: str) -> None:
    """`ValueError` if a model trained for `stored` cannot run on an env with `params`."""
    current = env_identity(params)
    trained_on = canonical_env_id(stored.get("env_id", ""))
    if trained_on != canonical_env_id(current["env_id"]):
        raise ValueError(f"{source} was trained on {trained_on!r}, not "
                         f"{canonical_env_id(current['env_id'])!r}: a different task")
    if list(stored.get("observation", [])) != current["observation"]:
        raise ValueError(f"{source} expects the observation layout {stored.get('observation')} "
                         f"but the env gives {current['observation']}")
    if stored.get("hemp_env_version") != current["hemp_env_version"]:
        warnings.warn(f"{source} was trained with hemp_env {stored.get('hemp_env_version')}, "
                      f"this is {current['hemp_env_version']}", stacklevel=3)


def run_folder_of(path: Path) -> Path:
    """The run folder of a run folder or of a model file inside one (its nearest ancestor
    with a config.json); `FileNotFoundError` naming `path` when it does not exist or lies in
    no run folder."""
    if not path.exists():
        raise FileNotFoundError(f"{str(path)!r} does not exist")
    if path.is_dir():
        return path
    folder = path.parent
    while folder != folder.parent and not (folder / CONFIG).is_file():
        folder = folder.parent
    if not (folder / CONFIG).is_file():
        raise FileNotFoundError(f"{str(path)!r} lies in no run folder (no {CONFIG} beside it or "
                                f"above it)")
    return folder


def load_env_params(run_dir: str | Path) -> EnvParams:
    """The training `EnvParams` stored in a run folder."""
    path = Path(run_dir) / ENV_PARAMS
    if not path.is_file():
        raise FileNotFoundError(f"{str(path)!r} not found")
    return env_params_from_dict(json.loads(path.read_text()))

"""The stable-baselines3 trainer of the experiment skeleton (`python train.py --algo ppo|sac|td3`).

`SB3Experiment` builds the JAX-batched SB3 VecEnvs (`hemp_env.wrappers.sb3_vec`) in
`VecMonitor` and `VecNormalize`, creates or reloads the model, trains it with checkpoints and
the periodic held-out evaluation (`agents.sb3.callbacks`) and saves it
(`agents.sb3.checkpoints`); the skeleton (`agents.training.experiment`) does the rest.
stable_baselines3 and torch are imported where first needed, so that argument errors and
`--help` stay fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from agents.common import runs
from agents.common.episodes import VALIDATION_SEED
from agents.common.watchdog import on_stall
from agents.sb3.algorithms import (
    algorithm_class,
    algorithm_kwargs,
    check_updates,
    normalize_kwargs,
    rollout_steps,
    zero_last_layer,
)
from agents.sb3.checkpoints import (
    latest_checkpoint,
    normalizer_path,
    replay_buffer_path,
    save_checkpoint,
    save_final,
)
from agents.training.experiment import Experiment, StopRequest, peak_memory_mb
from hemp_env.envs.common.env_params import EnvParams


def residual_kind(params: EnvParams, residual_scale: float) -> Any:
    """The jitted residual-on-LQI core of that authority (`agents.control.lqi_residual`) for
    `make_vec_env`, or None (the plain task) when `residual_scale` is 0; built once per run,
    so the training and the evaluation VecEnvs share its compiled functions."""
    if not residual_scale:
        return None
    from agents.control.lqi_residual import jitted_core, residual_core

    return jitted_core(residual_core(params, residual_scale))


def make_vec_env(params: EnvParams, n_envs: int, seed: int, normalize: dict[str, Any] | None,
                 training: bool = True, kind: Any = None) -> Any:
    """The batched SB3 VecEnv of `n_envs` envs (env i seeded `seed` + i), monitored, and
    normalised with the VecNormalize keywords `normalize` unless None (statistics frozen and
    rewards raw when not `training`); `kind`: the task's core functions (`residual_kind`;
    None: the env's own)."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from hemp_env.wrappers.sb3_vec import HempHarvesterSB3VecEnv

    venv: Any = VecMonitor(HempHarvesterSB3VecEnv(num_envs=n_envs, env_params=params,
                                                  max_episode_steps=None, seed=seed,
                                                  kind=kind))
    if normalize is not None:
        venv = VecNormalize(venv, training=training, **normalize)
        if not training:
            venv.norm_reward = False
    return venv


class SB3Experiment(Experiment):
    """An SB3 run: PPO, SAC or TD3 with the hyperparameters of `agents/hyperparams/ALGO.yml`."""

    backend = "sb3"

    def setup(self) -> None:
        self.n_envs = int(self.args.n_envs or self.hyperparams.get("n_envs", 16))
        if self.args.residual_scale:
            self.hyperparams["residual_scale"] = self.args.residual_scale
        self.residual_scale = float(self.hyperparams.get("residual_scale", 0.0))
        if not 0.0 <= self.residual_scale <= 2.0:
            raise ValueError(f"residual_scale must lie in [0, 2] command units, got "
                             f"{self.residual_scale}")
        self.kind = residual_kind(self.params, self.residual_scale)
        self.algo_kwargs = algorithm_kwargs(self.args.algo, self.hyperparams)
        check_updates(self.args.algo, self.total_timesteps, self.algo_kwargs)
        steps = rollout_steps(self.args.algo, self.total_timesteps, self.n_envs,
                              self.algo_kwargs)
        if steps != self.total_timesteps:
            print(f"{self.args.algo} takes {steps} env steps for --total-timesteps "
                  f"{self.total_timesteps}: whole rollouts of "
                  + (f"n_steps {self.algo_kwargs.get('n_steps', 2048)} x " if
                     self.args.algo == "ppo" else "")
                  + f"{self.n_envs} envs", flush=True)
        self.normalize = normalize_kwargs(self.hyperparams,
                                          float(self.algo_kwargs.get("gamma", 0.99)))

    def find_checkpoint(self) -> tuple[Path, int] | None:
        return latest_checkpoint(self.run_dir)

    def settings(self) -> dict[str, Any]:
        hyperparams = {**self.hyperparams, "n_timesteps": self.total_timesteps,
                       "n_envs": self.n_envs}
        return {**super().settings(), "n_envs": self.n_envs, "hyperparams": hyperparams,
                "normalize": self.normalize is not None,
                "residual": ({"base": "lqi", "scale": self.residual_scale}
                             if self.residual_scale else None)}

    # -------------------------------------------------------------- envs and model
    def train_env(self) -> Any:
        """The training VecEnv: `n_envs` envs seeded `seed` + i."""
        return make_vec_env(self.params, self.n_envs, self.args.seed, self.normalize,
                            kind=self.kind)

    def eval_env(self) -> Any:
        """The periodic-evaluation VecEnv: one env per episode, seeded `VALIDATION_SEED` + i."""
        return make_vec_env(self.params, self.args.eval_episodes, VALIDATION_SEED,
                            self.normalize, training=False, kind=self.kind)

    def create_model(self, venv: Any) -> Any:
        """A new model on `venv`; writes the run folder's settings files."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        model = algorithm_class(self.args.algo)(
            self.hyperparams.get("policy", "MlpPolicy"), venv, seed=self.args.seed,
            device=self.args.device, verbose=self.args.verbose,
            tensorboard_log=str(self.run_dir / "tb"), **self.algo_kwargs)
        if self.residual_scale:
            zero_last_layer(model)  # the residual starts as LQI, as APG's does
        self.write_settings()
        return model

    def load_model(self, venv: Any) -> Any:
        """The run's newest checkpoint or final model on `venv`, with its VecNormalize
        statistics and replay buffer."""
        from stable_baselines3.common.vec_env import VecNormalize

        model_path, _ = self.checkpoint
        if self.normalize is not None:
            venv = VecNormalize.load(str(normalizer_path(model_path)), venv.venv)
            venv.training = True
        model = algorithm_class(self.args.algo).load(
            str(model_path), env=venv, device=self.args.device,
            tensorboard_log=str(self.run_dir / "tb"))
        replay = replay_buffer_path(model_path)
        if hasattr(model, "replay_buffer") and replay.is_file():
            model.load_replay_buffer(str(replay))
        print(f"resuming {self.run_dir} from {model_path.name} at {model.num_timesteps} steps",
              flush=True)
        return model

    # -------------------------------------------------------------- training
    def callbacks(self) -> Any:
        """Checkpoints every `checkpoint_freq` and held-out evaluations every `eval_freq` env
        steps (0: none)."""
        from stable_baselines3.common.callbacks import CallbackList

        from agents.sb3.callbacks import checkpoint_callback, held_out_eval_callback

        args, callbacks = self.args, []
        if args.checkpoint_freq > 0:
            callbacks.append(checkpoint_callback(self.run_dir, args.checkpoint_freq, self.n_envs,
                                                 replay_buffer=args.algo != "ppo",
                                                 vecnormalize=self.normalize is not None))
        if args.eval_freq > 0:
            callbacks.append(held_out_eval_callback(self.eval_env(), self.run_dir,
                                                    args.eval_freq, self.n_envs,
                                                    args.eval_episodes))
        return CallbackList(callbacks)

    def train(self) -> str:
        """Train to `total_timesteps` ("complete", the final model saved) or until Ctrl-C,
        which saves a checkpoint ("interrupted")."""
        from stable_baselines3.common.callbacks import CallbackList
        from stable_baselines3.common.utils import set_random_seed

        from agents.sb3.callbacks import StopOnRequest
        from agents.sb3.policy import limit_threads

        limit_threads(self.args.torch_threads)
        set_random_seed(self.args.seed)
        venv = self.train_env()
        model = self.load_model(venv) if self.resuming else self.create_model(venv)
        self.config["total_timesteps"] = self.total_timesteps
        self.config["args"]["total_timesteps"] = self.total_timesteps
        remaining = max(self.total_timesteps - model.num_timesteps, 0)
        status = "complete"
        stop = StopRequest()  # Ctrl-C ends learn at the next step, a second one at once
        on_stall(lambda: save_checkpoint(model, self.run_dir))
        try:
            if remaining > 0:
                model.learn(remaining, callback=CallbackList([self.callbacks(),
                                                              StopOnRequest(stop)]),
                            progress_bar=self.args.progress_bar,
                            reset_num_timesteps=not self.resuming, tb_log_name=self.args.algo)
        except KeyboardInterrupt:
            status = "interrupted"
        finally:
            stop.release()
            on_stall(None)
        if stop.requested or status == "interrupted":
            status = "interrupted"
            self.interrupted(model.num_timesteps, save_checkpoint(model, self.run_dir))
        if status == "complete":
            save_final(model, self.run_dir)
        self.config["num_timesteps"] = int(model.num_timesteps)
        return status

    # -------------------------------------------------------------- final comparison
    def trained_policies(self) -> dict[str, Any]:
        """The final model and, with `evaluate_best`, the best one of the periodic
        evaluation."""
        args, run_dir = self.args, self.run_dir
        policies = {args.algo: self.load_policy(run_dir)}
        if args.evaluate_best and (run_dir / runs.BEST_MODEL).is_file():
            policies[f"{args.algo}_best"] = self.load_policy(run_dir / runs.BEST_MODEL)
        return policies

    def report_notes(self) -> list[str]:
        args, run_dir = self.args, self.run_dir
        return [f"Model `{args.algo}`: `{run_dir / runs.MODEL}` ({self.config['num_timesteps']} "
                f"env steps, seed {args.seed}, training "
                f"{self.config['train_wall_time_s'] / 60:.1f} min); `{args.algo}_best`: "
                f"`{run_dir / runs.BEST_MODEL}`, the best of the periodic evaluations on "
                f"{args.eval_episodes} episodes of other held-out seeds.",
                f"Peak memory of the training process so far: {peak_memory_mb():.0f} MB."]

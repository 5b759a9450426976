"""What the no-hang protection costs: XLA:CPU with its multi-threaded Eigen pool switched off
(hemp_env's default, `hemp_env._jax_setup`) against it on (`HEMP_ENV_MULTI_THREAD_EIGEN=1`).

Each round runs, in fresh processes and in turn for the two settings: the batched core
(`autoreset_step`, jitted) at 1024 envs (env-steps/s), a single env through `gymnasium.make`
(steps/s), and a short training (`train.py --backend jax --algo ppo`, 32 envs x 64 steps x 8
updates; its recorded training wall time, compile included). Printed: medians per setting and
the median of the per-round ratios protected / unprotected (the figure to quote on a shared
machine; > 1 is faster for throughput, < 1 for time).

    python benchmarks/eigen_pool_cost.py              # 3 rounds
    python benchmarks/eigen_pool_cost.py --rounds 5
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
THROUGHPUT = """
import sys, time
sys.path.insert(0, "benchmarks")
import hemp_env
from env_speed import core_runner, gym_runner

def rate(runner):
    run, count = runner
    start = time.perf_counter()
    run()
    return count / (time.perf_counter() - start)

(core, _compile_s) = core_runner(1024, 200)
print(rate(core), rate(gym_runner(hemp_env.ENV_ID, 3000)))
"""


def _environment(protected: bool) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS",)}
    env["HEMP_ENV_MULTI_THREAD_EIGEN"] = "0" if protected else "1"
    return env


def throughput(protected: bool) -> tuple[float, float]:
    """(core env-steps/s at 1024 envs, single-env steps/s) in a fresh process."""
    result = subprocess.run([sys.executable, "-c", THROUGHPUT], cwd=ROOT, check=True,
                            capture_output=True, text=True, env=_environment(protected))
    core, single = result.stdout.split()[-2:]
    return float(core), float(single)


def training_seconds(protected: bool) -> float:
    """Training wall time (s, compile included) of a short JAX PPO run in a fresh process."""
    with tempfile.TemporaryDirectory() as folder:
        run = Path(folder) / "run"
        subprocess.run([sys.executable, "train.py", "--backend", "jax", "--algo", "ppo",
                        "--n-envs", "32", "--hyperparams", "n_steps=64", "batch_size=512",
                        "n_epochs=2", "--total-timesteps", str(32 * 64 * 8), "--eval-freq", "0",
                        "--final-eval-episodes", "0", "--no-progress-bar", "--out", str(run)],
                       cwd=ROOT, check=True, capture_output=True, env=_environment(protected))
        return float(json.loads((run / "config.json").read_text())["train_wall_time_s"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    figures: dict[str, dict[bool, list[float]]] = {
        name: {True: [], False: []} for name in ("core", "single", "train")}
    ratios: dict[str, list[float]] = {name: [] for name in figures}
    for _ in range(args.rounds):
        here = {}
        for protected in (True, False):
            core, single = throughput(protected)
            here[protected] = {"core": core, "single": single,
                               "train": training_seconds(protected)}
            for name, value in here[protected].items():
                figures[name][protected].append(value)
        for name in figures:
            ratios[name].append(here[True][name] / here[False][name])
    print(f"# Eigen pool off (protected, the default) vs on; medians of {args.rounds} rounds, "
          f"{os.cpu_count()} CPUs\n")
    print("| figure | protected | unprotected | ratio protected / unprotected |")
    print("|---|---|---|---|")
    labels = {"core": "core at 1024 envs (env-steps/s)", "single": "single env (steps/s)",
              "train": "JAX PPO training, 16 k steps (s)"}
    for name, label in labels.items():
        print(f"| {label} | {statistics.median(figures[name][True]):.4g} | "
              f"{statistics.median(figures[name][False]):.4g} | "
              f"{statistics.median(ratios[name]):.3f} |")


if __name__ == "__main__":
    main()

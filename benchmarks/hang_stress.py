"""Stress measure of the no-hang protection: many fresh processes of the training path, each
watched, counted as finished, ended by the watchdog (a wedge) or killed at the timeout.

Each process is `train.py --backend jax --algo ppo` on a tiny run (4 envs x 64 steps, 2
updates, a 2-episode final comparison: the vmapped rollout, the update and the evaluation's
first jitted calls, where the reported wedge happened) with the persistent compilation cache
off, so that every process compiles afresh. `--unprotected` runs them with XLA's multi-threaded
Eigen pool on (`HEMP_ENV_MULTI_THREAD_EIGEN=1`) for comparison.

    python benchmarks/hang_stress.py --processes 20
    python benchmarks/hang_stress.py --processes 20 --unprotected
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from agents.common.watchdog import WEDGED_EXIT_CODE

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--backend", "jax", "--algo", "ppo", "--n-envs", "4", "--hyperparams", "n_steps=64",
        "batch_size=128", "n_epochs=1", "--total-timesteps", "512", "--episode-steps", "60",
        "--eval-freq", "0", "--final-eval-episodes", "2", "--baselines", "lqi",
        "--no-progress-bar", "--no-animate"]


def one_process(protected: bool, watchdog_s: float, timeout_s: float) -> tuple[str, float]:
    """('finished' | 'wedged' | 'killed' | 'failed', wall seconds) of one fresh process."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("JAX_COMPILATION_CACHE", "XLA_FLAGS"))}
    env.update(HEMP_ENV_MULTI_THREAD_EIGEN="0" if protected else "1",
               HEMP_ENV_WATCHDOG_S=str(watchdog_s), JAX_ENABLE_COMPILATION_CACHE="false")
    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        try:
            result = subprocess.run([sys.executable, "train.py", *TINY, "--out",
                                     str(Path(folder) / "run")], cwd=ROOT, env=env,
                                    capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return "killed", time.perf_counter() - started
        wall = time.perf_counter() - started
    if result.returncode == 0:
        return "finished", wall
    if result.returncode == WEDGED_EXIT_CODE:
        return "wedged", wall
    print(result.stderr[-2000:], file=sys.stderr)
    return "failed", wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--processes", type=int, default=20)
    parser.add_argument("--unprotected", action="store_true",
                        help="XLA's multi-threaded Eigen pool on (the protection off)")
    parser.add_argument("--watchdog-s", type=float, default=120.0,
                        help="each process's watchdog (HEMP_ENV_WATCHDOG_S)")
    parser.add_argument("--timeout-s", type=float, default=600.0,
                        help="each process is killed after this")
    args = parser.parse_args()
    outcomes: dict[str, int] = {"finished": 0, "wedged": 0, "killed": 0, "failed": 0}
    walls = []
    started = time.perf_counter()
    for i in range(args.processes):
        outcome, wall = one_process(not args.unprotected, args.watchdog_s, args.timeout_s)
        outcomes[outcome] += 1
        walls.append(wall)
        print(f"process {i + 1}/{args.processes}: {outcome} in {wall:.1f} s", flush=True)
    setting = "unprotected (Eigen pool on)" if args.unprotected else "protected (Eigen pool off)"
    print(f"\n{setting}: {args.processes} fresh processes in {time.perf_counter() - started:.0f} s "
          f"(median {statistics.median(walls):.1f} s each): " + ", ".join(
              f"{k} {v}" for k, v in outcomes.items()))


if __name__ == "__main__":
    main()

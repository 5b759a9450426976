"""Training speed: SB3 PPO against the end-to-end compiled JAX PPO, same hyperparameters and
env steps, in one run; and one JAX seed against several vmapped seeds.

Each training is a fresh `python train.py` process (imports and JIT compiles included, as a
user meets them), with the periodic evaluation, checkpoints and final comparison switched off
so that only training is timed. Printed per run: wall time of the process, the training wall
time recorded in its config.json, the JAX compile time, env-steps/s, and the header RMS of the
trained policies on the same held-out episodes (`agents.evaluate`, seeds 1_000_000 + i). Then
the ratios, which are the figures to quote on a shared machine: JAX time / SB3 time (target
<= 1/5), JAX header RMS / SB3 header RMS (target within 10 %), and S seeds / 1 seed wall time
(target <= 3).

    python benchmarks/train_speed.py                      # 1.5 M steps, 8 seeds (~12 min here)
    python benchmarks/train_speed.py --timesteps 300000 --seeds 4 --episodes 16   # quicker
    python benchmarks/train_speed.py --breakdown      # where an update's time goes (~2 min)

`--breakdown` times, in this process, one update of the shipped ppo.yml (32 envs x 256 steps,
10 epochs x 8 minibatches) and its rollout alone (the scan of env steps with the policy), for
one seed and for `--seeds` seeds: medians of wall time and of CPU time per wall second.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
QUIET = ["--eval-freq", "0", "--checkpoint-freq", "0", "--final-eval-episodes", "0",
         "--no-progress-bar"]


def train(run_dir: Path, timesteps: int, *flags: str) -> dict[str, float]:
    """Run train.py; wall time of the process and the figures of its config.json."""
    started = time.perf_counter()
    result = subprocess.run([sys.executable, "train.py", "--total-timesteps", str(timesteps),
                             "--run-dir", str(run_dir), *QUIET, *flags], cwd=ROOT,
                            capture_output=True, text=True)
    wall = time.perf_counter() - started
    if result.returncode != 0:
        raise RuntimeError(f"train.py {' '.join(flags)} failed:\n{result.stderr[-3000:]}")
    config = json.loads((run_dir / "config.json").read_text())
    return {"process_s": wall, "train_s": float(config["train_wall_time_s"]),
            "compile_s": float(config.get("compile_time_s", float("nan"))),
            "steps": int(config["num_timesteps"]) * len(config.get("seeds", [0]))}


def header_rms(policies: list[str], episodes: int) -> dict[str, float]:
    """Held-out header RMS (m) of each policy (run folder) on the same episodes."""
    code = ("import json, sys\nfrom agents.evaluation.compare import evaluate_specs\n"
            "r = evaluate_specs(sys.argv[2:], episodes=int(sys.argv[1]), out_dir=None)\n"
            "print(json.dumps({k: m['header_rms_m'] for k, m in r['metrics'].items()}))")
    result = subprocess.run([sys.executable, "-c", code, str(episodes), *policies], cwd=ROOT,
                            capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"evaluation failed:\n{result.stderr[-3000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def breakdown(n_seeds: int, repeats: int = 7) -> None:
    """Median wall time of one update and of its rollout, and CPU seconds per wall second."""
    import jax
    import jax.numpy as jnp

    import hemp_env  # noqa: F401  (JAX settings)
    from agents.common.hyperparams import load_hyperparams
    from agents.jaxrl.config import PPOConfig
    from agents.jaxrl.parallel import seed_keys
    from agents.jaxrl.ppo import PPOTrainer
    from hemp_env.envs import make_env_params

    config = PPOConfig.from_hyperparams(load_hyperparams("ppo", "HempHarvesterStraight-v2"))
    trainer = PPOTrainer(config, make_env_params("typical"), n_seeds)
    state = jax.jit(trainer.init)(seed_keys(range(n_seeds)))
    noise = jnp.zeros((config.n_steps, n_seeds, config.n_envs, 1))
    programs = {"rollout": jax.jit(lambda s: jax.lax.scan(trainer._env_step, s, noise)[0]),
                "update": jax.jit(lambda s: trainer.update(s)[0])}
    for name, program in programs.items():
        jax.block_until_ready(program(state))  # compile
        walls, cpus = [], []
        for _ in range(repeats):
            cpu, wall = time.process_time(), time.perf_counter()
            jax.block_until_ready(program(state))
            walls.append(time.perf_counter() - wall)
            cpus.append((time.process_time() - cpu) / walls[-1])
        print(f"{n_seeds} seed(s) {name:8s}: {statistics.median(walls):.3f} s per update, "
              f"{statistics.median(cpus):.2f} CPU-s per s", flush=True)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=1_500_000,
                        help="env steps per run (per seed)")
    parser.add_argument("--seeds", type=int, default=8, help="seeds of the vmapped JAX run")
    parser.add_argument("--episodes", type=int, default=50, help="held-out evaluation episodes")
    parser.add_argument("--rounds", type=int, default=1,
                        help="repeat the three trainings; ratios are taken within a round")
    parser.add_argument("--skip-sb3", action="store_true", help="JAX runs only")
    parser.add_argument("--breakdown", action="store_true",
                        help="only time one update and its rollout (1 and --seeds seeds)")
    args = parser.parse_args(argv)
    if args.breakdown:
        for n_seeds in (1, args.seeds):
            breakdown(n_seeds)
        return

    rows: list[dict[str, dict[str, float]]] = []
    with tempfile.TemporaryDirectory(prefix="train_speed_") as tmp:
        folder = Path(tmp)
        for r in range(args.rounds):
            round_ = {}
            if not args.skip_sb3:
                round_["sb3"] = train(folder / f"sb3_{r}", args.timesteps, "--seed", "0")
            round_["jax"] = train(folder / f"jax_{r}", args.timesteps, "--backend", "jax",
                                  "--seed", "0")
            round_["jax_seeds"] = train(folder / f"jax_seeds_{r}", args.timesteps,
                                        "--backend", "jax", "--seeds", f"0-{args.seeds - 1}")
            for name, figures in round_.items():
                print(f"round {r} {name:9s}: process {figures['process_s']:7.1f} s, training "
                      f"{figures['train_s']:7.1f} s, compile {figures['compile_s']:5.1f} s, "
                      f"{figures['steps'] / figures['train_s']:8.0f} env-steps/s", flush=True)
            rows.append(round_)
        policies = [str(folder / "jax_0")]
        policies += [str(folder / "jax_seeds_0" / f"seed{s}") for s in range(args.seeds)]
        if not args.skip_sb3:
            policies.insert(0, str(folder / "sb3_0"))
        rms = header_rms([f"{Path(p).parent.name}/{Path(p).name}={p}" for p in policies],
                         args.episodes)

    def median(key: str, num: str, den: str) -> float:
        return statistics.median(row[num][key] / row[den][key] for row in rows)

    print(f"\nheld-out header RMS on {args.episodes} episodes (m):")
    for name, value in rms.items():
        print(f"  {name:28s} {value:.4f}")
    seed_rms = [v for k, v in rms.items() if "jax_seeds" in k]
    print(f"  {args.seeds} vmapped seeds: median {statistics.median(seed_rms):.4f}, "
          f"range {min(seed_rms):.4f}-{max(seed_rms):.4f}")
    jax_rms = next(v for k, v in rms.items() if k.endswith("/jax_0"))
    print("\nratios (median over rounds):")
    if not args.skip_sb3:
        sb3_rms = next(v for k, v in rms.items() if k.endswith("/sb3_0"))
        print(f"  JAX / SB3 wall time (process, compile included): "
              f"{median('process_s', 'jax', 'sb3'):.3f}  (target <= 0.2)")
        print(f"  JAX / SB3 training time:                          "
              f"{median('train_s', 'jax', 'sb3'):.3f}")
        print(f"  JAX / SB3 held-out header RMS:                    {jax_rms / sb3_rms:.3f}"
              f"  (target 0.9-1.1)")
    print(f"  {args.seeds} seeds / 1 seed wall time (process):          "
          f"{median('process_s', 'jax_seeds', 'jax'):.3f}  (target <= 3)")
    print(f"  {args.seeds} seeds / 1 seed env-steps/s:                  "
          f"{median('steps', 'jax_seeds', 'jax') / median('train_s', 'jax_seeds', 'jax'):.3f}")


if __name__ == "__main__":
    main()

"""`python -m agents.front`: the (header RMS, steering-rate RMS) front of trained agents beside
the classical controllers, and whether a point meets the steering target.

    python -m agents.front runs/apg_gru_w0 apg_field runs/apg_gru_w0.01 --episodes 32 \\
        --out docs/img/steering_front/field
    python -m agents.front apg_field --gnss-faults          # through GNSS fix faults

Every agent (a run folder, a model file in one or a shipped agent; `NAME=SPEC` names it) and
baseline (a spec of `agents.evaluation.policies`) plays the same episodes, by default the
validation episodes (`agents.common.episodes.VALIDATION_SEED` + i: no held-out seed is spent on
choosing a weight); with `--gnss-faults` they ride through the GNSS fix faults of
`hemp_env.envs.common.gnss` (the fix quality observed, the classical controllers on dead reckoning,
as in `agents.evaluate`). A trained APG run is labelled by its memory (MLP, frame stack K, GRU H)
and its steering-rate weight (m^2 per (rad/s)^2, `agents.jaxrl.apg`); a `NAME=` agent keeps
its name beside the weight in the plot. The target
(`HEADER_TARGET`): a header RMS at most 0.8x the best classical controller's at a
steering-rate RMS no higher than LQI's. Writes `front.json` (every point, the Pareto front of
the agents, the target and which agents meet it) and `front.png` into `--out`.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.common import runs
from agents.common.cli import (
    HelpFormatter,
    add_episodes,
    add_gnss_faults,
    add_out,
    add_progress,
    add_task,
    fail,
    task_row,
)
from agents.common.episodes import VALIDATION_SEED
from agents.common.tasks import ENV_IDS, task_params
from agents.common.watchdog import watched
from agents.evaluation.compare import evaluate
from agents.evaluation.policies import evaluated_baseline, load_trained_policy, trained_path

HEADER_TARGET = 0.8
"""The target header RMS as a fraction of the best classical controller's."""
RATE_REFERENCE = "lqi"
"""The baseline whose steering-rate RMS is the target's ceiling."""
DEFAULT_BASELINES = ("lqi", "lqi_tuned", "mpc", "mpc_of")
"""LQI, the MPC and the strongest classical designs (the gradient-tuned LQI, the offset-free
MPC)."""


def agent_label(path: str | Path) -> tuple[str, dict[str, Any]]:
    """(label, {"memory", "steering_rate_weight"}) of a trained run from its config.json: the
    memory "MLP", "MLP+stack K" or "GRU H" and the weight (m^2 per (rad/s)^2; a stored
    `smooth_weight` converted with the run's control step)."""
    folder = runs.run_folder_of(trained_path(path))
    config = runs.read_config(folder)
    apg = config.get("apg") or {}
    gru, history = int(apg.get("gru_size", 0)), int(apg.get("history", 0))
    memory = f"GRU {gru}" if gru else f"MLP+stack {history}" if history else "MLP"
    weight = float(apg.get("steering_rate_weight", 0.0))
    if apg.get("smooth_weight"):
        from hemp_env.wrappers.vector import core_of

        params = runs.load_env_params(folder)
        dt = float(core_of(params).per_env(params).ctrl_dt)
        weight += float(apg["smooth_weight"]) * dt ** 2
    return f"{memory}, w={weight:g}", {"memory": memory, "steering_rate_weight": weight}


def pareto(points: dict[str, tuple[float, float]]) -> list[str]:
    """Names of the points no other point beats in both coordinates, by the first."""
    front = [n for n, (a, b) in points.items()
             if not any((c <= a and d <= b) and (c < a or d < b)
                        for m, (c, d) in points.items() if m != n)]
    return sorted(front, key=lambda n: points[n][0])


def summarise(metrics: dict[str, dict[str, Any]], agents: Sequence[str],
              baselines: Sequence[str], info: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The points (header RMS m, steering-rate RMS deg/s, terminated), the best classical
    header RMS, the target box, the agents' Pareto front and which agents meet the target."""
    def point(name: str) -> dict[str, Any]:
        m = metrics[name]
        return {"header_rms_m": m["header_rms_m"],
                "header_rms_tracking_m": m["header_rms_tracking_m"],
                "steering_rate_rms_deg_s": m["steering_rate_rms_deg_s"],
                "terminated": m["terminated"], **info.get(name, {})}

    classical = {n: point(n) for n in baselines}
    trained = {n: point(n) for n in agents}
    best_name = min(classical, key=lambda n: classical[n]["header_rms_m"])
    best = classical[best_name]["header_rms_m"]
    if RATE_REFERENCE not in classical:
        raise ValueError(f"the front needs the {RATE_REFERENCE} baseline: its steering rate "
                         f"is the target's ceiling")
    ceiling = classical[RATE_REFERENCE]["steering_rate_rms_deg_s"]
    for p in trained.values():
        p["header_ratio"] = p["header_rms_m"] / best
        p["rate_ratio"] = p["steering_rate_rms_deg_s"] / ceiling
        p["meets_target"] = bool(p["header_ratio"] <= HEADER_TARGET and p["rate_ratio"] <= 1.0
                                 and p["terminated"] == 0)
    front = pareto({n: (p["header_rms_m"], p["steering_rate_rms_deg_s"])
                    for n, p in trained.items() if p["terminated"] == 0})
    return {"classical": classical, "agents": trained, "best_classical": best_name,
            "target": {"header_rms_m": HEADER_TARGET * best,
                       "steering_rate_rms_deg_s": ceiling},
            "front": front, "meets_target": [n for n in front if trained[n]["meets_target"]]}


def plot(summary: dict[str, Any], path: Path, title: str) -> Path:
    """Header RMS (cm) against steering-rate RMS (deg/s): the agents by memory (joined in
    weight order), the Pareto front, the classical points and the target box."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.8))
    target = summary["target"]
    headers = [p["header_rms_m"] * 100 for group in ("agents", "classical")
               for p in summary[group].values()]
    bottom = 0.95 * min(target["header_rms_m"] * 100, *headers)
    ax.fill_between([0.0, target["steering_rate_rms_deg_s"]], bottom,
                    target["header_rms_m"] * 100, color="tab:green", alpha=0.12,
                    label=f"target: <= {HEADER_TARGET}x {summary['best_classical']}, "
                          f"rate <= {RATE_REFERENCE}")
    groups: dict[str, list[tuple[float, str]]] = {}
    for name, p in summary["agents"].items():
        groups.setdefault(p.get("memory", name), []).append(
            (p.get("steering_rate_weight", 0.0), name))
    for memory, members in groups.items():
        members.sort()
        xs = [summary["agents"][n]["steering_rate_rms_deg_s"] for _, n in members]
        ys = [summary["agents"][n]["header_rms_m"] * 100 for _, n in members]
        ax.plot(xs, ys, "o-", label=memory)
        for (weight, name), x, y in zip(members, xs, ys, strict=True):
            point = summary["agents"][name]
            text = f"w={weight:g}" if "steering_rate_weight" in point else name
            if point.get("named") and "steering_rate_weight" in point:
                text = f"{name}, {text}"
            ax.annotate(text, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=8)
    front = summary["front"]
    ax.plot([summary["agents"][n]["steering_rate_rms_deg_s"] for n in front],
            [summary["agents"][n]["header_rms_m"] * 100 for n in front], "k--", lw=0.8,
            label="front of the agents")
    for name, p in summary["classical"].items():
        ax.plot(p["steering_rate_rms_deg_s"], p["header_rms_m"] * 100, "s", color="0.3")
        ax.annotate(name, (p["steering_rate_rms_deg_s"], p["header_rms_m"] * 100),
                    textcoords="offset points", xytext=(4, -10), fontsize=8)
    ax.set_xlabel("steering-rate RMS (deg/s)")
    ax.set_ylabel("header RMS (cm)")
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom, 1.03 * max(headers))
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def front_params(args: argparse.Namespace, row: str) -> Any:
    """The task's params of the parsed flags; with `--gnss-faults` the fix faults on and the fix
    quality observed (as `agents.evaluation.compare.evaluate_specs` sets them)."""
    return task_params(args.env_id, args.scenario, row, aggregate=args.aggregate,
                       gnss_faults=args.gnss_faults, observe_fix_quality=args.gnss_faults)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m agents.front", description=__doc__,
                                     formatter_class=HelpFormatter)
    parser.add_argument("agents", nargs="+", help="trained agents: run folders, model files or "
                        "shipped names, optionally NAME=SPEC")
    parser.add_argument("--baselines", nargs="*", default=list(DEFAULT_BASELINES),
                        help="classical policy specs (lqi is needed: its steering rate is the "
                             "ceiling) (default: %(default)s)")
    add_task(parser)
    add_gnss_faults(parser)
    add_episodes(parser, 32, VALIDATION_SEED, seed_alias=False)
    add_out(parser, "runs/front", "folder for front.json and front.png")
    add_progress(parser)
    return parser


@watched("agents.front")
def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.episodes < 1:
            raise ValueError("--episodes must be >= 1")
        row = task_row(args.env_id, args.row)
        params = front_params(args, row)
        policies: dict[str, Any] = {}
        info: dict[str, dict[str, Any]] = {}
        for spec in args.agents:
            name, sep, path = spec.partition("=")
            path = path if sep else spec
            label, details = agent_label(path)
            name = name if sep else label
            if name in policies:
                raise ValueError(f"two agents are named {name!r}: name them NAME=SPEC")
            policies[name], info[name] = load_trained_policy(path, params), {
                **details, "source": str(path), "named": bool(sep)}
        for spec in args.baselines:
            policies[spec] = evaluated_baseline(spec, params)
        seeds = range(args.episode_seed, args.episode_seed + args.episodes)
        results = evaluate(policies, params, seeds, progress=args.progress)
        summary = summarise(results["metrics"], list(info), list(args.baselines), info)
    except (ValueError, FileNotFoundError) as error:
        return fail(error)
    summary.update(env_id=args.env_id, scenario=args.scenario, row=row,
                   gnss_faults=args.gnss_faults, seeds=[seeds[0], seeds[-1]])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "front.json").write_text(json.dumps(summary, indent=2))
    task = args.env_id + (f", {row} rows" if args.env_id != ENV_IDS[0] else "")
    faults = ", GNSS faults" if args.gnss_faults else ""
    plot(summary, out / "front.png", f"{task}, {args.scenario}{faults}: {args.episodes} "
         f"episodes from seed {args.episode_seed}")
    best = summary["classical"][summary["best_classical"]]["header_rms_m"]
    for name, p in {**summary["classical"], **summary["agents"]}.items():
        mark = " (front)" if name in summary["front"] else ""
        print(f"{name:28s} header RMS {p['header_rms_m'] * 100:.3f} cm "
              f"({p['header_rms_m'] / best:.3f}x best classical), steering rate "
              f"{p['steering_rate_rms_deg_s']:.2f} deg/s, terminated {p['terminated']}{mark}")
    met = summary["meets_target"]
    print("meets the target: " + (", ".join(met) if met else "none") + f" (header <= "
          f"{summary['target']['header_rms_m'] * 100:.3f} cm at <= "
          f"{summary['target']['steering_rate_rms_deg_s']:.2f} deg/s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The written evaluation: the Markdown table, the ratios to the calibrated fixed angle, and
the report folder (report.md, metrics.json, metrics.csv, plots, GIFs)."""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluation.metrics import METRIC_COLUMNS
from hemp_env.wrappers.vector import core_of

_TABLE_COLUMNS = (
    ("policy", "policy", "{}"),
    ("header_rms_m", "header RMS (m)", "{:.4f}"),
    ("header_p95_m", "header p95 (m)", "{:.4f}"),
    ("header_max_m", "header max (m)", "{:.3f}"),
    ("header_rms_acquisition_m", "header RMS 0-10 s (m)", "{:.4f}"),
    ("header_rms_tracking_m", "header RMS after 10 s (m)", "{:.4f}"),
    ("tractor_rms_m", "tractor RMS (m)", "{:.4f}"),
    ("tractor_p95_m", "tractor p95 (m)", "{:.4f}"),
    ("tractor_max_m", "tractor max (m)", "{:.3f}"),
    ("heading_rms_deg", "heading RMS (deg)", "{:.3f}"),
    ("joint_rms_deg", "joint RMS (deg)", "{:.3f}"),
    ("yaw_rate_rms_deg_s", "yaw rate RMS (deg/s)", "{:.3f}"),
    ("steering_rate_rms_deg_s", "steering rate RMS (deg/s)", "{:.2f}"),
    ("terminated", "terminated", "{}"),
    ("mean_return", "mean return", "{:.1f}"),
    ("energy_kj_per_m", "energy (kJ/m)", "{:.3f}"),
)


def markdown_table(metrics: Mapping[str, Mapping[str, Any]]) -> str:
    """The metrics as a Markdown table (terminations with their causes)."""
    header = "| " + " | ".join(title for _, title, _ in _TABLE_COLUMNS) + " |"
    rule = "|" + "|".join("---" for _ in _TABLE_COLUMNS) + "|"
    rows = [header, rule]
    for name, m in metrics.items():
        cells = []
        for key, _, fmt in _TABLE_COLUMNS:
            if key == "policy":
                cells.append(name)
            elif key == "terminated":
                causes = m["termination_causes"]
                cells.append(f"{m['terminated']}" + (f" ({causes})" if causes else ""))
            else:
                cells.append(fmt.format(m[key]))
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def comparison_notes(metrics: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Ratios of every policy's header RMS and energy to the calibrated fixed angle's."""
    reference = next((n for n in metrics if n.startswith("calibrated")), None)
    if reference is None:
        return []
    ref = metrics[reference]
    lines = [f"Relative to `{reference}` (header RMS {ref['header_rms_m']:.4f} m, energy "
             f"{ref['energy_kj_per_m']:.3f} kJ/m):", ""]
    for name, m in metrics.items():
        if name == reference:
            continue
        ratio = m["header_rms_m"] / ref["header_rms_m"]
        energy = 100.0 * (m["energy_kj_per_m"] / ref["energy_kj_per_m"] - 1.0)
        lines.append(f"- `{name}`: header RMS x{ratio:.3f}, traction energy per metre "
                     f"{energy:+.2f} %")
    return lines


def write_outputs(out_dir: Path, results: Mapping[str, Any], params: Any,
                  animate: Sequence[str], notes: Sequence[str] = ()) -> dict[str, Path]:
    """Write report.md, metrics.json, metrics.csv, the plots and the GIFs; returns the paths."""
    from agents.evaluation import plots

    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = results["metrics"]
    batches = results["batches"]
    paths = {"report": out_dir / "report.md", "json": out_dir / "metrics.json",
             "csv": out_dir / "metrics.csv", "lateral_error": out_dir / "lateral_error.png",
             "trajectories": out_dir / "trajectories.png"}
    first = next(iter(batches.values()))
    params = core_of(params).per_env(params)
    scenario_terms = [t for t, on in params.disturbance.active_terms().items() if on]
    lines = [
        "# Evaluation", "",
        f"{first.n_episodes} episodes of {float(params.max_steps) * params.ctrl_dt:.0f} s, "
        f"seeds {results['seeds'][0]}..{results['seeds'][-1]} (the same for every policy); "
        f"disturbance terms on: {', '.join(scenario_terms) or 'none (nominal)'}.", "",
        results["table"], "",
        *comparison_notes(metrics), "",
        "Columns: see `agents.evaluation.metrics` (header = header lateral error from the crop "
        "strip centre; tractor = y1 of the tractor mass centre; statistics pooled over all control "
        "steps of all episodes).", "",
        *notes,
    ]
    paths["report"].write_text("\n".join(lines).rstrip() + "\n")
    with paths["json"].open("w") as handle:
        json.dump({"seeds": results["seeds"], "n_episodes": first.n_episodes,
                   "episode_steps": int(np.asarray(params.max_steps)),
                   "ctrl_dt": params.ctrl_dt, "active_disturbances": scenario_terms,
                   "columns": list(METRIC_COLUMNS), "metrics": metrics,
                   "episodes": results["episodes"]}, handle, indent=2)
        handle.write("\n")
    with paths["csv"].open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["policy", *METRIC_COLUMNS])
        for name, m in metrics.items():
            writer.writerow([name, *(m[c] for c in METRIC_COLUMNS)])
    plots.lateral_error(batches, paths["lateral_error"])
    plots.trajectories(batches, paths["trajectories"])
    for name in animate:
        path = out_dir / f"episode_{_file_name(name)}.gif"
        plots.episode_gif(batches[name], 0, path, title=name)
        paths[f"gif:{name}"] = path
    return paths


def _file_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip("_")

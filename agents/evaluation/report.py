"""The written evaluation: the Markdown tables (metrics; the header error as field reports give
it, per section), the ratios to the calibrated fixed angle, and the report folder (report.md,
metrics.json, metrics.csv, plots, GIFs)."""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluation import field_report
from agents.evaluation.field_report import SECTIONS, column
from agents.evaluation.metrics import METRIC_COLUMNS
from hemp_env.wrappers.vector import core_of

CM = 100.0
"""Metres to the centimetres the tables show lengths in (the metrics stay in SI metres)."""
_TABLE_COLUMNS = (
    ("policy", "policy", "{}", 1.0),
    ("header_rms_m", "header RMS (cm)", "{:.2f}", CM),
    ("header_p95_m", "header p95 (cm)", "{:.2f}", CM),
    ("header_max_m", "header max (cm)", "{:.1f}", CM),
    ("header_rms_acquisition_m", "header RMS 0-10 s (cm)", "{:.2f}", CM),
    ("header_rms_tracking_m", "header RMS after 10 s (cm)", "{:.2f}", CM),
    ("tractor_rms_m", "tractor RMS (cm)", "{:.2f}", CM),
    ("tractor_p95_m", "tractor p95 (cm)", "{:.2f}", CM),
    ("tractor_max_m", "tractor max (cm)", "{:.1f}", CM),
    ("heading_rms_deg", "heading RMS (deg)", "{:.3f}", 1.0),
    ("joint_rms_deg", "joint RMS (deg)", "{:.3f}", 1.0),
    ("yaw_rate_rms_deg_s", "yaw rate RMS (deg/s)", "{:.3f}", 1.0),
    ("steering_rate_rms_deg_s", "steering rate RMS (deg/s)", "{:.2f}", 1.0),
    ("terminated", "terminated", "{}", 1.0),
    ("mean_return", "mean return", "{:.1f}", 1.0),
    ("energy_kj_per_m", "energy (kJ/m)", "{:.3f}", 1.0),
)


def markdown_table(metrics: Mapping[str, Mapping[str, Any]]) -> str:
    """The metrics as a Markdown table (lengths in cm, terminations with their causes)."""
    header = "| " + " | ".join(title for _, title, *_ in _TABLE_COLUMNS) + " |"
    rule = "|" + "|".join("---" for _ in _TABLE_COLUMNS) + "|"
    rows = [header, rule]
    for name, m in metrics.items():
        cells = []
        for key, _, fmt, scale in _TABLE_COLUMNS:
            if key == "policy":
                cells.append(name)
            elif key == "terminated":
                causes = m["termination_causes"]
                cells.append(f"{m['terminated']}" + (f" ({causes})" if causes else ""))
            else:
                cells.append(fmt.format(scale * m[key]))
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


_FIELD_CELLS = (("mean", "m", "mean (cm)"), ("sd", "m", "SD (cm)"),
                ("sd_median", "m", "median episode SD (cm)"), ("rms", "m", "RMS (cm)"),
                ("class95", "cm", "95 % class (cm)"))
EMPTY_CELL = "-"
"""What a statistic of a section without samples reads in the field table."""


def section_table(metrics: Mapping[str, Mapping[str, Any]]) -> str:
    """The header error as field reports give it: one row per policy and section (`all`, then
    `agents.evaluation.field_report.SECTIONS`) with its share of the samples, the signed
    error's mean, SD, median over episodes of the per-episode SD, RMS (cm) and the 95 % error
    class (cm); `EMPTY_CELL` where a section has no samples."""
    titles = ["policy", "section", "samples (%)", *(title for *_, title in _FIELD_CELLS)]
    rows = ["| " + " | ".join(titles) + " |", "|" + "|".join("---" for _ in titles) + "|"]
    for name, m in metrics.items():
        for section in ("all", *SECTIONS):
            part = None if section == "all" else section
            share = 1.0 if part is None else m[f"share_{part}"]
            cells = [name, section, f"{100.0 * share:.1f}"]
            for statistic, unit, _ in _FIELD_CELLS:
                value = m[column(statistic, unit, part)]
                if not np.isfinite(value):
                    cells.append(EMPTY_CELL)
                elif unit == "cm":
                    cells.append(f"{value:.0f}")
                else:
                    cells.append(f"{CM * value:.2f}")
            rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def field_notes() -> list[str]:
    """How the field table's sections and 95 % class are defined (for the report)."""
    return [
        "Sections (`agents.evaluation.field_report`): `slope` where the cross-slope at the "
        f"tractor exceeds {np.degrees(field_report.SLOPE_ANGLE):.0f} deg, else `straight` where "
        f"the row's curvature at the header is below {field_report.STRAIGHT_CURVATURE} 1/m "
        "and `curve` where not. SD: population SD of the signed header error (+ left); median "
        "episode SD over the episodes with at least "
        f"{field_report.SECTION_MIN_SAMPLES} samples in the section. 95 % class: the smallest "
        "whole number of cm that at least 95 % of the |header error| samples are within (the "
        f"DLG steering test's error class in 1 cm bins). `{EMPTY_CELL}`: no samples in the "
        "section (no curves on straight rows, no slope in `nominal`)."]


def comparison_notes(metrics: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Ratios of every policy's header RMS and energy to the calibrated fixed angle's."""
    reference = next((n for n in metrics if n.startswith("calibrated")), None)
    if reference is None:
        return []
    ref = metrics[reference]
    lines = [f"Relative to `{reference}` (header RMS {CM * ref['header_rms_m']:.2f} cm, energy "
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
                  animate: Sequence[str], notes: Sequence[str] = (), kind: Any = None
                  ) -> dict[str, Path]:
    """Write report.md, metrics.json, metrics.csv, the plots and the GIFs; returns the paths
    (`kind`: the task's `CoreFunctions`, default `core_of(params)`)."""
    from agents.evaluation import plots

    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = results["metrics"]
    batches = results["batches"]
    paths = {"report": out_dir / "report.md", "json": out_dir / "metrics.json",
             "csv": out_dir / "metrics.csv", "lateral_error": out_dir / "lateral_error.png",
             "trajectories": out_dir / "trajectories.png"}
    first = next(iter(batches.values()))
    params = (core_of(params) if kind is None else kind).per_env(params)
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
        "## Header error as field reports give it", "",
        section_table(metrics), "",
        *field_notes(), "",
        *notes,
    ]
    if getattr(first.params, "field", None) is not None:
        lines += ["", "## Coverage map", "",
                  "The ground at the end of each policy's first episode (`coverage_map.png`: "
                  "stations cut once green, missed red, double cut blue, both purple; "
                  "`hemp_env.envs.field.coverage`).", "", "![coverage map](coverage_map.png)"]
    paths["report"].write_text("\n".join(lines).rstrip() + "\n")
    with paths["json"].open("w") as handle:
        json.dump({"seeds": results["seeds"], "n_episodes": first.n_episodes,
                   "episode_steps": int(np.asarray(params.max_steps)),
                   "ctrl_dt": params.ctrl_dt, "active_disturbances": scenario_terms,
                   "columns": list(METRIC_COLUMNS),
                   "field_report": field_report.section_definitions(), "metrics": metrics,
                   "episodes": results["episodes"]}, handle, indent=2)
        handle.write("\n")
    with paths["csv"].open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["policy", *METRIC_COLUMNS])
        for name, m in metrics.items():
            writer.writerow([name, *(m[c] for c in METRIC_COLUMNS)])
    plots.lateral_error(batches, paths["lateral_error"])
    plots.trajectories(batches, paths["trajectories"])
    if getattr(first.params, "field", None) is not None:  # the field task: its cut ground
        paths["coverage_map"] = out_dir / "coverage_map.png"
        plots.coverage_map(batches, paths["coverage_map"])
    for name in animate:
        path = out_dir / f"episode_{_file_name(name)}.gif"
        plots.episode_gif(batches[name], 0, path, title=name)
        paths[f"gif:{name}"] = path
    return paths


def _file_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip("_")

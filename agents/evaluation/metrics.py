"""Per-policy metrics of recorded episodes (`agents.evaluation.rollout.EpisodeBatch`).

Step metrics pool every control step of every episode (the samples after each action, up to the
episode's end); per-episode values are in `episode_metrics`. Columns (`METRIC_COLUMNS`, SI
units, angles in degrees for reporting):

- `header_rms_m`, `header_p95_m`, `header_max_m`: header lateral error from the crop strip
  centre: RMS, 95th percentile and maximum of its magnitude (m);
- `header_rms_acquisition_m`, `header_rms_tracking_m`: header RMS over the first
  `ACQUISITION_TIME` s of the episodes (recovering from the start perturbation) and after it
  (steady tracking) (m);
- `tractor_rms_m`, `tractor_p95_m`, `tractor_max_m`: tractor lateral error y1 (mass centre C1
  from the target line), the same statistics (m);
- `heading_rms_deg`: RMS of the tractor heading beta1 against the row (deg);
- `joint_rms_deg`: RMS of the three articulation angles, pooled (deg);
- `yaw_rate_rms_deg_s`: RMS of the four bodies' yaw rates, pooled (deg/s);
- `steering_rate_rms_deg_s`: RMS of the rate of change of the actual steering angle (deg/s);
- `terminated`: episodes that ended early (corridor, jackknife or non-finite);
- `termination_causes`: their causes, e.g. `corridor:2` (empty when none);
- `mean_return`: mean undiscounted episode return of the env reward;
- `energy_kj_per_m`: traction energy of the driven axle per metre of row travelled, mean over
  episodes (kJ/m);
- `distance_m`: mean distance travelled along the row (m);
- `episodes`: episodes evaluated;
- then `agents.evaluation.field_report.FIELD_COLUMNS`, the header error as field reports give
  it: `header_mean_m` and `header_sd_m` of the signed error (pooled, m), `header_sd_median_m`
  the median over episodes of the per-episode SD (m), `header_class95_cm` the DLG's 95 % error
  class (cm, 1 cm bins), and per section (`straight`, `curve`, `slope`) its `share_<section>`
  of the samples and `header_rms|mean|sd|sd_median_<section>_m`, `header_class95_<section>_cm`
  (NaN where a section has no samples).
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np

from agents.evaluation.field_report import FIELD_COLUMNS, field_episode_values, field_metrics
from agents.evaluation.rollout import EpisodeBatch

ACQUISITION_TIME = 10.0
"""Seconds after the start counted as acquisition (the rest of an episode is tracking)."""
METRIC_COLUMNS = (
    "header_rms_m", "header_p95_m", "header_max_m", "header_rms_acquisition_m",
    "header_rms_tracking_m",
    "tractor_rms_m", "tractor_p95_m", "tractor_max_m",
    "heading_rms_deg", "joint_rms_deg", "yaw_rate_rms_deg_s", "steering_rate_rms_deg_s",
    "terminated", "termination_causes", "mean_return", "energy_kj_per_m", "distance_m",
    "episodes", *FIELD_COLUMNS,
)
"""Columns of the metrics table, in order (see the module docstring)."""


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def _stats(x: np.ndarray, prefix: str, unit: str) -> dict[str, float]:
    magnitude = np.abs(x)
    return {f"{prefix}_rms_{unit}": _rms(x),
            f"{prefix}_p95_{unit}": float(np.percentile(magnitude, 95)),
            f"{prefix}_max_{unit}": float(np.max(magnitude))}


def _steps(batch: EpisodeBatch) -> np.ndarray:
    """Mask (N, T+1) of the samples after an action within each episode (t = 1..length)."""
    mask = batch.valid.copy()
    mask[:, 0] = False
    return mask


def episode_metrics(batch: EpisodeBatch) -> dict[str, list[Any]]:
    """Per-episode values: seed, length (steps), terminated, cause, header/tractor RMS (m),
    return, energy per metre (kJ/m), distance (m), then those of
    `agents.evaluation.field_report.field_episode_values` (header mean, SD, 95 % class; per
    section samples, header mean, SD, RMS)."""
    steps = _steps(batch)
    out: dict[str, list[Any]] = {k: [] for k in (
        "seed", "length", "terminated", "cause", "header_rms_m", "tractor_rms_m", "return",
        "energy_kj_per_m", "distance_m")}
    for i in range(batch.n_episodes):
        m = steps[i]
        n = int(batch.length[i])
        distance = float(batch.x1[i, n] - batch.x1[i, 0])
        energy = float(batch.traction_energy[i, n])
        out["seed"].append(int(batch.seeds[i]))
        out["length"].append(n)
        out["terminated"].append(bool(batch.terminated[i]))
        out["cause"].append(str(batch.cause[i]))
        out["header_rms_m"].append(_rms(batch.header_error[i][m]))
        out["tractor_rms_m"].append(_rms(batch.lateral_offset[i][m]))
        out["return"].append(float(batch.reward[i].sum()))
        out["energy_kj_per_m"].append(energy / 1000.0 / distance if distance > 0
                                      else float("nan"))
        out["distance_m"].append(distance)
    out.update(field_episode_values(batch.header_error, steps, batch.row_curvature, batch.slope))
    return out


def policy_metrics(batch: EpisodeBatch) -> dict[str, Any]:
    """The `METRIC_COLUMNS` of one policy's episodes."""
    steps = _steps(batch)
    dt = float(batch.env_params.ctrl_dt)
    steering_rate = np.diff(batch.steering_angle, axis=1) / dt  # rate over step t-1 -> t
    per_episode = episode_metrics(batch)
    causes = Counter(c for c, t in zip(per_episode["cause"], per_episode["terminated"],
                                       strict=True) if t)
    metrics: dict[str, Any] = {}
    metrics.update(_stats(batch.header_error[steps], "header", "m"))
    acquisition = steps & (np.arange(steps.shape[1]) * dt <= ACQUISITION_TIME + 1e-9)[None]
    metrics["header_rms_acquisition_m"] = _rms(batch.header_error[acquisition])
    metrics["header_rms_tracking_m"] = _rms(batch.header_error[steps & ~acquisition])
    metrics.update(_stats(batch.lateral_offset[steps], "tractor", "m"))
    metrics["heading_rms_deg"] = float(np.degrees(_rms(batch.heading[steps])))
    metrics["joint_rms_deg"] = float(np.degrees(_rms(batch.joints[steps])))
    metrics["yaw_rate_rms_deg_s"] = float(np.degrees(_rms(batch.yaw_rates[steps])))
    metrics["steering_rate_rms_deg_s"] = float(np.degrees(_rms(steering_rate[steps[:, 1:]])))
    metrics["terminated"] = int(np.sum(batch.terminated))
    metrics["termination_causes"] = ", ".join(f"{k}:{v}" for k, v in sorted(causes.items()))
    metrics["mean_return"] = float(np.mean(per_episode["return"]))
    metrics["energy_kj_per_m"] = float(np.nanmean(per_episode["energy_kj_per_m"]))
    metrics["distance_m"] = float(np.mean(per_episode["distance_m"]))
    metrics["episodes"] = batch.n_episodes
    metrics.update(field_metrics(batch.header_error, steps, batch.row_curvature, batch.slope))
    return metrics

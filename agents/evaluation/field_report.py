"""Header error statistics as field reports of steering systems give them: per episode mean, SD
and RMS of the signed error, the median over episodes of the per-episode SD, and the 95 % error
class in 1 cm bins; over the whole episode and per section (level straight, level curve, slope).

The 95 % error class is the measure of the DLG steering system test (DLG TestService,
"Steering system testing", dlg-testservice.com/en/electronic-equipment/steering-system-testing:
"Results are shown in error classes of 1 cm; 95 % of all measurements fall within the determined
95 % error class"). Implemented as: the smallest whole number k >= 1 of `CLASS_BIN` such that at
least `CLASS_FRACTION` of the |error| samples are <= k `CLASS_BIN`; that is
ceil(q / 1 cm) cm with q the empirical 95 % quantile (the smallest sample with at least 95 % of
the samples at or below it, numpy's `inverted_cdf`), at least 1 cm (the class 0-1 cm). The DLG
measures a point of the tractor; here it is the header's error from the crop strip centre.

Sections, from what the rollout records per step sample (`EpisodeBatch.row_curvature` at the
header, `EpisodeBatch.slope` at the tractor), each sample in exactly one:

- `slope`: |cross-slope| > `SLOPE_ANGLE`, whatever the row's curvature;
- `straight`: level (not `slope`) and |curvature| < `STRAIGHT_CURVATURE` (the DLG's A-B runs
  are straight lines on level ground);
- `curve`: level and |curvature| >= `STRAIGHT_CURVATURE` (the DLG's contour run).

A section without samples (no curves on the straight task, no slope in `nominal`) has NaN
statistics, never 0; its share is 0. SDs are population SDs (ddof 0), so RMS^2 = mean^2 + SD^2.
"""

from __future__ import annotations

import math

import numpy as np

CLASS_BIN = 0.01
"""Width of the error classes (m): 1 cm, as the DLG reports them."""
CLASS_FRACTION = 0.95
"""Fraction of the samples the error class holds (the DLG's 95 % class)."""
STRAIGHT_CURVATURE = 0.002
"""Row curvature (1/m) below which a sample is on a straight (radius over 500 m; estimate)."""
SLOPE_ANGLE = math.radians(2.0)
"""Cross-slope (rad, 2 deg) above which a sample is on a slope (estimate: about 1.1 standard
deviations of the `typical` scenario's slope, per-episode offset 1 deg and variation 1.5 deg)."""
SECTION_MIN_SAMPLES = 10
"""Samples (1 s at the 0.1 s control step) an episode needs in a section for its SD there to
count in the median over episodes."""
SECTIONS = ("straight", "curve", "slope")
"""Section names, in report order."""
STATISTICS = (("mean", "m"), ("sd", "m"), ("sd_median", "m"), ("class95", "cm"))
"""Statistics of `pooled_statistics` besides the RMS (name, unit)."""


def column(statistic: str, unit: str, section: str | None = None) -> str:
    """Metrics column of a header statistic: header_<statistic>[_<section>]_<unit>."""
    return f"header_{statistic}" + (f"_{section}" if section else "") + f"_{unit}"


FIELD_COLUMNS = (
    *(column(s, u) for s, u in STATISTICS),
    *(c for section in SECTIONS for c in (
        f"share_{section}", column("rms", "m", section),
        *(column(s, u, section) for s, u in STATISTICS))),
)
"""Metrics columns this module adds (see `pooled_statistics`); the whole-episode RMS is
`header_rms_m` of `agents.evaluation.metrics`."""


def error_class(errors: np.ndarray, bin_width: float = CLASS_BIN,
                fraction: float = CLASS_FRACTION) -> float:
    """The error class (in bins, a whole number >= 1) holding `fraction` of |errors| (any shape,
    m); NaN without samples. Bounds are rounded to 1e-9 bin so that 0.07 m is class 7 cm."""
    magnitude = np.sort(np.abs(np.ravel(errors)))
    if magnitude.size == 0:
        return float("nan")
    needed = math.ceil(round(fraction * magnitude.size, 9))  # samples the class must hold
    quantile = magnitude[max(needed, 1) - 1]
    return float(max(1, math.ceil(round(quantile / bin_width, 9))))


def section_masks(steps: np.ndarray, curvature: np.ndarray, slope: np.ndarray
                  ) -> dict[str, np.ndarray]:
    """Masks (N, T+1) of the step samples `steps` (N, T+1) in each of `SECTIONS`, from the
    row curvature (1/m) and cross-slope (rad), both (N, T+1)."""
    on_slope = np.abs(slope) > SLOPE_ANGLE
    straight = np.abs(curvature) < STRAIGHT_CURVATURE
    return {"straight": steps & ~on_slope & straight, "curve": steps & ~on_slope & ~straight,
            "slope": steps & on_slope}


def episode_statistics(errors: np.ndarray, mask: np.ndarray) -> dict[str, np.ndarray]:
    """Per episode (rows of errors (N, T+1), m) over the samples of `mask` (N, T+1): samples,
    mean, sd, rms (m) and class95 (cm), (N,) each; NaN where an episode has no samples."""
    count = mask.sum(axis=1)
    out: dict[str, np.ndarray] = {"samples": count}
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(mask, errors, 0.0).sum(axis=1) / count
        square = np.where(mask, np.square(errors), 0.0).sum(axis=1) / count
        deviation = np.where(mask, np.square(errors - mean[:, None]), 0.0).sum(axis=1) / count
    out["mean"] = np.where(count > 0, mean, np.nan)
    out["sd"] = np.where(count > 0, np.sqrt(deviation), np.nan)
    out["rms"] = np.where(count > 0, np.sqrt(square), np.nan)
    out["class95"] = np.array([error_class(e[m]) for e, m in zip(errors, mask, strict=True)])
    return out


def pooled_statistics(errors: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    """Over the samples of `mask` (N, T+1) of errors (N, T+1, m): mean, sd, rms of all samples
    pooled (m), sd_median the median over episodes with at least `SECTION_MIN_SAMPLES` samples
    of their SD (m), class95 the pooled 95 % error class (cm); NaN without samples."""
    pooled = errors[mask]
    per_episode = episode_statistics(errors, mask)
    counted = per_episode["samples"] >= SECTION_MIN_SAMPLES
    empty = pooled.size == 0
    return {
        "mean": float("nan") if empty else float(np.mean(pooled)),
        "sd": float("nan") if empty else float(np.std(pooled)),
        "rms": float("nan") if empty else float(np.sqrt(np.mean(np.square(pooled)))),
        "sd_median": float(np.median(per_episode["sd"][counted])) if counted.any()
        else float("nan"),
        "class95": error_class(pooled),
    }


def field_metrics(errors: np.ndarray, steps: np.ndarray, curvature: np.ndarray,
                  slope: np.ndarray) -> dict[str, float]:
    """The `FIELD_COLUMNS` of header errors (N, T+1, m) over the step samples `steps`
    (N, T+1), with the sections from curvature (1/m) and slope (rad), (N, T+1) each."""
    whole = pooled_statistics(errors, steps)
    out = {column(s, u): whole[s] for s, u in STATISTICS}
    total = max(int(steps.sum()), 1)
    for section, mask in section_masks(steps, curvature, slope).items():
        stats = pooled_statistics(errors, mask)
        out[f"share_{section}"] = float(mask.sum()) / total
        out[column("rms", "m", section)] = stats["rms"]
        out.update({column(s, u, section): stats[s] for s, u in STATISTICS})
    return out


def field_episode_values(errors: np.ndarray, steps: np.ndarray, curvature: np.ndarray,
                         slope: np.ndarray) -> dict[str, list[float]]:
    """Per-episode values for the episode table: header mean, SD (m) and 95 % class (cm) over
    the episode, and per section its samples and the header mean, SD and RMS (m)."""
    whole = episode_statistics(errors, steps)
    out = {"header_mean_m": whole["mean"].tolist(), "header_sd_m": whole["sd"].tolist(),
           "header_class95_cm": whole["class95"].tolist()}
    for section, mask in section_masks(steps, curvature, slope).items():
        stats = episode_statistics(errors, mask)
        out[f"samples_{section}"] = stats["samples"].astype(int).tolist()
        for name in ("mean", "sd", "rms"):
            out[column(name, "m", section)] = stats[name].tolist()
    return out


def section_definitions() -> dict[str, float]:
    """The thresholds of the sections and the class (for the report's JSON)."""
    return {"straight_curvature_1_m": STRAIGHT_CURVATURE,
            "slope_angle_deg": math.degrees(SLOPE_ANGLE), "class_bin_m": CLASS_BIN,
            "class_fraction": CLASS_FRACTION, "section_min_samples": SECTION_MIN_SAMPLES}

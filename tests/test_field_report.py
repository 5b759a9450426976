"""Field-report statistics of the header error: the 95 % error class by hand, the per-episode
statistics against numpy, the sections of a synthetic batch, empty sections."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.evaluation import field_report as fr
from agents.evaluation.report import EMPTY_CELL, section_table


def test_the_95_percent_class_of_hand_made_samples():
    """20 samples: 10 of 0.4 cm, 9 of -1.3 cm, one of 5 cm. 95 % of 20 is 19 samples, the 19th
    smallest |error| is 1.3 cm: class 2 cm (19/20 within 2 cm, 10/20 within 1 cm). One more
    sample of 3.1 cm: 95 % of 21 needs 20 samples, the 20th is 3.1 cm: class 4 cm (20/21 =
    95.2 % within 4 cm, 19/21 = 90.5 % within 3 cm)."""
    twenty = np.array([0.004] * 10 + [-0.013] * 9 + [0.05])
    assert fr.error_class(twenty) == 2.0
    assert fr.error_class(np.append(twenty, -0.031)) == 4.0
    assert fr.error_class(np.full(20, -0.07)) == 7.0  # on a bound: 7 cm, not 8
    assert fr.error_class(np.zeros(5)) == 1.0  # the class 0-1 cm
    assert math.isnan(fr.error_class(np.array([])))


def test_the_class_is_the_ceiling_of_the_empirical_quantile():
    rng = np.random.default_rng(3)
    for n in (1, 7, 100, 2001):
        errors = 0.03 * rng.standard_normal(n)
        q = np.quantile(np.abs(errors), 0.95, method="inverted_cdf")
        k = fr.error_class(errors)
        assert k == max(1, math.ceil(q / 0.01))
        within = np.abs(errors) <= k * 0.01
        assert within.mean() >= 0.95
        if k > 1:
            assert (np.abs(errors) <= (k - 1) * 0.01).mean() < 0.95


def ragged(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Errors (5, 41) with an offset per episode and masks of 40, 40, 25, 6 and 0 samples."""
    rng = np.random.default_rng(seed)
    errors = 0.02 * rng.standard_normal((5, 41)) + np.array([0.04, -0.04, 0.0, 0.03, 0.5])[:, None]
    lengths = np.array([40, 40, 25, 6, 0])
    t = np.arange(41)
    mask = (t[None, :] >= 1) & (t[None, :] <= lengths[:, None])
    errors[~mask] = 9.0  # never counted
    return errors, mask


def test_episode_and_pooled_statistics_against_numpy():
    errors, mask = ragged()
    per = fr.episode_statistics(errors, mask)
    for i in range(4):
        e = errors[i][mask[i]]
        assert per["samples"][i] == e.size
        assert per["mean"][i] == pytest.approx(np.mean(e), abs=1e-15)
        assert per["sd"][i] == pytest.approx(np.std(e), rel=1e-12)
        assert per["rms"][i] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-12)
        assert per["rms"][i] ** 2 == pytest.approx(per["mean"][i] ** 2 + per["sd"][i] ** 2,
                                                   rel=1e-12)
        assert per["class95"][i] == fr.error_class(e)
    assert per["samples"][4] == 0
    assert all(math.isnan(per[k][4]) for k in ("mean", "sd", "rms", "class95"))
    pooled = fr.pooled_statistics(errors, mask)
    e = errors[mask]
    assert pooled["mean"] == pytest.approx(np.mean(e), abs=1e-15)
    assert pooled["sd"] == pytest.approx(np.std(e), rel=1e-12)
    assert pooled["rms"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-12)
    assert pooled["class95"] == fr.error_class(e)
    # the median over the three episodes with >= 10 samples (the 6-sample one does not count)
    sds = [np.std(errors[i][mask[i]]) for i in range(3)]
    assert pooled["sd_median"] == pytest.approx(np.median(sds), rel=1e-12)
    # the pooled SD holds the episodes' offsets; the median episode SD does not
    assert pooled["sd"] > 1.5 * pooled["sd_median"]


def test_sections_of_a_synthetic_batch():
    """One episode of 8 samples after the reset sample: level straight (kappa 0, 0.0019), level
    curve (kappa -0.0021, 0.01), slope of +-2.5 deg on a straight and on a curve, level at
    1.9 deg; the sample after the end (t = 8) counts nowhere."""
    curvature = np.array([[0.0, 0.0, 0.0019, -0.0021, 0.01, 0.0, 0.02, 0.0, 0.05]])
    slope = np.radians([[9.0, 0.0, 1.0, 0.0, -1.5, 2.5, -2.5, 1.9, 9.0]])
    steps = np.ones_like(curvature, dtype=bool)
    steps[0, 0] = steps[0, 8] = False
    masks = fr.section_masks(steps, curvature, slope)
    assert np.flatnonzero(masks["straight"][0]).tolist() == [1, 2, 7]
    assert np.flatnonzero(masks["curve"][0]).tolist() == [3, 4]
    assert np.flatnonzero(masks["slope"][0]).tolist() == [5, 6]
    total = sum(m.astype(int) for m in masks.values())
    np.testing.assert_array_equal(total, steps.astype(int))  # each step sample in one section
    errors = np.array([[5.0, 0.01, 0.02, -0.03, 0.05, 0.0, 0.1, 0.03, 5.0]])
    m = fr.field_metrics(errors, steps, curvature, slope)
    assert m["share_straight"] == pytest.approx(3 / 7)
    assert m["share_curve"] == pytest.approx(2 / 7) and m["share_slope"] == pytest.approx(2 / 7)
    assert m["header_mean_straight_m"] == pytest.approx(0.02)
    assert m["header_rms_curve_m"] == pytest.approx(math.sqrt((0.03**2 + 0.05**2) / 2))
    assert m["header_sd_slope_m"] == pytest.approx(0.05)
    assert m["header_class95_slope_cm"] == 10.0 and m["header_class95_straight_cm"] == 3.0
    assert m["header_class95_cm"] == 10.0
    assert math.isnan(m["header_sd_median_curve_m"])  # 2 samples: no episode counts
    assert set(m) == set(fr.FIELD_COLUMNS)


def test_empty_sections_read_nan_and_a_dash():
    """A straight level task: all samples in `straight`, the same statistics as the whole
    episode; `curve` and `slope` are NaN (share 0) and read `-` in the field table."""
    errors, mask = ragged(1)
    zeros = np.zeros_like(errors)
    m = fr.field_metrics(errors, mask, zeros, zeros)
    m["header_rms_m"] = float(np.sqrt(np.mean(errors[mask] ** 2)))  # from `policy_metrics`
    assert m["share_straight"] == 1.0 and m["share_curve"] == 0.0 and m["share_slope"] == 0.0
    for statistic, unit in (*fr.STATISTICS, ("rms", "m")):
        assert m[fr.column(statistic, unit, "straight")] == m[fr.column(statistic, unit)]
        for section in ("curve", "slope"):
            assert math.isnan(m[fr.column(statistic, unit, section)])
    rows = section_table({"lqi": m}).splitlines()
    assert rows[0].startswith("| policy | section | samples (%) | mean (cm) |")
    cells = {r.split(" | ")[1]: r.strip("| ").split(" | ") for r in rows[2:]}
    assert list(cells) == ["all", "straight", "curve", "slope"]
    assert cells["curve"][2:] == ["0.0", *[EMPTY_CELL] * 5]
    assert cells["all"][3] == f"{100 * m['header_mean_m']:.2f}"
    assert cells["all"][-1] == f"{m['header_class95_cm']:.0f}"
    assert cells["straight"][2:] == ["100.0", *cells["all"][3:]]


def test_per_episode_values_for_the_episode_table():
    errors, mask = ragged(2)
    curvature = np.where(np.arange(41)[None, :] < 20, 0.0, 0.01).repeat(5, 0)
    values = fr.field_episode_values(errors, mask, curvature, np.zeros_like(errors))
    assert values["samples_straight"] == [19, 19, 19, 6, 0]
    assert values["samples_curve"] == [21, 21, 6, 0, 0]
    e = errors[0][mask[0] & (curvature[0] >= 0.002)]
    assert values["header_sd_curve_m"][0] == pytest.approx(np.std(e), rel=1e-12)
    assert values["header_mean_m"][1] == pytest.approx(np.mean(errors[1][mask[1]]), abs=1e-15)
    assert math.isnan(values["header_sd_m"][4]) and math.isnan(values["header_mean_curve_m"][3])

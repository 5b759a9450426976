"""The evaluation matrix (`agents.matrix`): tasks, generalisation aggregates, one report."""

from __future__ import annotations

import json

import pytest

from agents import matrix
from agents.common.tasks import task_params
from agents.evaluation.policies import PRETRAINED


def test_tasks_cover_both_envs_and_the_generalisation_aggregates():
    assert {"straight_field", "straight_hard", "curved_arc", "curved_s_curve",
            "curved_random"} <= set(matrix.TASKS)
    aggregates = [t for t in matrix.TASKS.values() if "aggregate" in t]
    assert len(aggregates) == 3
    loaded = task_params(**matrix.TASKS["straight_field_loaded_trailer"])
    assert float(loaded.aggregate.m[3]) == 5700.0


def test_the_report_marks_policies_that_do_not_fit(tmp_path):
    """Header RMS per task, then the return and steering rate, and the header RMS of the
    return's leader over the lowest (here the leader by return is 1.1x the lowest)."""
    m = {"header_rms_m": 0.02, "header_rms_acquisition_m": 0.04,
         "header_rms_tracking_m": 0.01, "terminated": 0, "mean_return": 570.0,
         "steering_rate_rms_deg_s": 7.0}
    better = {**m, "header_rms_m": 0.022, "mean_return": 575.0}
    matrix.write_matrix({"straight_field": {"ppo": better, "lqi": m},
                         "curved_arc": {"lqi": m}}, tmp_path)
    table = (tmp_path / "matrix.md").read_text().splitlines()
    assert "| ppo | 2.20 / 4.00 / 1.00 (0) | n/a |" in table
    assert "| ppo | 575.0 / 7.0 | n/a |" in table
    assert table[-1] == "| highest return: its header RMS / the lowest | ppo 1.100x | lqi 1.000x |"
    assert json.loads((tmp_path / "matrix.json").read_text())["metrics"]["curved_arc"] == {"lqi": m}


@pytest.mark.slow
def test_one_report_with_na_where_a_policy_does_not_fit(tmp_path):
    out = tmp_path / "matrix"
    code = matrix.main([f"ppo={PRETRAINED}", "lqi", "--tasks", "straight_field", "curved_arc",
                        "--episodes", "1", "--out", str(out)])
    assert code == 0
    table = (out / "matrix.md").read_text()
    assert "| ppo |" in table and "n/a" in table  # a straight-row model on curved rows
    metrics = json.loads((out / "matrix.json").read_text())["metrics"]
    assert set(metrics["straight_field"]) == {"ppo", "lqi"}
    assert set(metrics["curved_arc"]) == {"lqi"}
    assert (out / "curved_arc" / "report.md").is_file()
    assert matrix.main(["dqn", "--tasks", "straight_field", "--out", str(out)]) == 2

"""The steering front (`agents.front`): the Pareto front and the target of given points."""

from __future__ import annotations

import pytest

from agents.control.fix_aware import FixAwarePolicy
from agents.front import build_parser, front_params, main, pareto, summarise


def _metrics(header: float, rate: float, terminated: int = 0) -> dict[str, float]:
    return {"header_rms_m": header, "header_rms_tracking_m": header,
            "steering_rate_rms_deg_s": rate, "terminated": terminated}


def test_pareto_keeps_the_undominated_points_in_header_order():
    points = {"a": (1.0, 5.0), "b": (2.0, 3.0), "c": (2.5, 3.5), "d": (3.0, 1.0),
              "e": (1.0, 6.0)}
    assert pareto(points) == ["a", "b", "d"]


def test_target_is_against_the_best_classical_header_and_lqi_rate():
    """Best classical header 2.0 cm (mpc), LQI's rate 7 deg/s: the target is <= 1.6 cm at
    <= 7 deg/s; a terminating point neither meets it nor enters the front."""
    metrics = {"lqi": _metrics(0.021, 7.0), "mpc": _metrics(0.020, 4.0),
               "fast": _metrics(0.015, 11.0), "meets": _metrics(0.016, 6.5),
               "smooth": _metrics(0.019, 3.0), "crash": _metrics(0.010, 2.0, terminated=1)}
    summary = summarise(metrics, ["fast", "meets", "smooth", "crash"], ["lqi", "mpc"], {})
    assert summary["best_classical"] == "mpc"
    assert summary["target"] == pytest.approx({"header_rms_m": 0.016,
                                               "steering_rate_rms_deg_s": 7.0})
    assert summary["front"] == ["fast", "meets", "smooth"]
    assert summary["meets_target"] == ["meets"]
    assert summary["agents"]["fast"]["rate_ratio"] == pytest.approx(11.0 / 7.0)
    with pytest.raises(ValueError, match="needs the lqi baseline"):
        summarise(metrics, ["fast"], ["mpc"], {})


def test_bad_input_is_one_error_line(tmp_path, capsys):
    assert main([str(tmp_path / "nowhere"), "--out", str(tmp_path), "--no-progress"]) == 2
    assert capsys.readouterr().err.count("\n") == 1


@pytest.mark.parametrize("faults", [False, True])
def test_gnss_faults_flag_sets_the_fault_process_and_the_fix_quality(faults):
    """`--gnss-faults` turns the fault process on and the fix quality into the observation, as
    `agents.evaluate` does; without it neither."""
    args = build_parser().parse_args(["apg_field", *(["--gnss-faults"] if faults else [])])
    params = front_params(args, "random")
    assert params.observe_fix_quality is faults
    assert (float(params.gnss.float_rate) > 0) is faults
    assert (float(params.gnss.outage_rate) > 0) is faults


def test_baselines_ride_through_faults_on_dead_reckoning_as_in_the_evaluation(
        monkeypatch, tmp_path):
    """Under `--gnss-faults` the front's steering baselines are the fix-aware ones that
    `agents.evaluate` plays; the fixed angle is not wrapped (the policies `main` plays)."""
    import agents.front as front

    played = {}

    def fake_evaluate(policies, params, seeds, progress=True):
        played.update(policies)
        return {"metrics": {name: _metrics(0.02, 5.0) for name in policies}}

    monkeypatch.setattr(front, "evaluate", fake_evaluate)
    for faults in (True, False):
        played.clear()
        assert main(["apg_field", "--baselines", "lqi", "fixed:0", "--episodes", "1",
                     "--out", str(tmp_path), "--no-progress",
                     *(["--gnss-faults"] if faults else [])]) == 0
        assert isinstance(played["lqi"], FixAwarePolicy) is faults
        assert not isinstance(played["fixed:0"], FixAwarePolicy)

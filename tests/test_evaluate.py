"""Evaluation: every output with its documented columns, same episodes for all, clear errors."""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from PIL import Image

from agents.control.baselines import FixedAlpha
from agents.evaluate import build_parser, main
from agents.evaluation.compare import evaluate
from agents.evaluation.metrics import METRIC_COLUMNS, policy_metrics
from agents.evaluation.policies import BASELINE_SPECS, make_baseline, resolve_policies
from agents.evaluation.report import markdown_table
from hemp_env.envs.common import batching
from hemp_env.envs.common.disturbances import episode_aggregate
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.straight import core
from hemp_env.wrappers.vector import keys_from_seeds

SEEDS = [930_000, 930_001, 930_002, 930_003]  # four: one compile for all rollout tests


@pytest.fixture(scope="module")
def short():
    return make_env_params("typical", max_steps=80)


@pytest.fixture(scope="module")
def results(short, tmp_path_factory):
    out = tmp_path_factory.mktemp("evaluation")
    policies = {"straight": FixedAlpha(0.0), "left": FixedAlpha(math.radians(1.0)),
                **resolve_policies(["stanley"], short)}
    return evaluate(policies, short, SEEDS, out, animate=["straight", "stanley"],
                    progress=False, notes=["a note"]), out


def test_all_outputs_are_written_with_the_documented_columns(results):
    res, out = results
    with (out / "metrics.csv").open() as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["policy", *METRIC_COLUMNS]
    assert [r[0] for r in rows[1:]] == ["straight", "left", "stanley"]
    data = json.loads((out / "metrics.json").read_text())
    assert data["seeds"] == SEEDS and data["columns"] == list(METRIC_COLUMNS)
    for name in ("straight", "left", "stanley"):
        assert set(data["metrics"][name]) == set(METRIC_COLUMNS)
        assert data["episodes"][name]["seed"] == SEEDS
    report = (out / "report.md").read_text()
    assert "| policy | header RMS (cm) |" in report and "a note" in report
    assert "| policy | section | samples (%) |" in report
    # straight rows: the curve section is empty and says so
    assert "| stanley | curve | 0.0 | - | - | - | - | - |" in report
    assert data["field_report"]["slope_angle_deg"] == pytest.approx(2.0)
    assert "header_class95_cm" in data["episodes"]["stanley"]
    for name in ("lateral_error.png", "trajectories.png"):
        with Image.open(out / name) as image:
            assert image.size[0] > 500 and np.asarray(image.convert("L")).std() > 5
    for name in ("episode_straight.gif", "episode_stanley.gif"):
        with Image.open(out / name) as image:
            assert image.n_frames > 20
    assert not (out / "episode_left.gif").exists()


def test_every_policy_meets_the_same_episodes(results):
    res, _ = results
    batches = res["batches"]
    first = {name: b.physics[:, 0] for name, b in batches.items()}
    np.testing.assert_array_equal(first["straight"], first["left"])
    np.testing.assert_array_equal(first["straight"], first["stanley"])
    # steering left moves the aggregate left of where the straight wheels take it
    assert np.all(batches["left"].lateral_offset[:, -1] > batches["straight"].lateral_offset[:, -1])


def test_metrics_of_hand_made_episodes(results):
    """`policy_metrics` on the recorded batch with hand-made samples whose statistics are known:
    three full episodes of 80 steps with header errors of +-0.1 m, one ended (corridor) after
    40 steps at 0.3 m; the reset samples (t = 0) and the samples after the end carry huge
    values that must not count. Header RMS sqrt((240 x 0.01 + 40 x 0.09) / 280) = 0.14639 m,
    p95 and max 0.3 m; 0.15 m per step travelled and 9, 10, 11, 12 kJ per metre of traction
    energy: 10.5 kJ/m, 10.5 m on average; steering at 1 deg/s; reward 0.5 per step."""
    res, _ = results
    batch = res["batches"]["stanley"]
    # the report uses the recording (8 s episodes: no tracking samples, NaN in both)
    assert json.dumps(res["metrics"]["stanley"]) == json.dumps(policy_metrics(batch))
    n, samples = batch.header_error.shape
    assert (n, samples) == (4, 81)
    length = np.array([80, 80, 80, 40])
    t = np.arange(samples)
    valid = t[None, :] <= length[:, None]
    after = ~valid
    header = np.where(t % 2 == 0, 0.1, -0.1)[None].repeat(n, 0)
    header[3] = 0.3
    header[:, 0] = 5.0
    header[after] = 9.0
    travelled = 0.15 * np.minimum(t[None, :], length[:, None])  # held after the end
    energy = 1000.0 * np.array([9.0, 10.0, 11.0, 12.0])[:, None] * travelled
    energy[after] = 1e9
    reward = np.where(valid & (t[None, :] > 0), 0.5, 0.0)
    steering = np.radians(1.0) * 0.1 * t[None, :].repeat(n, 0)
    steering[after] = 1.0
    made = dataclasses.replace(
        batch, length=length, valid=valid, terminated=length < 80,
        cause=np.array(["none", "none", "none", "corridor"]), header_error=header,
        lateral_offset=np.where(t == 0, 3.0, -0.02)[None].repeat(n, 0),
        heading=np.where(t == 0, 1.0, np.radians(0.5))[None].repeat(n, 0),
        x1=5.0 + travelled, traction_energy=energy, reward=reward, steering_angle=steering)
    m = policy_metrics(made)
    assert m["header_rms_m"] == pytest.approx(math.sqrt(6.0 / 280.0), rel=1e-12)
    assert m["header_p95_m"] == pytest.approx(0.3, rel=1e-12)
    assert m["header_max_m"] == pytest.approx(0.3, rel=1e-12)
    assert m["tractor_rms_m"] == pytest.approx(0.02, rel=1e-12)
    assert m["tractor_max_m"] == pytest.approx(0.02, rel=1e-12)
    assert m["heading_rms_deg"] == pytest.approx(0.5, rel=1e-12)
    assert m["steering_rate_rms_deg_s"] == pytest.approx(1.0, rel=1e-9)
    assert m["energy_kj_per_m"] == pytest.approx(10.5, rel=1e-12)
    assert m["distance_m"] == pytest.approx(10.5, rel=1e-12)
    assert m["mean_return"] == pytest.approx(35.0, rel=1e-12)
    assert m["terminated"] == 1 and m["termination_causes"] == "corridor:1"
    assert m["episodes"] == 4


def test_the_recorded_slope_is_the_one_the_next_step_holds(short, results):
    """`EpisodeBatch.slope` is the field's cross-slope at the tractor's x1 (what `core.advance`
    passes to `field_conditions`), and the samples beyond 2 deg form the slope section."""
    from agents.evaluation.field_report import SLOPE_ANGLE
    from hemp_env.envs.common.disturbances import cross_slope

    res, _ = results
    batch = res["batches"]["stanley"]
    words = keys_from_seeds(SEEDS, np.random.default_rng(0), None)
    for i in (0, 3):
        _, _, reset_key = batching.split_keys(jax.random.wrap_key_data(jnp.asarray(words[i])))
        _, state = core.reset(reset_key, short)
        for t in (0, 40, 80):
            expected = cross_slope(short.disturbance, state.field, batch.physics[i, t, 0])
            assert batch.slope[i, t] == pytest.approx(float(expected), rel=1e-12, abs=1e-15)
    assert np.all(batch.row_curvature == 0.0)
    steps = batch.valid & (np.arange(batch.valid.shape[1]) > 0)
    on_slope = np.abs(batch.slope[steps]) > SLOPE_ANGLE
    m = res["metrics"]["stanley"]
    assert m["share_slope"] == pytest.approx(on_slope.mean(), rel=1e-12)
    assert m["share_straight"] == pytest.approx(1.0 - on_slope.mean(), rel=1e-12)
    assert m["share_curve"] == 0.0 and math.isnan(m["header_sd_curve_m"])


def test_field_statistics_of_a_made_batch(results):
    """Header errors of +0.1 m on a curve (kappa 0.01 1/m) for t <= 40, -0.02 m on a level
    straight after, and a 3 deg slope in the last episode after t = 60 (-0.02 m there): the
    section statistics are those of these values; the per-episode SD of the three full
    episodes is that of 40 x 0.1 and 40 x -0.02 (0.06 m), of the last (40 + 20 + 20) the same."""
    res, _ = results
    batch = res["batches"]["stanley"]
    t = np.arange(batch.header_error.shape[1])
    header = np.where(t <= 40, 0.1, -0.02)[None].repeat(4, 0)
    curvature = np.where(t <= 40, 0.01, 0.0)[None].repeat(4, 0)
    slope = np.zeros_like(header)
    slope[3, 61:] = math.radians(3.0)
    made = dataclasses.replace(batch, header_error=header, row_curvature=curvature, slope=slope)
    m = policy_metrics(made)
    assert m["share_curve"] == pytest.approx(0.5) and m["share_slope"] == pytest.approx(20 / 320)
    assert m["header_mean_curve_m"] == pytest.approx(0.1) and m["header_sd_curve_m"] < 1e-12
    assert m["header_rms_straight_m"] == pytest.approx(0.02)
    assert m["header_class95_slope_cm"] == 2.0 and m["header_class95_curve_cm"] == 10.0
    assert m["header_mean_m"] == pytest.approx(0.04)
    assert m["header_sd_median_m"] == pytest.approx(0.06)
    assert m["header_sd_m"] == pytest.approx(0.06)
    assert m["header_class95_cm"] == 10.0
    assert m["header_rms_m"] ** 2 == pytest.approx(m["header_mean_m"] ** 2 + 0.06**2)


def test_header_rms_is_split_into_acquisition_and_tracking(results, monkeypatch):
    """With a 4 s acquisition: header errors of 0.2 m up to 4 s and 0.05 m after give those
    RMS values in the two columns (the episode that ended at 4 s counts only in the first)."""
    import agents.evaluation.metrics as metrics_module

    monkeypatch.setattr(metrics_module, "ACQUISITION_TIME", 4.0)
    res, _ = results
    batch = res["batches"]["stanley"]
    length = np.array([80, 80, 80, 40])
    t = np.arange(batch.header_error.shape[1])
    valid = t[None, :] <= length[:, None]
    header = np.where(t <= 40, 0.2, 0.05)[None].repeat(4, 0)
    header[:, 0] = 5.0
    header[~valid] = 9.0
    made = dataclasses.replace(batch, length=length, valid=valid, terminated=length < 80,
                               cause=np.array(["none", "none", "none", "corridor"]),
                               header_error=header)
    m = policy_metrics(made)
    assert m["header_rms_acquisition_m"] == pytest.approx(0.2, rel=1e-12)
    assert m["header_rms_tracking_m"] == pytest.approx(0.05, rel=1e-12)


def drawn_resistance(params, seeds) -> float:
    """Mean over the episodes of f_r (m1 + ... + m4) g + B (p0 + p1 v) at 1.54 m/s, with each
    episode's aggregate as drawn at its reset (the parameter ranges of `typical`)."""
    words = keys_from_seeds(list(seeds), np.random.default_rng(0), None)
    total = 0.0
    for data in words:
        _, _, reset_key = batching.split_keys(jax.random.wrap_key_data(jnp.asarray(data)))
        _, state = core.reset(reset_key, params)
        p = episode_aggregate(params.aggregate, params.disturbance, state.field, 0.0)
        weight = float(np.sum(np.asarray(p.m))) * float(p.gravity)
        total += (float(p.rolling_resistance) * weight
                  + float(p.working_width) * (float(p.stalk_p0) + float(p.stalk_p1) * 1.54))
    return total / len(words)


def test_traction_energy_per_metre_is_the_resistance_of_the_aggregate(short, results):
    """Independent value: the driven axle pulls against the rolling resistance of all axles,
    f_r (m1 + ... + m4) g, and the stalk draft B (p0 + p1 v) at the working speed of 1.54 m/s:
    9.60 kN (9.60 kJ/m) for the default aggregate; 10.52 kN on average over these four
    episodes' drawn aggregates (heavier trailers and higher rolling resistance drawn from the
    ranges). Tolerance 2.5 %: the stalk density and the slope vary along the row, the trailer
    fills; the mean of these four 8 s episodes is measured 1.6 % below."""
    res, _ = results
    p = short.aggregate
    weight = float(np.sum(np.asarray(p.m))) * float(p.gravity)
    force = (float(p.rolling_resistance) * weight
             + float(p.working_width) * (float(p.stalk_p0) + float(p.stalk_p1) * 1.54))
    assert force == pytest.approx(9595.5, rel=1e-4)
    drawn = drawn_resistance(short, SEEDS)
    assert res["metrics"]["stanley"]["energy_kj_per_m"] == pytest.approx(drawn / 1000.0,
                                                                        rel=0.025)


def test_terminations_are_counted_with_their_cause():
    params = make_env_params("nominal", max_steps=300, corridor_half_width=0.2)
    res = evaluate({"hard left": FixedAlpha(math.radians(5.0))}, params, [0, 1, 2, 3],
                   progress=False)
    m = res["metrics"]["hard left"]
    assert m["terminated"] == 4 and m["termination_causes"] == "corridor:4"
    assert "4 (corridor:4)" in markdown_table(res["metrics"])
    assert m["tractor_max_m"] >= 0.2 and res["batches"]["hard left"].length.max() < 300


def test_policy_specs_and_their_errors(short, tmp_path):
    assert isinstance(make_baseline("fixed:-0.5", short), FixedAlpha)
    # the strongest classical designs are in the default set: offset-free MPC, tuned LQI
    assert {"lqi_tuned", "mpc_of"} <= set(BASELINE_SPECS)
    offset_free = make_baseline("mpc_of", short)
    assert offset_free.offset_free and not offset_free.integral
    assert not make_baseline("mpc", short).offset_free
    assert make_baseline("lqi_tuned", short).integral
    named = resolve_policies(["zero=fixed:0", "fixed:1.5"], short)
    assert list(named) == ["zero", "fixed 1.500 deg"]
    with pytest.raises(ValueError, match="unknown policy 'dqn'"):
        make_baseline("dqn", short)
    with pytest.raises(ValueError, match="fixed:DEGREES"):
        make_baseline("fixed:left", short)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        resolve_policies([str(tmp_path / "no_run")], short)
    with pytest.raises(ValueError, match="unique"):
        resolve_policies(["fixed:0", "fixed:0"], short)
    with pytest.raises(ValueError, match="episode seeds"):
        evaluate({"a": FixedAlpha(0.0)}, short, [], progress=False)


def test_command_line_reports_bad_input(capsys, tmp_path):
    assert main(["dqn", "--out", str(tmp_path)]) == 2
    assert "unknown policy 'dqn'" in capsys.readouterr().err
    assert main(["lqi", "--terms-off", "sensor_nois", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "'sensor_nois'" in err and "sensor_noise" in err
    assert "--episodes" in build_parser().format_help()


def test_terms_off_switch_off_only_those_terms(monkeypatch):
    """`evaluate_specs(terms_off=...)` plays the scenario with those terms at zero and the
    others as they are."""
    from agents.evaluation import compare
    from hemp_env.envs.common.disturbances import TERMS

    seen = {}
    monkeypatch.setattr(compare, "evaluate", lambda policies, params, *a, **k: seen.update(
        params=params))
    compare.evaluate_specs(["lqi"], episodes=1, terms_off=["sensor_noise", "slope"])
    off, full = seen["params"].disturbance, make_env_params("typical").disturbance
    for term, names in TERMS.items():
        for name in names:
            expected = 0.0 if term in ("sensor_noise", "slope") else np.asarray(
                getattr(full, name))
            np.testing.assert_array_equal(np.asarray(getattr(off, name)), expected, name)


def test_start_scale_scales_only_the_initial_perturbation(monkeypatch, capsys, tmp_path):
    """`evaluate_specs(start_scale=2)` plays the scenario with twice its start offsets' std and
    every other amplitude as it is; a negative scale is one error line."""
    from agents.evaluation import compare
    from hemp_env.envs.common.disturbances import TERMS

    seen = {}
    monkeypatch.setattr(compare, "evaluate", lambda policies, params, *a, **k: seen.update(
        params=params, notes=a[-1]))
    compare.evaluate_specs(["lqi"], episodes=1, start_scale=2.0)
    scaled, full = seen["params"].disturbance, make_env_params("typical").disturbance
    for term, names in TERMS.items():
        for name in names:
            factor = 2.0 if term == "initial_perturbation" else 1.0
            np.testing.assert_allclose(np.asarray(getattr(scaled, name)),
                                       factor * np.asarray(getattr(full, name)), err_msg=name)
    assert any("scaled by 2" in note for note in seen["notes"])
    assert main(["lqi", "--initial-perturbation", "-1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "scale must be finite and >= 0" in err
    # the old flag name still parses, to the same setting, and says which to use
    args = build_parser().parse_args(["lqi", "--start-scale", "2"])
    assert args.initial_perturbation == 2.0
    assert "use --initial-perturbation" in capsys.readouterr().err


def test_command_line_names_its_task_and_leaves_no_stale_report(capsys, tmp_path, monkeypatch):
    """The first line names the policies, task, scenario, faults and episodes; a re-used
    `--out` loses the former report's files (said), keeps other files, and the last line
    lists only the files really written."""
    from agents import evaluate as command

    def fake_evaluate(specs, *args, **kwargs):
        out = tmp_path / "out"
        (out / "report.md").write_text("report")
        (out / "metrics.json").write_text("{}")
        return {"table": "", "section_table": "", "wall_time_s": 1.0}

    monkeypatch.setattr(command, "evaluate_specs", fake_evaluate)
    out = tmp_path / "out"
    out.mkdir()
    (out / "episode_former.gif").write_bytes(b"GIF")
    (out / "notes.txt").write_text("mine")
    assert command.main(["lqi", "fixed:0", "--episodes", "3", "--out", str(out),
                         "--gnss-faults"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0] == ("evaluating 2 policies (lqi, fixed:0) on HempHarvesterStraight-v2, "
                        "scenario typical, GNSS faults on, 3 held-out episodes from seed 1000000")
    assert lines[1] == f"cleared 1 files of a former report in {out}/"
    assert lines[-1] == f"wrote {out}/ (metrics.json, report.md) in 1 s"
    assert not (out / "episode_former.gif").exists() and (out / "notes.txt").is_file()


def test_the_field_task_prints_its_coverage_table_first(capsys, tmp_path, monkeypatch):
    from agents import evaluate as command

    monkeypatch.setattr(command, "evaluate_specs", lambda *a, **k: {
        "table": "ROWS", "section_table": "SECTIONS", "field_table": "COVERAGE",
        "wall_time_s": 1.0})
    assert command.main(["lqi", "--env-id", "HempHarvesterField-v2", "--episodes", "1",
                         "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "field rectangle, 2 passes per episode" in out.splitlines()[0]
    assert out.index("COVERAGE") < out.index("ROWS") < out.index("SECTIONS")


def test_a_long_episode_is_animated_in_at_most_max_frames(results, monkeypatch):
    """An episode of 81 samples with `MAX_FRAMES` 10 is shown every 9th step (10 frames and
    its last), and every frame beats the watchdog (a whole field renders without a stall)."""
    from agents.evaluation import plots

    beats = []
    monkeypatch.setattr(plots, "MAX_FRAMES", 10)
    monkeypatch.setattr("agents.common.watchdog.beat", lambda: beats.append(1))
    batch = results[0]["batches"]["stanley"]
    frames = plots.episode_frames(batch, 0)
    n = int(batch.length[0]) + 1
    assert len(frames) == len(range(0, n, math.ceil(n / 10))) + ((n - 1) % 9 != 0)
    assert len(frames) <= 11 and len(beats) == len(frames)

"""Evaluation: every output with its documented columns, same episodes for all, clear errors."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from PIL import Image

from agents.baselines import FixedAlpha
from agents.evaluate import (
    build_parser,
    evaluate,
    main,
    make_baseline,
    markdown_table,
    resolve_policies,
)
from agents.metrics import METRIC_COLUMNS
from hemp_env.envs.env_params import make_env_params

SEEDS = [930_000, 930_001, 930_002, 930_003]  # four: one compile for all rollout tests


@pytest.fixture(scope="module")
def short():
    return make_env_params("field", max_steps=80)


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
    assert "| policy | header RMS (m) |" in report and "a note" in report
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


def test_metrics_agree_with_the_recorded_steps(results):
    res, _ = results
    batch = res["batches"]["stanley"]
    m = res["metrics"]["stanley"]
    errors = batch.header_error[:, 1:]
    assert m["header_rms_m"] == pytest.approx(np.sqrt(np.mean(errors**2)))
    assert m["header_max_m"] == pytest.approx(np.max(np.abs(errors)))
    assert m["episodes"] == len(SEEDS) and m["terminated"] == 0
    distance = batch.x1[:, -1] - batch.x1[:, 0]
    energy = batch.traction_energy[:, -1] / 1000.0 / distance
    assert m["energy_kj_per_m"] == pytest.approx(np.mean(energy))
    assert 0.5 < m["energy_kj_per_m"] < 50.0
    assert m["mean_return"] == pytest.approx(np.mean(batch.reward.sum(axis=1)))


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
    named = resolve_policies(["zero=fixed:0", "fixed:1.5"], short)
    assert list(named) == ["zero", "fixed 1.500 deg"]
    with pytest.raises(ValueError, match="unknown policy 'mpc'"):
        make_baseline("mpc", short)
    with pytest.raises(ValueError, match="fixed:DEGREES"):
        make_baseline("fixed:left", short)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        resolve_policies([str(tmp_path / "no_run")], short)
    with pytest.raises(ValueError, match="unique"):
        resolve_policies(["fixed:0", "fixed:0"], short)
    with pytest.raises(ValueError, match="episode seeds"):
        evaluate({"a": FixedAlpha(0.0)}, short, [], progress=False)


def test_command_line_reports_bad_input(capsys, tmp_path):
    assert main(["mpc", "--out", str(tmp_path)]) == 2
    assert "unknown policy 'mpc'" in capsys.readouterr().err
    assert "--episodes" in build_parser().format_help()

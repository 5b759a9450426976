"""Command line: an end-to-end sweep from a parameter file, and clear errors for bad input."""

import json

import numpy as np
import pytest

from hemp_env import AggregateParams
from hemp_env.analysis.cli import main
from hemp_env.analysis.design import flatten
from hemp_env.analysis.sensitivity import METRICS
from hemp_env.analysis.sweep import evaluate_points
from hemp_env.physics.operating_point import OperatingPoint


@pytest.mark.slow  # 17-20 s; the default run keeps the suite under 10 minutes
def test_sweep_command_reads_a_parameter_file(tmp_path, capsys):
    """End to end: parameter file in, tables and figures out, numbers equal to the library's.
    `--chunk 8` reuses the batch shape compiled by the sweep tests."""
    p = AggregateParams.default().replace(header_offset=0.8)
    path = p.save(tmp_path / "machine.toml")
    out = tmp_path / "out"
    argv = ["sweep", "--params", str(path), "--out", str(out), "--x", "harvester_axle:2.8:3.0:2",
            "--y", "trailer_axle:3.0:3.2:2", "--metrics", "decay_rate", "--chunk", "8",
            "--quiet"]
    assert main(argv) == 0
    stem = out / "sweep_harvester_axle_trailer_axle"
    table = json.loads(stem.with_suffix(".json").read_text())
    assert (out / "sweep_harvester_axle_trailer_axle_decay_rate.png").stat().st_size > 10_000
    assert stem.with_suffix(".md").read_text().startswith("# Stability map")
    point = p.replace(harvester_axle=3.0, trailer_axle=3.0)
    expected = evaluate_points(np.asarray(flatten(point, OperatingPoint()))[None], 8)
    assert table["metrics"]["decay_rate"][0][1] == pytest.approx(
        float(expected.metrics[0, METRICS.index("decay_rate")]), rel=1e-12)
    assert "Stability map" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["sweep", "--x", "hitch_length:1:2:3", "--y", "speed:1:2:2"], "unknown design variable"),
    (["sweep"], "needs --x and --y"),
    (["sweep", "--x", "a[1]:2:3:3", "--y", "speed:1:2:2", "--metrics", "cost"],
     "unknown metric"),
    (["optimize", "--vary", "harvester_axle:2.0:2.5"], "outside its bounds"),
    (["optimize", "--vary", "speed:1:2"], "not designable"),
    (["sensitivity", "--rank", "settling"], "unknown metric"),
    (["trim", "--params", "missing.toml"], "not found"),
])
def test_bad_input_gives_a_clear_error(argv, message, capsys, tmp_path):
    assert main([*argv, "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


def test_unknown_parameter_in_file(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text("wheel_base = 2.4\n")
    assert main(["trim", "--params", str(path), "--out", str(tmp_path)]) == 2
    assert "unknown parameter" in capsys.readouterr().err


def test_malformed_range_is_rejected_by_the_parser(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["sweep", "--x", "a[1]:3:2:4", "--y", "speed:1:2:2"])
    assert exc.value.code == 2
    assert "LO < HI" in capsys.readouterr().err

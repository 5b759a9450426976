"""Command line: an end-to-end trim from a parameter file, and clear errors for bad input."""

import json

import numpy as np
import pytest

from hemp_env import AggregateParams
from hemp_env.analysis.cli import main
from hemp_env.analysis.design import OperatingPoint, flatten
from hemp_env.analysis.sensitivity import metrics_jacobian


def test_trim_command_reads_a_parameter_file(tmp_path, capsys):
    p = AggregateParams.default().replace(header_offset=0.8)
    path = p.save(tmp_path / "machine.toml")
    out = tmp_path / "out"
    assert main(["trim", "--params", str(path), "--out", str(out), "--speed", "1.5"]) == 0
    table = json.loads((out / "trim.json").read_text())
    assert (out / "trim.md").read_text().startswith("# Trim")
    _, _, trim, _, _ = metrics_jacobian(flatten(p, OperatingPoint()))
    assert table["alpha_deg"] == pytest.approx(np.degrees(float(trim[4])), abs=1e-9)
    assert "alpha_deg" in capsys.readouterr().out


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

"""One trim, one linearisation, one RK4 and one RKC2: the results they replaced stay the same.

`tests/data/unification_reference.json` was recorded from the code before the package had a
single trim solver and linearisation (the agents and the analysis each had their own): the LQR
trim, the discrete and continuous linear models, the LQR and LQI gains of the `typical`, `nominal`
and RK4 env params, and the JSON outputs of `python -m hemp_env.analysis trim` and `stability`
(default, `--hold-drive`, and 2 deg of cross-slope at 2 m/s). Every number must agree to 1e-6
relative, or absolutely to 1e-6 of the largest entry of its array or 1e-9 (SI units) for
entries near zero (the heading eigenvalue, exactly 0 in theory, is round-off). The
agents' part was recorded with JAX's default float32 parameters (the LQR design converts them to
float64), so the env params are built in float32 here too. The reference predates the present
force laws and defaults: the comparison runs on that parameter set (`LEGACY`: bore torque law,
no tyre lag, no load transfer, the former masses) and the former env integrator (RKC2).

The discrete model and the gains were recorded with the former actuator (the steering angle
updated once per integration substep and held over it); the env now integrates the actuator
with the physics, so the discrete model is the exact zero-order hold of the recorded continuous
model, and the gains are the Riccati solution on it: those are checked against the recorded
`A_c, B_c` instead of the recorded `A, B, K`.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np
import pytest

from agents.control.lqr import (
    LQI_WEIGHT,
    LQRPolicy,
    design_lqr,
    discretise,
    linearise,
    straight_trim,
)
from hemp_env import AggregateParams
from hemp_env.analysis.cli import main
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.physics.params import FORMER_DEFAULTS

REFERENCE = json.loads((Path(__file__).parent / "data" / "unification_reference.json")
                       .read_text())
TOLERANCE = 1e-6
FLOOR = 1e-9
LEGACY = FORMER_DEFAULTS
"""The parameter values the reference was recorded with, where today's defaults differ."""


NEW_KEYS = "alpha_sensitivity_deg_per_unit"
"""The one table that may have more entries than the reference: one per design variable, and
parameters were added since."""


def assert_same(got, want, where: str = "") -> None:
    """Numbers equal to TOLERANCE in nested dicts/lists; other leaves equal."""
    if isinstance(want, dict):
        if where.endswith(NEW_KEYS):
            assert set(want) <= set(got), where
        else:
            assert sorted(got) == sorted(want), where
        for key in want:
            assert_same(got[key], want[key], f"{where}.{key}")
    elif isinstance(want, list) and want and isinstance(want[0], (list, float, int)) and not (
            any(isinstance(w, (dict, str)) for w in want)):
        got_array, want_array = np.asarray(got, float), np.asarray(want, float)
        assert got_array.shape == want_array.shape, where
        scale = max(float(np.max(np.abs(want_array))), 1e-300)
        np.testing.assert_allclose(got_array, want_array, rtol=TOLERANCE,
                                   atol=max(TOLERANCE * scale, FLOOR), err_msg=where)
    elif isinstance(want, list):
        assert len(got) == len(want), where
        for k, (g, w) in enumerate(zip(got, want, strict=True)):
            assert_same(g, w, f"{where}[{k}]")
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=TOLERANCE, abs=FLOOR), where
    else:
        assert got == want, where


def float32_params(scenario: str, integrator: str = "rkc2"):
    with jax.enable_x64(False):
        return make_env_params(scenario, aggregate=LEGACY, integrator=integrator)


@pytest.mark.parametrize("scenario", ["field", "nominal"])
def test_trim_linear_model_and_gains_are_unchanged(scenario):
    want = REFERENCE[scenario]
    params = float32_params(scenario)
    trim = straight_trim(params.aggregate)
    assert_same({"beta": trim.beta.tolist(), "alpha": trim.alpha, "speed": trim.speed,
                 "y1": trim.y1}, want["trim"], "trim")
    model = linearise(params)
    for name in ("A_c", "B_c", "header_row"):
        assert_same(np.asarray(getattr(model, name)).tolist(), want[name], name)
    A, B = discretise(np.asarray(want["A_c"]), np.asarray(want["B_c"]), model.dt)
    assert_same(model.A.tolist(), A.tolist(), "A")
    assert_same(model.B.tolist(), B.tolist(), "B")
    recorded = model._replace(A=A, B=B)
    for weight, name in ((0.0, "K_lqr"), (LQI_WEIGHT, "K_lqi")):
        policy = LQRPolicy(params, integral_weight=weight)
        expected = design_lqr(recorded, policy.weights).K
        assert_same(policy.K.tolist(), expected.reshape(-1).tolist(), name)


def test_rk4_env_linear_model_is_the_held_continuous_model():
    """The RK4 env's model is the same continuous model, held over the control step."""
    params = float32_params("field", integrator="rk4")
    want = REFERENCE["field"]
    A, _ = discretise(np.asarray(want["A_c"]), np.asarray(want["B_c"]), params.ctrl_dt)
    assert_same(linearise(params).A.tolist(), A.tolist(), "A")


@pytest.mark.parametrize("case", [pytest.param("trim", marks=pytest.mark.slow),
                                  pytest.param("stability", marks=pytest.mark.slow),
                                  pytest.param("trim_hold", marks=pytest.mark.slow),
                                  pytest.param("stability_slope", marks=pytest.mark.slow)])
def test_analysis_cli_outputs_are_unchanged(case, tmp_path):
    want = REFERENCE["cli"][case]
    command = want["args"][0]
    legacy = AggregateParams.default().replace(**LEGACY).save(tmp_path / "legacy.toml")
    assert main([*want["args"], "--params", str(legacy), "--out", str(tmp_path),
                 "--quiet"]) == 0
    got = json.loads((tmp_path / f"{command}.json").read_text())
    assert_same(got, want["json"], case)

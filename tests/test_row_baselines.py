"""Classical controllers on curved rows (HempHarvesterCurved-v2): the kinematic steady turn they use
as feed-forward, their tracking on an arc, and `agents.evaluate --env-id HempHarvesterCurved-v2`."""

from __future__ import annotations

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest
from test_row_env import kinematic_header_error

from agents import evaluate
from agents.common.tasks import task_params
from agents.control.baselines import PurePursuit, Stanley
from agents.control.lqr import LQRPolicy
from agents.control.row_reference import line_curvature, steady_turn
from agents.evaluation.policies import PRETRAINED, resolve_policies
from agents.evaluation.rollout import run_episodes
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.curved.params import make_row_env_params
from hemp_env.physics.kinematics import axle_points


@pytest.mark.parametrize("radius", [15.0, 40.0, -25.0, -60.0])
def test_steady_turn_puts_every_axle_on_a_rolling_circle(radius):
    """The steady turn's configuration (C1 on its line's circle, headings from the heading and
    joint angles) has every axle's radius from the turning centre perpendicular to its body
    (no tyre slips), and its header error is the tests' kinematic off-tracking."""
    p = make_env_params("nominal").aggregate
    kappa_row = 1.0 / radius
    kappa = float(line_curvature(kappa_row, float(p.header_offset)))
    turn = steady_turn(p, kappa)
    np.testing.assert_allclose(turn.header_error[0], kinematic_header_error(p, radius)[0],
                               atol=1e-9)
    # C1 at the origin on a circle about (0, 1 / kappa) (tangent +x); heading to the tangent
    beta1 = float(turn.heading[0])
    betas = beta1 - np.concatenate([[0.0], np.cumsum(turn.joints[0])])
    q = jnp.asarray(np.concatenate([[0.0, 0.0], betas]))
    centre = np.array([0.0, 1.0 / kappa])
    axles = np.asarray(axle_points(p, q))
    for body, axle in ((0, 1), (1, 2), (2, 3), (3, 4)):
        radial = axles[axle] - centre
        forward = np.array([math.cos(betas[body]), math.sin(betas[body])])
        assert abs(radial @ forward) < 1e-9 * np.linalg.norm(radial) + 1e-12
    # the front wheels, turned by alpha, roll on their circle too
    front = axles[0] - centre
    wheel = beta1 + float(turn.alpha[0])
    assert abs(front @ np.array([math.cos(wheel), math.sin(wheel)])) < 1e-9 * np.linalg.norm(
        front)


def test_steady_turn_header_error_is_exact_in_float32_and_smooth_on_a_straight_row():
    """The header's offset on the steady turn is taken from the chain's squared-radius gap, not
    as a difference of two radii: in float32 (the JAX law the learners train through and the
    exported graph) it is within 1e-6 m of float64 from the straightest bend (1e-7 1/m) to the
    tightest (0.2 1/m), both ways, and its gradient is finite on a straight row."""
    import jax

    p = make_env_params("nominal").aggregate
    bends = np.logspace(-7, np.log10(0.2), 200)
    kappa = np.concatenate([-bends[::-1], [0.0], bends])
    exact = steady_turn(p, kappa).header_error
    with jax.enable_x64(False):  # the tests run in float64: here as the learners do
        single = steady_turn(p, jnp.asarray(kappa, jnp.float32), jnp).header_error
        assert single.dtype == jnp.float32
        slope = jax.grad(lambda k: steady_turn(p, k, jnp).header_error.sum())(jnp.zeros(2))
    assert np.abs(np.asarray(single) - exact).max() < 1e-6
    assert np.abs(exact).max() > 0.5  # tight turns are among them
    assert np.all(np.isfinite(np.asarray(slope)))


def test_baselines_follow_an_arc_with_the_header_on_the_row():
    """Nominal arc of 40 m: the header-aware laws and LQI keep the header within a few cm and
    stay in the corridor; the tractor-line Stanley keeps the tractor near its line (tyre slip
    leaves a few cm), so its header runs off by more than the kinematic off-tracking."""
    params = make_row_env_params("arc:40", "nominal", episode_duration=40.0)
    seeds = [0, 1]
    p = params.env.aggregate
    off_tracking = float(steady_turn(p, line_curvature(1 / 40, float(p.header_offset)))
                         .header_error[0])
    results = {}
    for name, policy in {"lqi": LQRPolicy(params, integral_weight=1.0),
                         "stanley_header": Stanley(params, "header"),
                         "pure_pursuit_header": PurePursuit(params, "header"),
                         "stanley": Stanley(params, "tractor")}.items():
        batch = run_episodes(policy, params, seeds)
        assert not batch.terminated.any(), name
        # recorded per sample: the arc's curvature at the header, no slope in `nominal`
        np.testing.assert_allclose(batch.row_curvature[batch.valid], 1 / 40, rtol=1e-6)
        assert np.all(batch.slope == 0.0)
        late = batch.valid & (np.arange(batch.valid.shape[1]) > 250)  # the last 15 s
        results[name] = (np.sqrt(np.mean(batch.header_error[late] ** 2)),
                         np.sqrt(np.mean(batch.lateral_offset[late] ** 2)))
    assert results["lqi"][0] < 0.01
    assert results["stanley_header"][0] < 0.03 and results["pure_pursuit_header"][0] < 0.03
    header, tractor = results["stanley"]
    assert tractor < 0.05 and header > off_tracking > 0.08


def test_straight_row_observations_give_the_straight_row_laws():
    """On the straight row's params (no preview) the row-aware code paths reduce to the
    straight-row laws: a curved-row observation of a straight row gives the same actions as its
    first 17 entries."""
    curved = make_row_env_params("straight", "typical")
    straight = curved.env
    rng = np.random.default_rng(0)
    obs = np.zeros((16, 24))
    obs[:, :17] = 0.02 * rng.standard_normal((16, 17))
    obs[:, 13] = 1.5
    for make in (lambda p: LQRPolicy(p), lambda p: Stanley(p, "header"),
                 lambda p: PurePursuit(p, "tractor")):
        a0, _ = make(straight).predict(obs[:, :17])
        a1, _ = make(curved).predict(obs)
        np.testing.assert_allclose(a1, a0, atol=1e-7)


@pytest.mark.slow
def test_evaluate_cli_on_a_row(tmp_path):
    out = tmp_path / "eval"
    code = evaluate.main(["lqi", "stanley_header", "--env-id", "HempHarvesterCurved-v2", "--row",
                          "s_curve", "--episodes", "1", "--out", str(out), "--no-progress",
                          "--animate", "lqi"])
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())["metrics"]
    assert set(metrics) == {"lqi", "stanley_header"}
    assert metrics["lqi"]["terminated"] == 0
    assert "row `s_curve`" in (out / "report.md").read_text()
    assert (out / "episode_lqi.gif").stat().st_size > 1000
    assert evaluate.main(["lqi", "--env-id", "HempHarvesterCurved-v2", "--row", "spiral",
                          "--episodes", "1", "--out", str(out), "--no-progress"]) == 2


def test_a_straight_row_model_is_refused_on_curved_rows():
    with pytest.raises(ValueError, match="HempHarvesterStraight-v2.*not 'HempHarvesterCurved-v2'"):
        resolve_policies([str(PRETRAINED)], task_params("HempHarvesterCurved-v2"))

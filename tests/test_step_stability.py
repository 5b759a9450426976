"""The env's largest stable step against the spectrum of the linearised model (float64)."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from hemp_env.analysis.step_stability import largest_stable_step, spectrum, stable_at
from hemp_env.envs.common.disturbances import episode_aggregate
from hemp_env.envs.common.env_params import make_env_params, max_sim_dt, tyre_stiffness_ratio
from hemp_env.envs.straight.core import reset_state
from hemp_env.physics.params import AggregateParams


def test_largest_stable_step_on_known_spectra():
    """A real eigenvalue -10/s: RK4 to 0.2785 s; a zero one (neutral) never limits; a
    growing mode is allowed to grow at its own rate."""
    assert largest_stable_step(np.array([-10.0]), "rk4") == pytest.approx(0.2785, rel=1e-3)
    assert largest_stable_step(np.array([0.0, -1.0]), "rk4", upper=3.0) == pytest.approx(
        2.785, rel=1e-3)
    assert stable_at(np.array([0.05 + 1.0j]), 0.1, "rk4")
    assert not stable_at(np.array([-1.0 + 40.0j]), 0.1, "rk4")


def test_stiffness_ratio_covers_the_drawn_range():
    """The hard scenario spans the whole ranges: its worst ratio is the ranges' top cornering
    coefficient over their shortest relaxation length; the nominal one is the machine's own."""
    ranges = AggregateParams.ranges()
    hard = make_env_params("hard")
    expected = np.max(ranges["cornering_coeff"][1] / ranges["relaxation_length"][0])
    assert tyre_stiffness_ratio(hard.aggregate, hard.disturbance) == pytest.approx(expected)
    p = AggregateParams.default()
    own = np.max(np.asarray(p.cornering_coeff) / np.asarray(p.relaxation_length))
    nominal = make_env_params("nominal")
    assert tyre_stiffness_ratio(p, nominal.disturbance) == pytest.approx(own)


@pytest.mark.parametrize("factor", [1.0, 10.0])
def test_env_step_is_stable_for_drawn_hard_aggregates(factor):
    """max_sim_dt for the hard range (and 10x stiffer tyres) lies below the bisected stable
    step of drawn aggregates at low speed, where the tyre modes are least damped."""
    params = make_env_params("hard")
    for seed in range(2):
        state, _ = reset_state(jax.random.key(seed), params)
        p = episode_aggregate(params.aggregate, params.disturbance, state.field, 0.0)
        p = dataclasses.replace(p, cornering_coeff=np.asarray(p.cornering_coeff) * factor)
        eig = spectrum(p, 0.5)
        ratio = tyre_stiffness_ratio(p, None)
        for integrator in ("rk4", "rkc2"):
            assert max_sim_dt(integrator, True, ratio) <= largest_stable_step(eig, integrator)

def test_env_substeps_or_refuses_stiff_tyres():
    stiff = {"cornering_coeff": tuple(10.0 * np.asarray(AggregateParams.default().cornering_coeff))}
    params = make_env_params("hard", aggregate=stiff)
    assert params.n_substeps > 1
    assert params.sim_dt <= max_sim_dt("rk4", True, tyre_stiffness_ratio(params.aggregate,
                                                                         params.disturbance))
    with pytest.raises(ValueError, match="unstable"):
        make_env_params("hard", aggregate=stiff, sim_dt=0.1)
    with pytest.raises(ValueError, match="steering_time_constant"):
        make_env_params("typical", steering_time_constant=0.01)

"""The largest stable integration step of the env's model, from the linearised spectrum.

A fixed-step method applied to the linear model `z' = A z` multiplies each eigen-component by
`R(lambda dt)` per step (`hemp_env.physics.integrators.amplification`). The step is stable for
the model where every eigenvalue lambda of A (`linear.linearise`, the reduced 15- or 10-state
system: the neutral position and heading directions left out) satisfies
`|R(lambda dt)| <= max(1, |exp(lambda dt)|)`: damped modes stay damped, and a mode that grows
physically (a snaking instability above the critical speed) is not amplified faster than it
grows. `largest_stable_step` bisects dt on that condition; `step_stability_table` applies it to
aggregates drawn from the randomised parameter ranges, at several speeds, with the tyres'
cornering stiffness scaled up (benchmarks/step_stability.py prints the table that
`hemp_env.envs.common.env_params.MAX_SIM_DT` is read from).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.analysis.linear import linearise
from hemp_env.physics.integrators import amplification
from hemp_env.physics.operating_point import OperatingPoint
from hemp_env.physics.params import AggregateParams

_GROWTH_TOLERANCE = 1e-9


def tyre_stiffness_ratio(p: AggregateParams) -> float:
    """max over the relaxed axles of cornering coefficient / relaxation length (1/(rad m)):
    the square of the fastest tyre mode's frequency is about g times it (a side force
    C N slip that builds up over sigma of rolling on a load N = m g)."""
    coeff = np.asarray(p.cornering_coeff, np.float64)
    sigma = np.asarray(p.relaxation_length, np.float64)
    return float(np.max(np.where(sigma > 0, coeff / np.where(sigma > 0, sigma, 1.0), 0.0)))


def stable_at(eigenvalues: np.ndarray, dt: float, integrator: str) -> bool:
    """Whether one step of `dt` s keeps every eigenvalue (1/s, complex) as damped as the
    exact flow (see the module docstring)."""
    z = np.asarray(eigenvalues, np.complex128) * dt
    exact = np.maximum(1.0, np.exp(z.real))
    return bool(np.all(amplification(integrator, z) <= exact * (1.0 + 1e-6)
                       + _GROWTH_TOLERANCE))


def largest_stable_step(eigenvalues: np.ndarray, integrator: str, upper: float = 1.0,
                        iterations: int = 40) -> float:
    """The largest dt (s) up to `upper` at which `stable_at` holds for all `eigenvalues`
    (bisection; the stable set of each method is an interval [0, dt_max] for these spectra)."""
    if stable_at(eigenvalues, upper, integrator):
        return upper
    low, high = 0.0, upper
    for _ in range(iterations):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if stable_at(eigenvalues, mid, integrator) else (low, mid)
    return low


def spectrum(p: AggregateParams, speed: float, stalk_density: float = 1.0
             ) -> np.ndarray | None:
    """Eigenvalues (1/s) of the reduced linear model of `p` trimmed straight at `speed` (m/s)
    and `stalk_density` on level ground (the drive set to hold that speed); None where the
    trim does not converge (no steady straight motion there)."""
    op = OperatingPoint.checked(speed=speed, stalk_density=stalk_density)
    A = np.asarray(_reduced_A(p, op), np.float64)
    return np.linalg.eigvals(A) if np.all(np.isfinite(A)) else None


@jax.jit
def _reduced_A(p: AggregateParams, op: OperatingPoint) -> jax.Array:
    return linearise(p, op, relaxed=True).A


def step_stability_table(aggregates: list[AggregateParams], speeds: tuple[float, ...],
                         integrators: tuple[str, ...] = ("rk4", "rkc2"),
                         stalk_density: float = 1.0) -> list[dict[str, Any]]:
    """One row per (aggregate index, speed) with a trim: the fastest eigenvalue |lambda|
    (1/s), its real and imaginary parts, the largest real part, `tyre_stiffness_ratio` and
    the largest stable step (s) of each integrator."""
    rows = []
    for index, p in enumerate(aggregates):
        p64 = jax.tree_util.tree_map(lambda x: jnp.asarray(np.asarray(x, np.float64)), p)
        for speed in speeds:
            eig = spectrum(p64, speed, stalk_density)
            if eig is None:
                continue
            fastest = eig[np.argmax(np.abs(eig))]
            row = {"aggregate": index, "speed": speed, "max_abs": float(np.abs(fastest)),
                   "stiffness_ratio": tyre_stiffness_ratio(p),
                   "fastest": complex(fastest),
                   "max_real": float(np.max(eig.real))}
            for name in integrators:
                row[name] = largest_stable_step(eig, name)
            rows.append(row)
    return rows

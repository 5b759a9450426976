"""An independent check of the MPC's solve: the exact optimum of its QP by an interior-point
solver (Clarabel, float64), and the relative cost gap of a plan against it. Used by the tests
and `benchmarks/mpc_optimality.py`; needs the `dev` extra (clarabel).

    optimum = exact_qp(policy.hessian, q, policy.constraints, lower, upper)
    gap = relative_gap(policy.hessian, q, constant, plan, optimum)
"""

from __future__ import annotations

import numpy as np

TOLERANCE = 1e-12
"""Clarabel's gap and feasibility tolerances."""


def exact_qp(hessian: np.ndarray, q: np.ndarray, constraints: np.ndarray, lower: np.ndarray,
             upper: np.ndarray) -> np.ndarray:
    """argmin 1/2 x' P x + q' x subject to lower <= C x <= upper: P (H, H), q (H,), C (M, H),
    bounds (M,); the solution (H,). `RuntimeError` if Clarabel does not report it solved."""
    import clarabel
    import scipy.sparse as sp

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = TOLERANCE
    a = sp.csc_matrix(np.vstack([constraints, -constraints]))
    solution = clarabel.DefaultSolver(
        sp.csc_matrix(np.triu(hessian)), np.asarray(q, np.float64), a,
        np.concatenate([upper, -lower]).astype(np.float64),
        [clarabel.NonnegativeConeT(a.shape[0])], settings).solve()
    if str(solution.status) != "Solved":
        raise RuntimeError(f"Clarabel did not solve the QP: {solution.status}")
    return np.asarray(solution.x)


def relative_gap(hessian: np.ndarray, q: np.ndarray, constant: float, plan: np.ndarray,
                 optimum: np.ndarray) -> float:
    """(J(plan) - J(optimum)) / |J(optimum)| of the QP's cost J(x) = 1/2 x'Px + q'x + constant."""
    def cost(x: np.ndarray) -> float:
        x = np.asarray(x, np.float64)
        return float(0.5 * x @ hessian @ x + q @ x + constant)

    best = cost(optimum)
    return (cost(plan) - best) / abs(best)

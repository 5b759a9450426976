"""Autodiff sensitivities of the stability summary with respect to design variables.

`metrics_jacobian` differentiates trim -> linearisation -> eigenvalues -> settling with
forward-mode autodiff (`jax.jacfwd`) with respect to every entry of the flat parameter vector
(`design.flatten`: all of AggregateParams plus the operating point) in one compiled call, the
trim through the implicit function theorem; tables pick the columns they need. The
ranked table uses elasticities `(x / y) dy/dx` (per cent change of the metric per per cent
change of the variable), which make metres, kilograms and newtons comparable; the raw
derivatives are kept in the JSON output.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.analysis.design import (
    OperatingPoint,
    default_variables,
    describe_variable,
    flat_index,
    flatten,
    get_values,
    parse_variables,
    unflatten,
)
from hemp_env.analysis.linear import SIGNAL_NAMES, StabilitySummary, linearise, summarise
from hemp_env.physics.params import AggregateParams
from hemp_env.physics.trim import solve_trim, trim_vector

METRICS = ("decay_rate", "decay_distance", "snaking_damping_ratio", "snaking_frequency_hz",
           *(f"settling_distance[{n}]" for n in SIGNAL_NAMES))
METRIC_UNITS = {"decay_rate": "1/s", "decay_distance": "m", "snaking_damping_ratio": "-",
                "snaking_frequency_hz": "Hz",
                **{f"settling_distance[{n}]": "m" for n in SIGNAL_NAMES}}


def metric_vector(summary: StabilitySummary) -> jax.Array:
    """The scalar metrics of a summary in the order of METRICS: (len(METRICS),)."""
    return jnp.concatenate([
        jnp.stack([summary.decay_rate, summary.decay_distance, summary.snaking_damping_ratio,
                   summary.snaking_frequency_hz]),
        summary.settling_distance,
    ])




def metrics_jacobian(flat: jax.Array, hold_drive: bool = False, horizon: float = 150.0,
                     n_samples: int = 1500, band: float = 0.02):
    """Metrics and trim at the flat design vector, with their Jacobians wrt every entry.

    Args:
        flat: (FLAT_SIZE,) vector of `design.flatten(p, op)`.
    Returns:
        metrics (m,) in METRICS order, jacobian (m, FLAT_SIZE), trim (7,) in
        `trim.TRIM_VECTOR` order, trim_jacobian (7, FLAT_SIZE) and
        the StabilitySummary. One compiled function serves every choice of variables.
    """
    return _metrics_jacobian(jnp.asarray(flat), bool(hold_drive), float(horizon),
                             int(n_samples), float(band))


@partial(jax.jit, static_argnums=(1, 2, 3, 4))
def _metrics_jacobian(flat: jax.Array, hold_drive: bool, horizon: float, n_samples: int,
                      band: float):
    def outputs(x):
        p, op = unflatten(x)
        lin = linearise(p, op, hold_drive)
        summary = summarise(lin, horizon, n_samples, band)
        trim = trim_vector(lin.trim)
        vector = jnp.concatenate([metric_vector(summary), trim])
        return vector, (vector, summary)

    jac, (vector, summary) = jax.jacfwd(outputs, has_aux=True)(flat)
    m = len(METRICS)
    return vector[:m], jac[:m], vector[m:], jac[m:], summary


def trim_jacobian(flat: jax.Array, hold_drive: bool = False):
    """Trim (7,) in `trim.TRIM_VECTOR` order, its Jacobian (7, FLAT_SIZE)
    wrt every entry of the flat vector (implicit function theorem; cheaper than
    `metrics_jacobian`, which also differentiates the linearisation) and the residual (N)."""
    return _trim_jacobian(jnp.asarray(flat), bool(hold_drive))


@partial(jax.jit, static_argnums=(1,))
def _trim_jacobian(flat: jax.Array, hold_drive: bool):
    def outputs(x):
        trim = solve_trim(*unflatten(x), hold_drive)
        vector = trim_vector(trim)
        return vector, (vector, trim.residual)

    jac, (vector, residual) = jax.jacfwd(outputs, has_aux=True)(flat)
    return vector, jac, residual


class Sensitivities(NamedTuple):
    """Result of `sensitivities` (numpy arrays).

    names (k,), values (k,) of the variables; metrics (m,) at the design (METRICS order);
    jacobian (m, k) d metric / d variable; elasticity (m, k) = jacobian * value / metric
    (NaN where the metric is zero, infinite or undefined).
    """

    names: tuple[str, ...]
    values: np.ndarray
    metrics: np.ndarray
    jacobian: np.ndarray
    elasticity: np.ndarray


def sensitivities(p: AggregateParams, op: OperatingPoint | None = None,
                  names: Sequence[str] | None = None, hold_drive: bool = False,
                  horizon: float = 150.0, n_samples: int = 1500) -> Sensitivities:
    """Autodiff sensitivities of every metric to every variable (default: all design ones)."""
    op = OperatingPoint() if op is None else op
    variables = parse_variables(default_variables() if names is None else names)
    metrics, jac, _, _, _ = metrics_jacobian(flatten(p, op), hold_drive, horizon, n_samples)
    columns = [flat_index(v) for v in variables]
    values = np.asarray(get_values(p, op, variables))
    metrics, jac = np.asarray(metrics), np.asarray(jac)[:, columns]
    with np.errstate(divide="ignore", invalid="ignore"):
        elasticity = jac * values[None, :] / metrics[:, None]
    elasticity[~np.isfinite(elasticity)] = np.nan
    return Sensitivities(tuple(v.name for v in variables), values, metrics, jac, elasticity)


def ranked_rows(result: Sensitivities, metric: str) -> list[dict]:
    """Rows sorted by |elasticity| of `metric` (largest first); ValueError for unknown metric."""
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; valid: {list(METRICS)}")
    m = METRICS.index(metric)
    order = np.argsort(-np.nan_to_num(np.abs(result.elasticity[m]), nan=-1.0))
    variables = parse_variables(result.names)
    rows = []
    for rank, k in enumerate(order, start=1):
        unit, doc = describe_variable(variables[k])
        rows.append({"rank": rank, "variable": result.names[k], "value": float(result.values[k]),
                     "unit": unit, "meaning": doc,
                     "derivative": float(result.jacobian[m, k]),
                     "elasticity": float(result.elasticity[m, k])})
    return rows


def ranked_markdown(result: Sensitivities, metric: str, top: int | None = None) -> str:
    """A Markdown table of `ranked_rows` (optionally only the `top` first rows)."""
    m = METRICS.index(metric) if metric in METRICS else None
    rows = ranked_rows(result, metric)[:top]
    unit = METRIC_UNITS[metric]
    value = result.metrics[m]
    lines = [f"Ranked by |elasticity| of `{metric}` = {value:.4g} {unit} "
             f"(elasticity: % change of the metric per % change of the variable).", "",
             f"| rank | variable | value | unit | d {metric} / d variable | elasticity |",
             "|---:|---|---:|---|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['rank']} | `{r['variable']}` | {r['value']:.4g} | {r['unit']} | "
                     f"{r['derivative']:.3e} | {r['elasticity']:+.3f} |")
    return "\n".join(lines)

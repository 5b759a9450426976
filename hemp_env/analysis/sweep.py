"""Vmapped parameter sweeps: stability maps over two variables and speed sweeps.

Every point of a sweep is a flat design vector (`design.flatten`); `evaluate_batch` trims,
linearises and summarises a whole batch of them in one `jax.vmap`-ed, jitted call. Long sweeps
can be cut into equal chunks (the last one padded) to show a progress bar; every chunk reuses
the same compiled function. A point is *valid* when its trim converged and its geometry loads
every axle; invalid points are NaN in the maps.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.analysis.design import (
    OperatingPoint,
    design_points,
    flatten,
    get_values,
    parse_variables,
    unflatten,
)
from hemp_env.analysis.linear import linearise, summarise
from hemp_env.analysis.sensitivity import METRICS, metric_vector
from hemp_env.physics.params import AggregateParams
from hemp_env.physics.statics import static_axle_loads
from hemp_env.physics.trim import TRIM_TOLERANCE, trim_vector


class BatchResult(NamedTuple):
    """Per point of a batch (N points): metrics (N, m) in sensitivity.METRICS order,
    eigenvalues (N, 9) complex (shape modes, least stable first), heading_eigenvalue (N,)
    complex, peak_deviation (N, 5) per 1 N s impulse, trim (N, 7) in `trim.TRIM_VECTOR`
    order (rad, m/s), trim_residual (N,) N, valid (N,) bool. Metrics and
    eigenvalues are NaN where a point is not valid."""

    metrics: jax.Array
    eigenvalues: jax.Array
    heading_eigenvalue: jax.Array
    peak_deviation: jax.Array
    trim: jax.Array
    trim_residual: jax.Array
    valid: jax.Array


def _evaluate_point(flat: jax.Array, hold_drive: bool, horizon: float, n_samples: int,
                    band: float) -> BatchResult:
    p, op = unflatten(flat)
    lin = linearise(p, op, hold_drive)
    summary = summarise(lin, horizon, n_samples, band)
    valid = ((summary.trim_residual < TRIM_TOLERANCE) & jnp.all(static_axle_loads(p) > 0)
             & jnp.isfinite(summary.decay_rate)
             & (jnp.abs(summary.trim_alpha) < p.max_steering_angle))
    nan = jnp.asarray(jnp.nan, summary.decay_rate.dtype)
    trim = trim_vector(lin.trim)
    return BatchResult(metrics=jnp.where(valid, metric_vector(summary), nan),
                       eigenvalues=jnp.where(valid, summary.eigenvalues, nan),
                       heading_eigenvalue=summary.heading_eigenvalue,
                       peak_deviation=summary.peak_deviation, trim=trim,
                       trim_residual=summary.trim_residual, valid=valid)


def evaluate_batch(flats: jax.Array, hold_drive: bool = False, horizon: float = 150.0,
                   n_samples: int = 1500, band: float = 0.02) -> BatchResult:
    """Trim + linearise + summarise each row of flats (N, FLAT_SIZE) in one vmapped call."""
    return _evaluate_batch(jnp.asarray(flats), bool(hold_drive), float(horizon),
                           int(n_samples), float(band))


@partial(jax.jit, static_argnums=(1, 2, 3, 4))
def _evaluate_batch(flats: jax.Array, hold_drive: bool, horizon: float, n_samples: int,
                    band: float) -> BatchResult:
    return jax.vmap(lambda f: _evaluate_point(f, hold_drive, horizon, n_samples, band))(flats)


def evaluate_points(points: np.ndarray, chunk_size: int | None = None,
                    progress: Callable[[int], None] | None = None,
                    **kwargs) -> BatchResult:
    """`evaluate_batch` over points (N, FLAT_SIZE): one call, or chunks of `chunk_size`.

    Chunks always have `chunk_size` rows (the last is padded), so every call reuses one
    compiled shape. `progress(n_done)` is called after each chunk. Returns numpy arrays.
    """
    points = np.asarray(points, dtype=float)
    n = points.shape[0]
    if n == 0:
        raise ValueError("no points to evaluate")
    if chunk_size is None:
        result = evaluate_batch(jnp.asarray(points), **kwargs)
        result = BatchResult(*(np.asarray(x) for x in result))
        if progress is not None:
            progress(n)
        return result
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size}")
    parts = []
    for start in range(0, n, chunk_size):
        chunk = points[start:start + chunk_size]
        filled = chunk.shape[0]
        if filled < chunk_size:  # pad with copies of the first point: same compiled shape
            chunk = np.concatenate([chunk, np.repeat(chunk[:1], chunk_size - filled, 0)])
        out = evaluate_batch(jnp.asarray(chunk), **kwargs)
        parts.append([np.asarray(x)[:filled] for x in out])
        if progress is not None:
            progress(filled)
    return BatchResult(*(np.concatenate(column) for column in zip(*parts, strict=True)))


# ------------------------------------------------------------------ two-parameter maps
class GridSweep(NamedTuple):
    """A two-variable sweep: metrics (ny, nx, m) over x (nx,) and y (ny,) (numpy)."""

    x_name: str
    y_name: str
    x: np.ndarray
    y: np.ndarray
    metrics: np.ndarray
    valid: np.ndarray
    default: tuple[float, float]
    default_metrics: np.ndarray
    wall_time: float


def grid_values(x: Sequence[float], y: Sequence[float]) -> np.ndarray:
    """Grid points (ny * nx, 2) in row-major order (y slow, x fast)."""
    xx, yy = np.meshgrid(np.asarray(x, float), np.asarray(y, float))
    return np.stack([xx.ravel(), yy.ravel()], axis=-1)


def sweep_grid(p: AggregateParams, op: OperatingPoint | None, x_name: str,
               x: Sequence[float], y_name: str, y: Sequence[float],
               chunk_size: int | None = None, progress: Callable[[int], None] | None = None,
               **kwargs) -> GridSweep:
    """Stability map over a grid of two design variables (one vmapped call per chunk)."""
    op = OperatingPoint() if op is None else op
    variables = parse_variables([x_name, y_name])
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.ndim != 1 or y.ndim != 1 or x.size < 2 or y.size < 2:
        raise ValueError("x and y must be 1-D sequences of at least 2 values")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("sweep values must be finite")
    base = np.asarray(flatten(p, op))
    default = tuple(float(v) for v in np.asarray(get_values(p, op, variables)))
    values = np.concatenate([np.asarray(default)[None], grid_values(x, y)])
    start = time.perf_counter()
    result = evaluate_points(design_points(base, variables, values), chunk_size, progress,
                             **kwargs)
    wall = time.perf_counter() - start
    metrics = result.metrics[1:].reshape(y.size, x.size, -1)
    valid = result.valid[1:].reshape(y.size, x.size)
    return GridSweep(variables[0].name, variables[1].name, x, y, metrics, valid, default,
                     result.metrics[0], wall)


# ------------------------------------------------------------------ speed sweeps
class SpeedSweep(NamedTuple):
    """Metrics (n, m) over speeds (n,); critical_speed (m/s) where the slowest decay rate
    first crosses zero going up in speed, or None if it stays positive over the valid range."""

    speeds: np.ndarray
    metrics: np.ndarray
    valid: np.ndarray
    critical_speed: float | None


def speed_sweep(p: AggregateParams, op: OperatingPoint | None, speeds: Sequence[float],
                chunk_size: int | None = None, refine: int = 3,
                progress: Callable[[int], None] | None = None, **kwargs) -> SpeedSweep:
    """Sweep the operating speed; bracket and refine a critical speed if one exists.

    Refinement: the bracket is cut into `chunk_size` (or 8) equal parts and re-evaluated in
    one batched call, `refine` times (vmapped bisection).
    """
    op = OperatingPoint() if op is None else op
    speeds = np.asarray(speeds, float)
    if speeds.ndim != 1 or speeds.size < 2 or not np.all(np.diff(speeds) > 0):
        raise ValueError("speeds must be an increasing 1-D sequence of at least 2 values")
    if not np.all(speeds > 0):
        raise ValueError("speeds must be > 0 m/s")
    variables = parse_variables(["speed"])
    base = np.asarray(flatten(p, op))
    result = evaluate_points(design_points(base, variables, speeds[:, None]), chunk_size,
                             progress, **kwargs)
    decay = result.metrics[:, METRICS.index("decay_rate")]
    bracket = _first_crossing(speeds, decay, result.valid)
    pieces = chunk_size or 8
    for _ in range(refine if bracket is not None else 0):
        lo, hi, d_lo, d_hi = bracket
        trial = np.linspace(lo, hi, pieces + 2)[1:-1]
        r = evaluate_points(design_points(base, variables, trial[:, None]), pieces, None,
                            **kwargs)
        d = r.metrics[:, METRICS.index("decay_rate")]
        bracket = _first_crossing(np.concatenate([[lo], trial, [hi]]),
                                  np.concatenate([[d_lo], d, [d_hi]]),
                                  np.concatenate([[True], r.valid, [True]])) or bracket
    critical = None
    if bracket is not None:  # linear interpolation of the decay rate inside the bracket
        lo, hi, d_lo, d_hi = bracket
        critical = lo + (hi - lo) * d_lo / (d_lo - d_hi)
    return SpeedSweep(speeds, result.metrics, result.valid, critical)


def _first_crossing(x: np.ndarray, decay: np.ndarray,
                    valid: np.ndarray) -> tuple[float, float, float, float] | None:
    """(x_k, x_k+1, decay_k, decay_k+1) of the first valid pair where the decay rate goes
    from > 0 to <= 0, else None."""
    for k in range(x.size - 1):
        if valid[k] and valid[k + 1] and decay[k] > 0 >= decay[k + 1]:
            return float(x[k]), float(x[k + 1]), float(decay[k]), float(decay[k + 1])
    return None

"""Figures of the analysis (matplotlib, Agg backend; every function writes one PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

from hemp_env.analysis.linear import SIGNAL_NAMES  # noqa: E402
from hemp_env.analysis.response import Response  # noqa: E402
from hemp_env.analysis.sensitivity import METRIC_UNITS, METRICS  # noqa: E402
from hemp_env.analysis.sweep import GridSweep, SpeedSweep  # noqa: E402

BODY_LABELS = ("beta1 tractor", "beta2 harvester", "beta3 hitch mechanism", "beta4 trailer")


def stability_map(sweep: GridSweep, metric: str, path: str | Path,
                  title: str | None = None) -> Path:
    """Heatmap of `metric` over the grid, default design marked, unstable region outlined.

    Unstable means slowest decay rate <= 0: shaded red, hatched and bounded by the zero
    contour. Invalid points (no steady motion, unloaded axle) are left blank.
    """
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; valid: {list(METRICS)}")
    values = sweep.metrics[..., METRICS.index(metric)]
    decay = sweep.metrics[..., METRICS.index("decay_rate")]
    fig, ax = plt.subplots(figsize=(6.8, 5.2), dpi=120)
    finite = values[np.isfinite(values)]
    mesh = ax.pcolormesh(sweep.x, sweep.y, np.ma.masked_invalid(values), shading="nearest",
                         cmap="viridis",
                         vmin=None if finite.size == 0 else np.percentile(finite, 1),
                         vmax=None if finite.size == 0 else np.percentile(finite, 99))
    fig.colorbar(mesh, ax=ax, label=f"{metric} ({METRIC_UNITS[metric]})")
    if finite.size and np.ptp(finite) > 0:
        lines = ax.contour(sweep.x, sweep.y, np.ma.masked_invalid(values), levels=6,
                           colors="white", linewidths=0.6, alpha=0.8)
        ax.clabel(lines, fontsize=7, fmt="%.3g")
    unstable = np.isfinite(decay) & (decay <= 0)
    if unstable.any():
        ax.pcolormesh(sweep.x, sweep.y, np.ma.masked_where(~unstable, np.ones_like(decay)),
                      shading="nearest", cmap=ListedColormap(["red"]), alpha=0.35)
        with plt.rc_context({"hatch.color": "darkred"}):
            ax.contourf(sweep.x, sweep.y, unstable.astype(float), levels=[0.5, 1.5],
                        colors="none", hatches=["//"])
        if np.any(decay > 0):
            ax.contour(sweep.x, sweep.y, np.ma.masked_invalid(decay), levels=[0.0],
                       colors="red", linewidths=2.0)
        ax.plot([], [], color="red", linewidth=2.0, label="unstable (decay rate <= 0)")
    if not np.all(sweep.valid):
        ax.plot([], [], "s", color="white", markeredgecolor="grey",
                label="blank: no steady motion")
    ax.plot(*sweep.default, marker="*", color="white", markeredgecolor="black", markersize=16,
            linestyle="none", label="default design")
    ax.set_xlabel(sweep.x_name)
    ax.set_ylabel(sweep.y_name)
    ax.set_title(title or f"{metric} over {sweep.x_name} x {sweep.y_name}")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=8,
              frameon=False)
    return _save(fig, path)


def speed_plot(sweep: SpeedSweep, path: str | Path) -> Path:
    """Slowest decay rate and snaking damping ratio against speed; critical speed marked."""
    decay = sweep.metrics[:, METRICS.index("decay_rate")]
    damping = sweep.metrics[:, METRICS.index("snaking_damping_ratio")]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 6.0), dpi=120, sharex=True)
    ax1.plot(sweep.speeds, decay, "o-", markersize=3)
    ax1.axhline(0.0, color="black", linewidth=0.8)
    ax1.set_ylabel("slowest decay rate (1/s)")
    ax2.plot(sweep.speeds, damping, "o-", markersize=3, color="tab:orange")
    ax2.set_ylabel("snaking damping ratio (-)")
    ax2.set_xlabel("speed (m/s)")
    if sweep.critical_speed is not None:
        for ax in (ax1, ax2):
            ax.axvline(sweep.critical_speed, color="red", linestyle="--")
        ax1.set_title(f"critical speed {sweep.critical_speed:.3f} m/s")
    else:
        ax1.set_title("no critical speed in the swept range")
    return _save(fig, path)


def beta_plot(r: Response, path: str | Path) -> Path:
    """beta_i(t) - beta_i(0) in degrees for the four bodies (like the paper's Fig. 3)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    change = np.degrees(r.beta - r.beta[0][None])
    for k in range(4):
        ax.plot(r.t, change[:, k], label=BODY_LABELS[k])
    ax.set_xlabel("t (s)")
    ax.set_ylabel("beta_i(t) - beta_i(0) (deg)")
    ax.set_title(f"{r.scenario}: body angles (steering held at trim)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def deviation_plot(r: Response, path: str | Path) -> Path:
    """Lateral offsets from the tractor axis (relative to trim) against distance travelled."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for k, name in enumerate(SIGNAL_NAMES[1:], start=1):
        ax.plot(r.distance, 1e3 * r.signals[:, k], label=name)
    ax.set_xlabel("distance travelled (m)")
    ax.set_ylabel("lateral offset from tractor axis (mm)")
    ax.set_title(f"{r.scenario}: deviations relative to trim")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path

"""Plan view of a planned field (matplotlib): the boundary, the headland's inner edge, the cut
strips, C1's path on the passes and in the headland turns, and the trailer's rear axle.

    from hemp_env.envs.field.planning import plan_field, read_field
    from hemp_env.wrappers.field_plot import plot_plan
    figure = plot_plan(plan_field(read_field("trapezoid")))
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hemp_env.envs.field.planning.plan import PASS, FieldPlan
from hemp_env.physics.kinematics import axle_points
from hemp_env.physics.params import AggregateParams


def _closed(poly: np.ndarray) -> np.ndarray:
    return np.concatenate([poly, poly[:1]])


def plot_plan(plan: FieldPlan, p: AggregateParams | None = None, ax: Any = None,
              title: str | None = None) -> Any:
    """Draw `plan` on `ax` (a new figure if None); returns the figure. `p`: the aggregate the
    plan was made for (default machine), for the trailer's axle trace."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon as PolygonPatch

    p = AggregateParams.default() if p is None else p
    figure = ax.figure if ax is not None else plt.figure(figsize=(7.0, 8.0))
    ax = ax if ax is not None else figure.add_subplot(1, 1, 1)
    for k, pass_ in enumerate(plan.passes):
        ax.add_patch(PolygonPatch(pass_.strip_polygon, closed=True, facecolor=(
            0.93, 0.86, 0.62) if k % 2 else (0.88, 0.80, 0.55), edgecolor="none", zorder=1))
    ax.plot(*_closed(plan.field.boundary).T, color="black", lw=1.5, label="boundary", zorder=3)
    ax.plot(*_closed(plan.working_area).T, color="black", lw=0.8, ls="--",
            label=f"headland edge ({plan.options.headland_width:.1f} m)", zorder=3)
    xy = np.asarray(plan.path.xy)
    on_pass = plan.phase == PASS
    for mask, colour, label in ((on_pass, "tab:blue", "C1 on passes"),
                                (~on_pass, "tab:orange", "C1 in headland turns")):
        line = np.where(mask[:, None], xy, np.nan)
        ax.plot(*line.T, color=colour, lw=0.9, label=label, zorder=4)
    trailer = np.asarray(axle_points(p, np.asarray(plan.q).T))[4].T  # (K, 2)
    ax.plot(*trailer.T, color="0.45", lw=0.6, label="trailer axle", zorder=2)
    for pass_ in plan.passes[:2]:
        start = np.asarray(pass_.tractor.xy)[len(pass_.tractor.s) // 2]
        ax.annotate(f"pass {pass_.order}", start, fontsize=7, zorder=5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, east)")
    ax.set_ylabel("y (m, north)")
    families = sorted({t.family for t in plan.turns})
    ax.set_title(title or f"{plan.field.name}: {len(plan.passes)} passes, "
                          f"{len(plan.turns)} turns ({', '.join(families)})", fontsize=9)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.9)
    return figure

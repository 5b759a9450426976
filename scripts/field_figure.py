"""Plan a shipped example field and draw it (docs/img/field_plan.png).

    python scripts/field_figure.py [FIELD] [OUTPUT]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from hemp_env.envs.field.planning import plan_field, read_field  # noqa: E402
from hemp_env.wrappers.field_plot import plot_plan  # noqa: E402


def main(argv: list[str]) -> None:
    name = argv[0] if argv else "concave_edge"
    output = Path(argv[1] if len(argv) > 1 else "docs/img/field_plan.png")
    start = time.perf_counter()
    plan = plan_field(read_field(name))
    took = time.perf_counter() - start
    c = plan.check
    print(f"{name}: {len(plan.passes)} passes, {len(plan.turns)} turns, headland "
          f"{plan.options.headland_width:.1f} m (used {c.headland_used:.1f} m), planned in "
          f"{took:.1f} s")
    print("clearance from the boundary (m): "
          + ", ".join(f"{k} {v:.2f}" for k, v in c.clearance.items()))
    print(f"max |kappa| {c.max_curvature:.4f} 1/m (limit {plan.limits.kappa_max:.4f}), max "
          f"|dkappa/ds| {c.max_curvature_rate:.4f} 1/m^2 (limit {plan.limits.sigma_max:.4f}), "
          f"steering up to {c.max_steering * 57.2958:.1f} deg at "
          f"{c.max_steering_rate * 57.2958:.1f} deg/s, joints up to {c.max_joint * 57.2958:.1f}"
          f" deg")
    figure = plot_plan(plan)
    output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output, dpi=110, bbox_inches="tight")
    print(output)


if __name__ == "__main__":
    main(sys.argv[1:])

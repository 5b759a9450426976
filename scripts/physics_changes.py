"""How each change of the force laws and defaults moved the results, one step at a time.

From the former defaults (`hemp_env.physics.params.FORMER_DEFAULTS`: bore torque law, tyres
without lag, no load transfer, former masses) today's are restored one group at a time; after
each step it prints the trim steering angle (deg), the slowest decay rate (1/s) and the header
settling distance (m) at 1.5 m/s, and the header RMS (m) of LQI over 50 held-out `typical`
episodes with the former randomisation (masses 10 %, cornering stiffness 15 %, no parameter
ranges), so that only the physics changes; then LQI on today's `typical` scenario.

    python scripts/physics_changes.py
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from agents.common.episodes import HELD_OUT_SEED  # noqa: E402
from agents.control.lqr import LQI_WEIGHT, LQRPolicy  # noqa: E402
from agents.evaluation.metrics import policy_metrics  # noqa: E402
from agents.evaluation.rollout import run_episodes  # noqa: E402
from hemp_env import AggregateParams  # noqa: E402
from hemp_env.analysis.linear import stability_summary  # noqa: E402
from hemp_env.envs.common.env_params import make_env_params  # noqa: E402
from hemp_env.physics.dynamics import tyre_states_needed  # noqa: E402
from hemp_env.physics.operating_point import OperatingPoint  # noqa: E402
from hemp_env.physics.params import FORMER_DEFAULTS  # noqa: E402

STEPS = (("former defaults", ()),
         ("+ turn slip", ("turn_slip_saturation",)),
         ("+ relaxation lengths", ("relaxation_length",)),
         ("+ drawbar transfer", ("drawbar_height",)),
         ("+ load sensitivity", ("load_sensitivity",)),
         ("+ masses and inertias", ("m", "I")),
         ("+ lateral mass-centre offsets (today's defaults)", ("mass_centre_lateral",)))
FORMER_RANDOMISATION = {"terms": {"parameter_ranges": False},
                        "disturbance": {"mass_rel_std": 0.1, "stiffness_rel_std": 0.15}}


def lqi_header_rms(params, seeds) -> float:
    batch = run_episodes(LQRPolicy(params, integral_weight=LQI_WEIGHT), params, seeds)
    return float(policy_metrics(batch)["header_rms_m"])


def main() -> None:
    today = AggregateParams.default()
    values = dict(FORMER_DEFAULTS)
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + 50))
    print("| step | trim alpha (deg) | slowest decay rate (1/s) | header settling (m) "
          "| LQI header RMS (m) |")
    print("|---|---:|---:|---:|---:|")
    for name, fields in STEPS:
        values.update({f: getattr(today, f) for f in fields})
        p = today.replace(**values)
        summary = stability_summary(p, OperatingPoint(speed=1.5))
        integrator = "rk4" if tyre_states_needed(p) else "rkc2"  # each model's former default
        params = make_env_params("typical", aggregate=p, integrator=integrator,
                                 **FORMER_RANDOMISATION)
        print(f"| {name} | {np.degrees(float(summary.trim_alpha)):.4f} | "
              f"{float(summary.decay_rate):.4f} | {float(summary.settling_distance[4]):.2f} | "
              f"{lqi_header_rms(params, seeds):.4f} |", flush=True)
    print(f"| today's `typical` scenario (parameter ranges) | | | | "
          f"{lqi_header_rms(make_env_params('typical'), seeds):.4f} |")


if __name__ == "__main__":
    main()

"""Stability analysis and design optimisation of the aggregate.

Modules, one job each:

- `design`: named design variables, flat parameter vectors.
- `linear`: linearisation in coordinates free of the neutral directions, eigenmodes, the
  stability summary (slowest decay rate, snaking mode, settling distance of each body).
- `sensitivity`: autodiff Jacobian of the summary wrt every parameter, ranked tables.
- `sweep`: vmapped two-parameter stability maps and speed sweeps (critical speed).
- `response`: nonlinear responses to a stalk-density step and a lateral soil impulse.
- `optimize`: gradient-based design optimisation through the simulator.
- `paper`: the seed paper's Figs. 2-3 (`python -m hemp_env.analysis.paper`).
- `plots`, `cli`: figures and the command line, `python -m hemp_env.analysis --help`.

The operating point, the trim and the linearisation they build on live in `hemp_env.physics`.
"""

from hemp_env.analysis.design import default_variables, parse_variable
from hemp_env.analysis.linear import (
    Linearisation,
    StabilitySummary,
    linearise,
    modes,
    stability_summary,
    summarise,
)
from hemp_env.analysis.optimize import OptimisationResult, optimise
from hemp_env.analysis.response import Response, response
from hemp_env.analysis.sensitivity import Sensitivities, metrics_jacobian, sensitivities
from hemp_env.analysis.sweep import GridSweep, SpeedSweep, evaluate_batch, speed_sweep, sweep_grid
from hemp_env.physics.operating_point import OperatingPoint
from hemp_env.physics.trim import Trim, solve_trim

__all__ = [
    "GridSweep",
    "Linearisation",
    "OperatingPoint",
    "OptimisationResult",
    "Response",
    "Sensitivities",
    "SpeedSweep",
    "StabilitySummary",
    "Trim",
    "default_variables",
    "evaluate_batch",
    "linearise",
    "metrics_jacobian",
    "modes",
    "optimise",
    "parse_variable",
    "response",
    "sensitivities",
    "speed_sweep",
    "stability_summary",
    "summarise",
    "solve_trim",
    "sweep_grid",
]

"""Model-predictive steering: receding-horizon control on the linearised model of the project's
own JAX physics, with the steering limits as constraints and, on curved rows, the row ahead.

Model. The 12 states of `agents.control.lqr` (y1, beta1..beta4, x1 and y1 rates, yaw rates,
steering angle alpha with the actuator's first-order lag), discretised at `ctrl_dt` about the
straight trim as the env steps them (`agents.control.lqr.linearise`), augmented like LQI with the
previous command and the integral of the header error. On a curved row (HempHarvesterCurved-v2) the
states are the observation's row-frame quantities, and the row's curvature kappa enters as a known
input: in the Frenet frame each heading to the row turns at -v kappa (v the trim speed), the
velocity across the row at -v^2 kappa, and the row 3.3 m behind C1, where the header is, lies kappa
ds^2 / 2 left of C1's tangent (so the header error is the linear model's minus that). The curvature
over the horizon comes from the observation's preview, at C1's predicted arc lengths.

Problem. Minimise over the command increments du_0..du_(H-1) (horizon H, default 30 steps = 3 s)
the LQI stage cost of `agents.control.lqr` (the second-order expansion of the env's reward, with
the header-error integral) over the horizon plus the LQI Riccati cost-to-go at its end, subject to
|du_k| <= steering_rate_limit ctrl_dt / max_steering_angle (the command moves no faster than the
wheels can follow) and |u_k| <= 1 (the command's range), both hard bounds. The problem is a QP
with a constant Hessian (`_qp`): min 1/2 du' P du + q' du subject to l <= C du <= h, C = [I; L]
with L the running sum. It is solved by ADMM in OSQP's form (`_solve`; Stellato et al., Math.
Prog. Comp. 12, 2020) with the KKT matrix factored once per policy, warm-started from the
previous plan and multipliers shifted by one step, until its primal and dual residuals are
within `TOLERANCE` of the problem's scale (or `MAX_ITERATIONS`); jitted and vectorised over
envs. Each step reports that KKT residual and the iterations taken (`MPCState.residual`,
`.iterations`): the plan is the QP's optimum to the tolerance, not a fixed budget's result, and
the tests check it against an interior-point solution (Clarabel) where the rate and range
bounds bind. Unconstrained and with kappa = 0 the solution is the LQI law itself (test).

State estimate. Only the observation is used: a steady-state Kalman filter on the same linear
model (full-state measurement `lqr_state(obs)` with the scenario's sensor noise stds; process
noise std half of it per step; `KalmanFilter`). Assumptions: nominal field conditions (no
cross-slope, stalk density 1, no soil force: the integral absorbs what they leave), the tyres'
transient slip at equilibrium, the straight-trim speed, and the aggregate's default parameters.

Offset-free MPC (`offset_free=True`, the `mpc_of` baseline; Muske and Badgwell, J. Process
Control 12, 2002; Pannocchia and Rawlings, AIChE J. 49, 2003). The filter's model carries six
constant disturbance states d (`disturbance_inputs`): an unknown generalised acceleration on
each degree of freedom (x1, y1 and the four headings; m/s^2, rad/s^2), a random walk of std
`disturbance_std` per step. With full-state measurement the augmented pair is observable
(rank 12 + 6, test) and, as every steady state of the aggregate under constant field conditions
(cross-slope, draft, soil forces, wrong masses) is a steady state of the linear model for some d,
the filter's fixed point has no innovation. The MPC then regulates about the target
(x_s, u_s)(d_hat) (`target`: x_s = A x_s + B u_s + B_d d_hat with zero linear header error): a
constant side force leaves no steady header error without the integral (test), so the offset-free
MPC's cost is LQR's (integral_weight 0) unless asked. On a curved row the target is also the
steady turn of the curvature here (the preview's first sample, at C1 and at the header), at the
speed driven (the curvature input scales with v and v^2, `curvature_inputs`; the filter
predicts with it too), and the preview's curvature enters the horizon relative to it. The
observed header error less the model's (the header's geometry on a turn, the nonlinear steady
state) is an output disturbance, filtered (`HEADER_BIAS_GAIN`; from RTK-fixed readings only
where the fix quality is observed) and held at zero by the target:
on a 40 m arc, at the design's speed and at 60 % of it, the steady header error is under 1 mm
(test; before, a row's steady turn left 5 mm at the design speed and centimetres on slow
episodes).

    policy = MPCPolicy(params)          # EnvParams or RowEnvParams
    actions, state = policy.predict(obs, state, episode_start)
    policy = MPCPolicy(params, integral_weight=0.0, offset_free=True)      # `mpc_of`
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from agents.control.fix_aware import fix_quality_index, observes_fix_quality
from agents.control.lqr import LQI_WEIGHT, LQRPolicy, lqr_state
from agents.control.row_reference import line_curvature
from hemp_env.envs.common.gnss import FIX_QUALITY, FIXED
from hemp_env.envs.common.observation import OBS_INDEX

HORIZON = 30
"""Prediction horizon (control steps): 3 s at ctrl_dt 0.1 s."""
MAX_ITERATIONS = 500
"""Most ADMM iterations per control step (measured on 8 held-out episodes each of `typical` and
`hard`, benchmarks/mpc_optimality.py: median 18-24, and all but a few of the QPs where a bound
binds within 200)."""
TOLERANCE = {"float64": 1e-7, "float32": 1e-5}
"""ADMM stops when its primal and dual residuals (inf-norm) are below this share of the
problem's scale (OSQP's relative criterion), by JAX's float precision: float64 (x64) solves to
a relative cost gap under 1e-8, float32 (the default) to its arithmetic's floor, about 1e-5 in
the residual (measured, benchmarks/mpc_optimality.py)."""
RHO_SCALE = 0.1
"""ADMM penalty rho = RHO_SCALE trace(P) / trace(C'C) (measured: of rho 0.01 to 1000, i.e.
RHO_SCALE 3e-5 to 3.4, rho 30 (0.1) reached 1e-6 relative cost in the fewest iterations on the
QPs of 8 `typical` episodes where a bound binds)."""
RELAXATION = 1.6
"""ADMM's over-relaxation (OSQP's default)."""
SIGMA = 1e-6
"""ADMM's proximal regularisation of du (OSQP's default)."""
MEASUREMENT_FLOOR = 1e-3
"""Least measurement noise std the filter assumes (m, rad, m/s, rad/s): below every scenario's
sensor noise, it keeps the filter of a noise-free scenario well conditioned (estimate)."""
DISTURBANCE_ROWS = ("x1_rate", "y1_rate", "beta1_rate", "beta2_rate", "beta3_rate",
                    "beta4_rate")
"""States whose derivative the offset-free MPC's disturbances enter: the six accelerations."""
DISTURBANCE_STD = 0.03
"""Random-walk std per control step of each disturbance acceleration (m/s^2 or rad/s^2);
estimate: of 5e-4 to 0.3, the value that lowered both the header RMS and the steering rate
against the plain MPC on 16 validation episodes of `typical` and of `hard`."""
HEADER_BIAS_GAIN = 0.02
"""Share per control step by which the offset-free MPC's header-error bias moves to the
observed header error less the model's (a first-order filter of 5 s at ctrl_dt 0.1 s; on
`typical`'s 2 cm GNSS noise it leaves about 2 mm of noise; estimate)."""


class MPCState(NamedTuple):
    """Per-env recurrent state: x_hat (N, 12) the filtered deviation from the trim; integral
    (N,) of the header error (m s); plan (N, H) the last command increments (warm start);
    u_prev (N,) the last command; d_hat (N, n_d) the disturbance estimate (n_d = 0 unless
    offset-free); header_bias (N,) the offset-free MPC's estimate of the observed header error
    less the linear model's (m); duals (N, 2H) the QP's multipliers (warm start); residual
    (N,) the last solve's KKT residual relative to the problem's scale (converged where
    <= `TOLERANCE`) and iterations (N,) the ADMM iterations it took."""

    x_hat: np.ndarray
    integral: np.ndarray
    plan: np.ndarray
    u_prev: np.ndarray
    d_hat: np.ndarray
    header_bias: np.ndarray
    duals: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray


class KalmanFilter(NamedTuple):
    """Steady-state Kalman filter of x+ = A x + B v + G kappa + B_d d, d+ = d (+ process noise),
    y = x + noise: gain (12 + n_d, 12) on the innovation of (x, d)."""

    gain: np.ndarray

    @classmethod
    def design(cls, A: np.ndarray, measurement_std: np.ndarray,
               process_fraction: float = 0.5, B_d: np.ndarray | None = None,
               disturbance_std: float = DISTURBANCE_STD) -> KalmanFilter:
        """Process noise std `process_fraction` x the measurement's on x, `disturbance_std`
        on each disturbance (random walk); B_d (12, n_d) the disturbance inputs (None: none)."""
        n = A.shape[0]
        B_d = np.zeros((n, 0)) if B_d is None else B_d
        n_d = B_d.shape[1]
        R = np.diag(np.maximum(measurement_std, MEASUREMENT_FLOOR) ** 2)
        A_e = np.block([[A, B_d], [np.zeros((n_d, n)), np.eye(n_d)]])
        C_e = np.hstack([np.eye(n), np.zeros((n, n_d))])
        Q_e = scipy.linalg.block_diag((process_fraction ** 2) * R,
                                      disturbance_std ** 2 * np.eye(n_d))
        P = scipy.linalg.solve_discrete_are(A_e.T, C_e.T, Q_e, R)
        gain = P @ C_e.T @ np.linalg.inv(C_e @ P @ C_e.T + R)
        return cls(gain)


def curvature_inputs(model: Any) -> np.ndarray:
    """Discrete inputs (12, 2) of the row's curvature held over a control step, per unit
    v kappa (each heading turns at -v kappa relative to the row) and per unit v^2 kappa (the
    velocity across the row changes at -v^2 kappa): at speed v, G = inputs @ (v, v^2)."""
    columns = []
    for rows, value in (((1, 2, 3, 4), -1.0), ((6,), -1.0)):
        block = np.zeros((13, 13))
        block[:12, :12] = model.A_c
        block[list(rows), 12] = value
        columns.append(scipy.linalg.expm(block * model.dt)[:12, 12])
    return np.stack(columns, axis=1)


def disturbance_inputs(model: Any) -> np.ndarray:
    """Discrete inputs B_d (12, 6) of unit constant accelerations on `DISTURBANCE_ROWS` held
    over a control step (the zero-order hold of the continuous model)."""
    from agents.control.lqr import LQR_STATE_NAMES, discretise

    rows = [LQR_STATE_NAMES.index(name) for name in DISTURBANCE_ROWS]
    B_c = np.zeros((model.A_c.shape[0], len(rows)))
    B_c[rows, np.arange(len(rows))] = 1.0
    return np.hstack([discretise(model.A_c, B_c[:, [k]], model.dt)[1]
                      for k in range(len(rows))])


def target(model: Any, B_d: np.ndarray, header_shift: np.ndarray | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    """Steady state per unit input: (T_x (12, m), T_u (m,)) with x_s = T_x w,
    u_s - u* = T_u w solving x_s = A x_s + B (u_s - u*) + B_d w and
    header_row x_s + header_shift w = 0 (B_d (12, m); header_shift (m,), default 0: the
    inputs that move the header error itself, as the row's curvature does)."""
    n = model.A.shape[0]
    shift = np.zeros(B_d.shape[1]) if header_shift is None else np.asarray(header_shift)
    system = np.block([[model.A - np.eye(n), model.B],
                       [model.header_row[None], np.zeros((1, 1))]])
    solution = np.linalg.solve(system, np.vstack([-B_d, -shift[None]]))
    return solution[:n], solution[n]


def measurement_std(params: Any) -> np.ndarray:
    """Noise std (12,) of `lqr_state(obs)` for the scenario's sensors (beta2..4 are the noisy
    heading minus noisy joint angles)."""
    d = params.disturbance
    pos, head, joint, rate, vel, steer = (float(np.asarray(getattr(d, f"noise_{n}"))) for n in (
        "position", "heading", "joint", "rate", "velocity", "steering"))
    betas = [math.sqrt(head**2 + k * joint**2) for k in range(4)]
    return np.array([pos, *betas, vel, vel, rate, rate, rate, rate, steer])


class _Problem(NamedTuple):
    """The jitted problem's constant arrays: the LQI design's augmented model A_z (14, 14), B_z
    (14, 1), the curvature inputs G_z (C1's curvature) and H_z (the header's) (14,), its cost
    Q, R, S, P, the header row, kappa coefficient and weight of the header term, the increment
    bound, the trim command and the QP's constant matrices: its Hessian P (H, H), constraint
    matrix C (2H, H), ADMM penalty rho and the inverse of P + sigma I + rho C'C."""

    A_z: jax.Array
    B_z: jax.Array
    G_z: jax.Array
    H_z: jax.Array
    Q: jax.Array
    R: jax.Array
    S: jax.Array
    P: jax.Array
    header_row: jax.Array
    header_kappa: jax.Array
    header_weight: jax.Array
    du_max: jax.Array
    u_trim: jax.Array
    hessian: jax.Array
    constraints: jax.Array
    rho: jax.Array
    kkt_inverse: jax.Array


def _augmented(problem: _Problem, z: jax.Array, v: jax.Array, kappa: jax.Array,
               kappa_header: jax.Array) -> jax.Array:
    """One step of the augmented deviation z = (x - x*, u_prev - u*[, integral]) (13 or 14,)."""
    return (problem.A_z @ z + problem.B_z[:, 0] * v + problem.G_z * kappa
            + problem.H_z * kappa_header)


def _cost(problem: _Problem, increments: jax.Array, z0: jax.Array, kappa: jax.Array,
          kappa_header: jax.Array, u_shift: jax.Array) -> jax.Array:
    """Predicted cost (scalar) of command increments (H,) from z0 (13 or 14,); kappa,
    kappa_header (H,) the row curvature at C1 and at the header's midpoint to C1 along the
    horizon; u_shift: the command of z's origin less u* (the offset-free target, else 0)."""
    v = z0[12] + jnp.cumsum(increments)  # command deviations u_k - u*

    def stage(z, inputs):
        v_k, k_k, kh_k = inputs
        linear = problem.header_row @ z[:12]
        header = linear + problem.header_kappa * kh_k
        cost = z @ problem.Q @ z + problem.R[0, 0] * v_k**2 + 2.0 * (z @ problem.S[:, 0]) * v_k
        # Q weighs the header error's linear part; with curvature the error is `header`
        cost = cost + problem.header_weight * (header**2 - linear**2)
        return _augmented(problem, z, v_k, k_k, kh_k), cost

    z_end, costs = jax.lax.scan(stage, z0, (v, kappa, kappa_header))
    return jnp.sum(costs) + z_end @ problem.P @ z_end


def _qp(problem: _Problem, z0: jax.Array, kappa: jax.Array, kappa_header: jax.Array,
        u_shift: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """The QP of one env: (q (H,), constant (scalar), l (2H,), h (2H,)) with
    `_cost(du) = 1/2 du' P du + q' du + constant` and the bounds l <= C du <= h of the rate
    (|du| <= du_max) and the range (|u_prev + cumsum(du)| <= 1, u_prev the last command)."""
    horizon = problem.hessian.shape[0]
    zero = jnp.zeros(horizon)
    constant, q = jax.value_and_grad(_cost, argnums=1)(problem, zero, z0, kappa, kappa_header,
                                                       u_shift)
    u_prev = z0[12] + problem.u_trim + u_shift
    rate = jnp.full(horizon, problem.du_max)
    lower = jnp.concatenate([-rate, jnp.full(horizon, -1.0 - u_prev)])
    upper = jnp.concatenate([rate, jnp.full(horizon, 1.0 - u_prev)])
    return q, constant, lower, upper


_qps = jax.jit(jax.vmap(_qp, in_axes=(None, 0, 0, 0, 0)))
"""`_qp` of N envs (jitted)."""


@partial(jax.jit, static_argnames=("max_iterations",))
def _solve(problem: _Problem, z0: jax.Array, plan: jax.Array, duals: jax.Array,
           kappa: jax.Array, kappa_header: jax.Array, u_shift: jax.Array, max_iterations: int,
           tolerance: float) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """ADMM (OSQP's iteration) on each env's QP (`_qp`) from the warm start (plan (N, H),
    duals (N, 2H)): (increments (N, H) within the bounds, duals (N, 2H), KKT residual (N,)
    relative to the problem's scale, iterations (N,))."""
    P, C, rho, K = problem.hessian, problem.constraints, problem.rho, problem.kkt_inverse
    alpha = RELAXATION

    def one(z0_i, plan_i, duals_i, kappa_i, kappa_header_i, u_shift_i):
        q, _, lower, upper = _qp(problem, z0_i, kappa_i, kappa_header_i, u_shift_i)
        x = jnp.clip(plan_i, -problem.du_max, problem.du_max)
        z = jnp.clip(C @ x, lower, upper)

        def residual(x, z, y):
            Cx, Px, Cy = C @ x, P @ x, C.T @ y
            # OSQP's scaled residuals, the scales floored at 1 (a command unit; a cost per
            # command unit)
            primal = jnp.max(jnp.abs(Cx - z)) / jnp.maximum(
                jnp.maximum(jnp.max(jnp.abs(Cx)), jnp.max(jnp.abs(z))), 1.0)
            dual = jnp.max(jnp.abs(Px + q + Cy)) / jnp.maximum(jnp.maximum(
                jnp.max(jnp.abs(Px)), jnp.maximum(jnp.max(jnp.abs(Cy)), jnp.max(jnp.abs(q)))),
                1.0)
            return jnp.maximum(primal, dual)

        def body(carry):
            x, z, y, k, _ = carry
            x_tilde = K @ (SIGMA * x - q + C.T @ (rho * z - y))
            z_relaxed = alpha * (C @ x_tilde) + (1.0 - alpha) * z
            x = alpha * x_tilde + (1.0 - alpha) * x
            z_next = jnp.clip(z_relaxed + y / rho, lower, upper)
            y = y + rho * (z_relaxed - z_next)
            return x, z_next, y, k + 1, residual(x, z_next, y)

        def running(carry):
            return (carry[3] < max_iterations) & (carry[4] > tolerance)

        start = (x, z, duals_i, jnp.zeros((), jnp.int32), residual(x, z, duals_i))
        x, z, y, k, r = jax.lax.while_loop(running, body, start)
        # z holds C du within the bounds: its rate rows are the increments
        return z[:plan_i.shape[0]], y, r, k

    return jax.vmap(one)(z0, plan, duals, kappa, kappa_header, u_shift)


class MPCPolicy:
    """Linear MPC with constraints, preview and a Kalman filter; SB3 `predict` interface (the
    recurrent `state` is an `MPCState`, reset where `episode_start`). See the module docstring.

    Args: params (`EnvParams` of the straight row or `RowEnvParams` of curved rows), horizon
    (steps), iterations (the most ADMM iterations per step), tolerance (the KKT residual at which a
    solve stops, relative to the problem's scale; default `TOLERANCE` of JAX's precision),
    integral_weight (the LQI integral weight; 0: LQR's cost, no integral), offset_free (disturbance
    states in the filter and the target they imply), disturbance_std (their random-walk std per
    step, m/s^2 or rad/s^2).
    """

    def __init__(self, params: Any, horizon: int = HORIZON, iterations: int = MAX_ITERATIONS,
                 integral_weight: float = LQI_WEIGHT, offset_free: bool = False,
                 disturbance_std: float = DISTURBANCE_STD, tolerance: float | None = None
                 ) -> None:
        if int(horizon) < 1 or int(iterations) < 1:
            raise ValueError(f"horizon and iterations must be >= 1, got {horizon}, {iterations}")
        if tolerance is None:
            tolerance = TOLERANCE[str(jnp.zeros(()).dtype)]
        if not tolerance > 0:
            raise ValueError(f"tolerance must be > 0, got {tolerance}")
        self.tolerance = float(tolerance)
        if not integral_weight >= 0:
            raise ValueError(f"integral_weight must be >= 0, got {integral_weight}")
        if not disturbance_std > 0:
            raise ValueError(f"disturbance_std must be > 0, got {disturbance_std}")
        self.horizon, self.iterations = int(horizon), int(iterations)
        self.lqi = LQRPolicy(params, integral_weight=integral_weight)
        self.integral = self.lqi.integral
        self.preview = self.lqi.preview
        env = self.lqi.params
        design, model = self.lqi.design, self.lqi.design.model
        size = design.A_z.shape[0]
        p = env.aggregate
        self.alpha_max = float(np.asarray(p.max_steering_angle))
        self.header_offset = float(np.asarray(p.header_offset))
        speed = float(model.trim.speed)
        # curvature input: headings turn at -v kappa, the cross-row velocity at -v^2 kappa
        self.G_speed = curvature_inputs(model)
        G = self.G_speed @ np.array([speed, speed**2])
        # the row behind C1, where the header is, lies kappa ds^2 / 2 left of C1's tangent
        ds = float(np.asarray(p.l)[0] - np.asarray(p.a)[0] + np.asarray(p.header_behind))
        header_kappa = -0.5 * ds**2
        du_max = (float(np.asarray(env.steering_rate_limit)) * model.dt / self.alpha_max)
        H_z = np.zeros(size)
        if self.integral:
            H_z[13] = model.dt * header_kappa
        problem = _Problem(
            A_z=jnp.asarray(design.A_z), B_z=jnp.asarray(design.B_z),
            G_z=jnp.asarray(np.concatenate([G, np.zeros(size - 12)])), H_z=jnp.asarray(H_z),
            Q=jnp.asarray(design.Q), R=jnp.asarray(design.R), S=jnp.asarray(design.S),
            P=jnp.asarray(design.P), header_row=jnp.asarray(model.header_row),
            header_kappa=jnp.asarray(header_kappa),
            header_weight=jnp.asarray(design.weights.header),
            du_max=jnp.asarray(du_max), u_trim=jnp.asarray(model.u_trim),
            hessian=jnp.zeros((self.horizon, self.horizon)),
            constraints=jnp.zeros((2 * self.horizon, self.horizon)), rho=jnp.asarray(1.0),
            kkt_inverse=jnp.zeros((self.horizon, self.horizon)))
        zero = jnp.zeros(self.horizon)
        hessian = np.asarray(jax.hessian(_cost, argnums=1)(problem, zero, jnp.zeros(size), zero,
                                                           zero, jnp.zeros(())), np.float64)
        self.hessian = 0.5 * (hessian + hessian.T)
        # the rate rows (du itself) and the range rows (the running sum of du)
        self.constraints = np.vstack([np.eye(self.horizon),
                                      np.tril(np.ones((self.horizon, self.horizon)))])
        gram = self.constraints.T @ self.constraints
        self.rho = RHO_SCALE * float(np.trace(self.hessian) / np.trace(gram))
        kkt = self.hessian + SIGMA * np.eye(self.horizon) + self.rho * gram
        self.problem = problem._replace(
            hessian=jnp.asarray(self.hessian), constraints=jnp.asarray(self.constraints),
            rho=jnp.asarray(self.rho), kkt_inverse=jnp.asarray(np.linalg.inv(kkt)))
        self.model = model
        self.offset_free = bool(offset_free)
        self.B_d = disturbance_inputs(model) if self.offset_free else np.zeros((12, 0))
        self.target_x, self.target_u = target(model, self.B_d)
        # the steady turn of the row's curvature at C1 (input G) and at the header (its
        # kappa ds^2 / 2 shift of the header error): the offset-free target includes it
        # and the output disturbance of the header error (a shift of 1 per unit); per unit
        # v kappa and v^2 kappa, so that the turn is the one at the speed driven
        self.turn_x, self.turn_u = target(model, np.hstack([self.G_speed, np.zeros((12, 2))]),
                                          np.array([0.0, 0.0, header_kappa, 1.0]))
        self.header_kappa = header_kappa
        # the output disturbance learns only from RTK-fixed readings, where the fix is observed
        self.fix_flag = fix_quality_index(params) if observes_fix_quality(params) else None
        self.filter = KalmanFilter.design(model.A, measurement_std(env), B_d=self.B_d,
                                          disturbance_std=disturbance_std)
        self.G = G
        self.dt = model.dt
        self.integral_limit = self.lqi.integral_limit

    def _curvatures(self, obs: np.ndarray, speed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Line curvature (N, H) at C1's and at the header-C1 midpoint's predicted positions."""
        n = obs.shape[0]
        if self.preview is None:
            zero = np.zeros((n, self.horizon))
            return zero, zero
        travel = np.maximum(speed, 0.0)[:, None] * self.dt * np.arange(self.horizon)[None]
        c1 = self.preview.c1_ahead + travel
        mid = 0.5 * self.preview.c1_ahead + travel
        return (line_curvature(self.preview.curvature(obs, c1), self.header_offset),
                self.preview.curvature(obs, mid))

    def predict(self, observation: np.ndarray, state: MPCState | None = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, MPCState]:
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float64))
        n = obs.shape[0]
        model = self.model
        n_d = self.B_d.shape[1]
        measured = lqr_state(obs) - model.x_trim
        u_prev = obs[:, OBS_INDEX["last_command"]]
        kappa, kappa_mid = self._curvatures(obs, obs[:, OBS_INDEX["speed"]])
        fresh = np.ones(n, bool) if state is None else (
            np.zeros(n, bool) if episode_start is None else np.asarray(episode_start, bool))
        if state is None:
            state = MPCState(measured.copy(), np.zeros(n), np.zeros((n, self.horizon)),
                             u_prev.copy(), np.zeros((n, n_d)), np.zeros(n),
                             np.zeros((n, 2 * self.horizon)), np.zeros(n), np.zeros(n, np.int64))
        # Kalman filter: predict with the last command, the curvature and the disturbance,
        # correct (x, d) with the observation
        speed = obs[:, OBS_INDEX["speed"]]
        # the offset-free filter turns at the speed driven, the plain one at the trim's
        turning = (kappa[:, :1] * (np.stack([speed, speed**2], 1) @ self.G_speed.T)
                   if self.offset_free else kappa[:, :1] * self.G[None])
        predicted = (state.x_hat @ model.A.T + (state.u_prev - model.u_trim)[:, None]
                     * model.B[:, 0][None] + turning + state.d_hat @ self.B_d.T)
        correction = (measured - predicted) @ self.filter.gain.T
        x_hat = np.where(fresh[:, None], measured, predicted + correction[:, :12])
        d_hat = np.where(fresh[:, None], 0.0, state.d_hat + correction[:, 12:])
        integral = np.where(fresh, 0.0, state.integral)
        plan = np.where(fresh[:, None], 0.0, state.plan)
        duals = np.where(fresh[:, None], 0.0, state.duals)
        # regulate about the target that the disturbance estimate implies (0 if none); the
        # offset-free one about the steady turn of the row's curvature here too, with the
        # preview's curvature relative to it
        x_s, u_s = d_hat @ self.target_x.T, d_hat @ self.target_u
        header_bias = state.header_bias
        if self.offset_free:
            here = np.stack([kappa[:, 0], kappa_mid[:, 0]], axis=1)
            turn = np.stack([speed * here[:, 0], speed**2 * here[:, 0]], axis=1)
            # what the model misses of the observed header error (the header's geometry on
            # a turn, the nonlinear steady state) is an output disturbance, held at zero too
            modelled = x_hat @ model.header_row + self.header_kappa * here[:, 1]
            error = obs[:, OBS_INDEX["header_error"]]
            trusted = (np.ones(n, bool) if self.fix_flag is None
                       else obs[:, self.fix_flag] == FIX_QUALITY[FIXED])
            header_bias = np.where(fresh, 0.0, np.where(trusted, header_bias + HEADER_BIAS_GAIN * (
                error - modelled - header_bias), header_bias))
            steady = np.concatenate([turn, here[:, 1:], header_bias[:, None]], axis=1)
            x_s, u_s = x_s + steady @ self.turn_x.T, u_s + steady @ self.turn_u
            kappa, kappa_mid = kappa - here[:, :1], kappa_mid - here[:, 1:]
        parts = [x_hat - x_s, (u_prev - model.u_trim - u_s)[:, None]]
        if self.integral:
            parts.append(integral[:, None])
        z0 = np.concatenate(parts, 1)
        increments, duals, residual, iterations = (np.asarray(a) for a in self.solve(
            z0, plan, duals, kappa, kappa_mid, u_s))
        u = np.clip(u_prev + increments[:, 0], -1.0, 1.0)
        if self.integral:
            integral = self.lqi.next_integral(obs, integral)
        # the warm start of the next step: the plan and its multipliers shifted by one step
        plan = np.concatenate([increments[:, 1:], np.zeros((n, 1))], axis=1)
        h = self.horizon
        duals = np.concatenate([duals[:, 1:h], np.zeros((n, 1)), duals[:, h + 1:],
                                np.zeros((n, 1))], axis=1)
        return u.astype(np.float32)[:, None], MPCState(x_hat, integral, plan, u, d_hat,
                                                        header_bias, duals, residual,
                                                        iterations)

    def solve(self, z0: np.ndarray, plan: np.ndarray, duals: np.ndarray, kappa: np.ndarray,
              kappa_header: np.ndarray, u_shift: np.ndarray) -> tuple[jax.Array, ...]:
        """The QP of each env from its augmented deviation z0 (N, 13 or 14), warm start (plan
        (N, H), duals (N, 2H)), curvatures (N, H) and command shift (N,): (increments (N, H),
        duals (N, 2H), KKT residual (N,), iterations (N,)); see `_solve`."""
        return _solve(self.problem, jnp.asarray(z0), jnp.asarray(plan), jnp.asarray(duals),
                      jnp.asarray(kappa), jnp.asarray(kappa_header), jnp.asarray(u_shift),
                      self.iterations, self.tolerance)

    def qp(self, z0: np.ndarray, kappa: np.ndarray, kappa_header: np.ndarray,
           u_shift: np.ndarray) -> tuple[np.ndarray, ...]:
        """The QPs that `solve` solves, for an exact solver to check: (q (N, H), constant (N,),
        lower (N, 2H), upper (N, 2H)) with P = `self.hessian`, C = `self.constraints`."""
        return tuple(np.asarray(a) for a in _qps(self.problem, jnp.asarray(z0),
                                                  jnp.asarray(kappa),
                                                  jnp.asarray(kappa_header),
                                                  jnp.asarray(u_shift)))

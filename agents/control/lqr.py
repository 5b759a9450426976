"""Steady straight motion (trim) and an LQR steering controller from the linearised aggregate.

Trim. In steady straight motion along +x every body keeps a constant crab angle beta_i and the
wheels a constant steering angle alpha that balance the yawing moment of the offset header draft.
With `q = (0, y1, beta1..beta4)`, `qd = (V, 0, 0, 0, 0, 0)` the six equations of motion give
`qdd = 0` for the six unknowns `(beta1..beta4, alpha, V)` (the drive setting of the parameters
fixes the speed V); `straight_trim` takes them from `hemp_env.physics.trim.solve_trim`.

Linear model. States (`LQR_STATE_NAMES`): x = (y1, beta1..beta4, x1_rate, y1_rate, beta1_rate..
beta4_rate, alpha), the aggregate's 12 states less the along-row position x1 (the equations do not
depend on it) plus the steering actuator, a first-order lag `alpha' = (u alpha_max - alpha) / tau`
of the command u (the env's saturating law `alpha' = r tanh((u alpha_max - alpha) / (tau r))`,
linearised). The physics model of `hemp_env.physics.linearise` at the trim gives the continuous
`A_c, B_c` (`actuated_model`). The env holds each command for one control step `ctrl_dt` and
integrates the physics and the actuator together in the same RK stages; `discretise` is the exact
zero-order hold of that one ODE over `ctrl_dt` (Van Loan's block exponential) to give the discrete
`A, B`. The actuator's rate limit is left out of the linear model (it binds only for changes above
2.5 deg per control step).

LQR. The cost is the second-order expansion of the env's reward: a reward term
`w exp(-0.5 (e / s)^2)` is `w - 0.5 w e^2 / s^2 + ...`, so the stage cost weights `e^2` by
`w / s^2` for the header error, y1, beta1, the joint angles (mean square), the yaw rates (mean
square) and the command change `u_k - u_(k-1)` (the previous command is a state of the augmented
model). With `integral_weight > 0` the integral of the header error is a further state (LQI):
constant disturbances (cross-slope, a denser crop) then leave no steady header offset. The gain
comes from the discrete algebraic Riccati equation (`scipy.linalg.solve_discrete_are`).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from hemp_env.envs.common.env_params import EnvParams
from hemp_env.envs.common.observation import OBS_INDEX, header_error
from hemp_env.envs.common.rewards import RewardParams
from hemp_env.physics.forces import FieldConditions
from hemp_env.physics.linearise import linearise_dynamics
from hemp_env.physics.params import AggregateParams
from hemp_env.physics.trim import Trim, check_trim, solve_trim, trim_state

LQR_STATE_NAMES = ("y1", "beta1", "beta2", "beta3", "beta4", "x1_rate", "y1_rate",
                   "beta1_rate", "beta2_rate", "beta3_rate", "beta4_rate", "alpha")
"""States of the linear model (SI units, radians)."""
N_LQR = len(LQR_STATE_NAMES)
LQI_WEIGHT = 1.0
"""Weight of the header-error integral of the LQI design (`LQRWeights.integral`): the `lqi`
baseline, the LQI inside the residual agents and the MPC's cost."""


def _float64(tree: Any) -> Any:
    return jax.tree_util.tree_map(lambda x: jnp.asarray(np.asarray(x, np.float64)), tree)


class StraightTrim(NamedTuple):
    """Steady straight motion along +x (SI, radians), with the drive setting of the params.

    beta (4,): crab angles beta1..beta4; alpha: steering angle; speed: travel speed (m/s);
    y1: tractor offset that puts the header on its strip centre (header error 0); residual:
    largest generalised force imbalance |Q - h| left by the solver (N, N m).
    """

    beta: np.ndarray
    alpha: float
    speed: float
    y1: float
    residual: float

    def state(self) -> np.ndarray:
        """Full physics state (12,) = (q, qd) of the trim (x1 = 0)."""
        q = np.concatenate([[0.0, self.y1], self.beta])
        qd = np.zeros(6)
        qd[0] = self.speed
        return np.concatenate([q, qd])


@jax.jit
def _trim_and_offset(p: AggregateParams) -> tuple[Trim, jax.Array]:
    """`physics.trim.solve_trim` holding the drive, and the header error at y1 = 0."""
    trim = solve_trim(p, hold_drive=True)
    return trim, header_error(p, trim_state(trim)[:6], p.header_offset)


def straight_trim(p: AggregateParams) -> StraightTrim:
    """The trim of `physics.trim` (float64) at the parameters' own drive setting, with the
    lateral offset y1 that puts the header on its strip.

    Raises `ValueError` if the solver does not converge (no straight-motion equilibrium).
    """
    with jax.enable_x64(True):
        trim, offset = _trim_and_offset(_float64(p))
        check_trim(trim)
        beta = np.asarray(trim.beta, np.float64)
        values = (float(trim.alpha), float(trim.speed), float(offset), float(trim.residual))
    alpha, speed, offset, residual = values
    return StraightTrim(beta=beta, alpha=alpha, speed=speed, y1=-offset, residual=residual)


class LinearModel(NamedTuple):
    """Discrete linear model at `ctrl_dt` about the trim (states `LQR_STATE_NAMES`).

    x_(k+1) - x* = A (x_k - x*) + B (u_k - u*); A_c, B_c the continuous model; x_trim (12,),
    u_trim the command holding the trim; header_row (12,): header error = header_row @ (x - x*)
    to first order; dt: control period (s).
    """

    A: np.ndarray
    B: np.ndarray
    A_c: np.ndarray
    B_c: np.ndarray
    x_trim: np.ndarray
    u_trim: float
    header_row: np.ndarray
    trim: StraightTrim
    dt: float


@jax.jit
def _linear_physics(p: AggregateParams, state: jax.Array, alpha: jax.Array
                    ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(A (12, 12), B (12,)) of `physics.linearise` under nominal conditions, and the gradient
    (12,) of the header error wrt the state."""
    full = linearise_dynamics(p, state, alpha, FieldConditions.nominal())
    header_row = jax.grad(lambda x: header_error(p, x[:6], p.header_offset))(state)
    return full.A, full.B, header_row


def actuated_model(A: np.ndarray, B: np.ndarray, alpha_max: float, tau: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A_c (12, 12), B_c (12, 1)) in `LQR_STATE_NAMES` from the physics model
    (A (12, 12), B (12,) per rad): x1 dropped (nothing depends on it), the steering angle a
    state with the actuator's first-order lag `alpha' = (u alpha_max - alpha) / tau`."""
    A_c = np.zeros((N_LQR, N_LQR))
    A_c[:11, :11] = A[1:, 1:]
    A_c[:11, 11] = B[1:]
    A_c[11, 11] = -1.0 / tau
    B_c = np.zeros((N_LQR, 1))
    B_c[11, 0] = alpha_max / tau
    return A_c, B_c


def discretise(A_c: np.ndarray, B_c: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete (A (n, n), B (n, 1)) of `x' = A_c x + B_c u` with u held over `dt` s: the exact
    zero-order hold, `expm([[A_c, B_c], [0, 0]] dt)` (Van Loan)."""
    n = A_c.shape[0]
    block = np.zeros((n + 1, n + 1))
    block[:n, :n] = A_c
    block[:n, n] = B_c[:, 0]
    exponential = scipy.linalg.expm(block * dt)
    return exponential[:n, :n], exponential[:n, n:]


def _key(*trees: Any) -> bytes:
    """A cache key of concrete pytrees (their values and dtypes)."""
    leaves = [x for tree in trees for x in jax.tree_util.tree_leaves(tree)]
    return b"".join(np.asarray(x, np.float64).tobytes() for x in leaves)


_TRIMS: dict[bytes, StraightTrim] = {}
_MODELS: dict[tuple[Any, ...], LinearModel] = {}


def cached_trim(p: AggregateParams) -> StraightTrim:
    """`straight_trim(p)`, computed once per parameter set in this process."""
    key = _key(p)
    if key not in _TRIMS:
        _TRIMS[key] = straight_trim(p)
    return _TRIMS[key]


def linearise(params: EnvParams) -> LinearModel:
    """Linear model of the nominal aggregate with its steering actuator about straight motion
    at working speed (`hemp_env.physics.linearise`, discretised exactly at ctrl_dt with
    the actuator); cached per aggregate, actuator and timing in this process."""
    key = (_key(params.aggregate, params.steering_time_constant), params.ctrl_dt)
    if key not in _MODELS:
        _MODELS[key] = _linearise(params)
    return _MODELS[key]


def _linearise(params: EnvParams) -> LinearModel:
    p = params.aggregate
    trim = cached_trim(p)
    alpha_max = float(np.asarray(p.max_steering_angle))
    tau = float(np.asarray(params.steering_time_constant))
    if tau <= 0:
        raise ValueError("the LQR model needs steering_time_constant > 0 (first-order lag)")
    x_trim = np.concatenate([trim.state()[1:], [trim.alpha]])
    u_trim = trim.alpha / alpha_max
    with jax.enable_x64(True):
        linear = _linear_physics(_float64(p), jnp.asarray(trim.state()), jnp.asarray(trim.alpha))
        A_full, B_full, header_full = (np.asarray(a, np.float64) for a in linear)
    A_c, B_c = actuated_model(A_full, B_full, alpha_max, tau)
    header_row = np.concatenate([header_full[1:], [0.0]])
    dt = float(params.ctrl_dt)
    A, B = discretise(A_c, B_c, dt)
    return LinearModel(A=A, B=B, A_c=A_c, B_c=B_c, x_trim=x_trim, u_trim=u_trim,
                       header_row=header_row, trim=trim, dt=dt)


@dataclasses.dataclass(frozen=True)
class LQRWeights:
    """Stage-cost weights (per control step) on squared errors; `from_reward` derives them
    from the env reward (w / s^2 per term). command: weight on u^2 (small, for a well-posed
    Riccati equation); integral: weight on the squared header-error integral (m^2 s^2), 0 for
    plain LQR."""

    header: float
    lateral: float
    heading: float
    joint: float
    rate: float
    smooth: float
    command: float = 1e-3
    integral: float = 0.0

    @classmethod
    def from_reward(cls, params: EnvParams, integral: float = 0.0) -> LQRWeights:
        """The weights of the kernel reward of `params` (`RewardParams`); for the task reward
        (`TaskRewardParams`) those of the default kernel reward, so that the classical designs
        are the same on every version of a task."""
        r = params.reward if isinstance(params.reward, RewardParams) else RewardParams.default()
        names = ("header", "lateral", "heading", "joint", "rate", "smooth")
        total = sum(float(np.asarray(getattr(r, f"{n}_weight"))) for n in names)
        values = {n: float(np.asarray(getattr(r, f"{n}_weight"))) / total
                  / float(np.asarray(getattr(r, f"{n}_scale"))) ** 2 for n in names}
        return cls(**values, integral=integral)

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"LQR weight '{f.name}' must be finite and >= 0, got {value}")
        if self.command + self.smooth <= 0:
            raise ValueError("LQR weights 'command' and 'smooth' must not both be zero")


class LQRDesign(NamedTuple):
    """The augmented model z = (x - x*, u_prev - u*, [integral]) and its LQR solution.

    u = u* - K z; A_z, B_z the augmented discrete model; P the Riccati solution;
    closed_loop = A_z - B_z K (its spectral radius is below 1 for a stabilising gain); Q, R, S
    the stage cost z' Q z + v' R v + 2 z' S v of v = u - u*.
    """

    K: np.ndarray
    A_z: np.ndarray
    B_z: np.ndarray
    P: np.ndarray
    closed_loop: np.ndarray
    model: LinearModel
    weights: LQRWeights
    Q: np.ndarray
    R: np.ndarray
    S: np.ndarray

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop))))


def design_lqr(model: LinearModel, weights: LQRWeights) -> LQRDesign:
    """Solve the discrete Riccati equation of the augmented model for `weights`."""
    weights.validate()
    n = N_LQR
    integral = weights.integral > 0
    size = n + 1 + int(integral)
    A_z = np.zeros((size, size))
    B_z = np.zeros((size, 1))
    A_z[:n, :n] = model.A
    B_z[:n] = model.B
    B_z[n] = 1.0  # the command becomes the next step's previous command
    if integral:
        A_z[n + 1, :n] = model.dt * model.header_row
        A_z[n + 1, n + 1] = 1.0
    index = {name: i for i, name in enumerate(LQR_STATE_NAMES)}
    Q = np.zeros((size, size))
    h = np.zeros(size)
    h[:n] = model.header_row
    Q += weights.header * np.outer(h, h)
    Q[index["y1"], index["y1"]] += weights.lateral
    Q[index["beta1"], index["beta1"]] += weights.heading
    for k in range(3):
        row = np.zeros(size)
        row[index[f"beta{k + 1}"]], row[index[f"beta{k + 2}"]] = 1.0, -1.0
        Q += weights.joint / 3.0 * np.outer(row, row)
    for k in range(4):
        Q[index[f"beta{k + 1}_rate"], index[f"beta{k + 1}_rate"]] += weights.rate / 4.0
    Q[n, n] += weights.smooth
    if integral:
        Q[n + 1, n + 1] += weights.integral
    R = np.array([[weights.smooth + weights.command]])
    S = np.zeros((size, 1))
    S[n, 0] = -weights.smooth  # (u - u_prev)^2 = u^2 - 2 u u_prev + u_prev^2
    P = scipy.linalg.solve_discrete_are(A_z, B_z, Q, R, s=S)
    K = np.linalg.solve(R + B_z.T @ P @ B_z, B_z.T @ P @ A_z + S.T)
    return LQRDesign(K=K, A_z=A_z, B_z=B_z, P=P, closed_loop=A_z - B_z @ K, model=model,
                     weights=weights, Q=Q, R=R, S=S)


def integral_limit(K: Any, xp: Any = np) -> Any:
    """The anti-windup clamp (m s) of LQI's integral for the gain K (14,): the integral whose
    contribution K[-1] x integral is the whole command range 1."""
    return 1.0 / xp.maximum(xp.abs(K[-1]), 1e-12)


def lqr_state(obs: Any, xp: Any = np) -> Any:
    """LQR states (N, 12) from observations (N, d): x1_rate from the forward speed and y1_rate.
    `xp`: the array module (numpy, or jax.numpy inside jit)."""
    i = OBS_INDEX
    beta1 = obs[:, i["beta1"]]
    y1_rate = obs[:, i["y1_rate"]]
    x1_rate = (obs[:, i["speed"]] - y1_rate * xp.sin(beta1)) / xp.cos(beta1)
    return xp.stack([obs[:, i["y1"]], beta1, obs[:, i["beta2"]], obs[:, i["beta3"]],
                     obs[:, i["beta4"]], x1_rate, y1_rate, obs[:, i["beta1_rate"]],
                     obs[:, i["beta2_rate"]], obs[:, i["beta3_rate"]],
                     obs[:, i["beta4_rate"]], obs[:, i["steering_angle"]]], axis=1)


class LQRPolicy:
    """LQR (or LQI) steering from the full observed state; SB3 `predict` interface.

    u = u* - K z with z = (x - x*, u_prev - u*[, integral of the header error]); the integral
    is the policy's recurrent `state` (reset where `episode_start`), clamped by anti-windup to
    the range whose contribution fits in the command range.

    Args: params (EnvParams: aggregate, actuator, reward and ctrl_dt; or HempHarvesterCurved-v2's
    `RowEnvParams`), integral_weight (0: plain LQR; > 0: LQI), weights (override the
    reward-derived `LQRWeights`), gain_factors (13 or 14,): elementwise factors on the
    designed gain (the gradient-tuned LQI, `agents.control.lqi_tuned`; None: 1).

    On a curved row the controller works about the row's steady turn: the reference x*, u* of the
    straight trim is moved by the kinematic steady turn (`agents.control.row_reference.steady_turn`)
    on the curvature of the tractor's line at C1 (from the observation's preview): the steering
    angle and heading of the turn, its joint angles, the yaw rates speed x curvature, and a tractor
    offset that cancels the header's off-tracking (so the reference puts the header, not the
    tractor, on the row). The gain is the straight-motion gain.
    """

    def __init__(self, params: Any, integral_weight: float = 0.0,
                 weights: LQRWeights | None = None, gain_factors: Any = None) -> None:
        from agents.control.row_reference import split_params

        params, self.preview = split_params(params)
        self.params = params
        self.weights = weights or LQRWeights.from_reward(params, integral=integral_weight)
        self.design = design_lqr(linearise(params), self.weights)
        self.K = self.design.K.reshape(-1)
        if gain_factors is not None:
            factors = np.asarray(gain_factors, np.float64).reshape(-1)
            if factors.shape != self.K.shape or not np.all(np.isfinite(factors)):
                raise ValueError(f"gain_factors must be {self.K.size} finite numbers (one per "
                                 f"gain), got shape {factors.shape}")
            self.K = self.K * factors
        self.integral = self.weights.integral > 0
        self.dt = float(params.ctrl_dt)
        self.integral_limit = integral_limit(self.K) if self.integral else 0.0

    def command(self, obs: Any, integral: Any = None, xp: Any = np, gain: Any = None) -> Any:
        """The law u = clip(u* - K z, -1, 1) (N,) for observations (N, d) and, for LQI, the
        header-error integrals (N,) (m s). `xp`: the array module (numpy, or jax.numpy inside
        jit); the gains are float64 numpy, cast to the observations' dtype; `gain` (13 or 14,)
        replaces K (e.g. a traced gain being tuned)."""
        K = self.K if gain is None else gain
        x_ref, u_ref = self.reference(obs, xp)
        x = lqr_state(obs, xp) - x_ref
        u_prev = obs[:, OBS_INDEX["last_command"]] - u_ref
        parts = [x, u_prev[:, None]]
        if self.integral:
            parts.append(xp.reshape(integral, (-1, 1)).astype(x.dtype))
        z = xp.concatenate(parts, axis=1)
        return xp.clip(u_ref - z @ K.astype(z.dtype), -1.0, 1.0)

    def next_integral(self, obs: Any, integral: Any, xp: Any = np, limit: Any = None) -> Any:
        """The integral (N,) after this step's header error, clamped (anti-windup) to the
        range whose contribution fits in the command range (`limit`, m s: that of another
        gain, `integral_limit`)."""
        limit = self.integral_limit if limit is None else limit
        error = obs[:, OBS_INDEX["header_error"]].astype(integral.dtype)
        return xp.clip(integral + self.dt * error, -limit, limit)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, Any]:
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float64))
        if not self.integral:
            return self.command(obs).astype(np.float32)[:, None], None
        n = obs.shape[0]
        integral = np.zeros(n) if state is None else np.asarray(state, np.float64).copy()
        if episode_start is not None:
            integral[np.asarray(episode_start, bool)] = 0.0
        u = self.command(obs, integral)
        return u.astype(np.float32)[:, None], self.next_integral(obs, integral)

    def reference(self, obs: Any, xp: Any = np) -> tuple[Any, Any]:
        """(x* (N, 12) or (12,), u* (N,) or scalar): the straight trim, moved on curved rows by the
        steady turn on the curvature of the tractor's line at C1. `xp`: the array module of `obs`
        (numpy, or jax.numpy inside jit)."""
        model = self.design.model
        if self.preview is None:
            return model.x_trim, model.u_trim
        from agents.control.row_reference import line_curvature, steady_turn

        p = self.params.aggregate
        kappa = line_curvature(self.preview.curvature(obs, self.preview.c1_ahead),
                               float(np.asarray(p.header_offset)), xp)
        turn = steady_turn(p, kappa, xp)
        n = kappa.shape[0]
        heading = turn.heading[:, None] - xp.concatenate(
            [xp.zeros((n, 1)), xp.cumsum(turn.joints, axis=1)], axis=1)
        rate = obs[:, OBS_INDEX["speed"]] * kappa
        delta = xp.concatenate([-turn.header_error[:, None], heading,
                                xp.zeros((n, 2)), xp.repeat(rate[:, None], 4, axis=1),
                                turn.alpha[:, None]], axis=1)
        alpha_max = float(np.asarray(p.max_steering_angle))
        return model.x_trim + delta, model.u_trim + turn.alpha / alpha_max

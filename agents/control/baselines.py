"""Baseline steering policies with SB3's `predict(obs, state, episode_start, deterministic)`.

- `FixedAlpha`: a constant steering angle (alpha = 0 included).
- `calibrated_alpha` / `FixedAlpha.calibrated`: the constant angle that holds the nominal
  aggregate straight against the offset header draft, found by root finding through the
  simulator (see `calibrated_alpha`).
- `Stanley`, `PurePursuit`: the two path-tracking laws of open-source tractor autosteer, acting
  on the tractor's own error (`target="tractor"`) or on the header error (`target="header"`).
- The LQR/LQI controller lives in `agents.control.lqr`, the MPC in `agents.control.mpc`.

Every policy takes a batch of observations (N, d) (or one observation (d,)) and returns actions
(N, 1) float32 in [-1, 1] (steering command: target angle / max steering angle). Policies with
an integrator keep it in the recurrent `state` (one value per env), reset where `episode_start`.
Angles inside are radians.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

from agents.control.lqr import StraightTrim, cached_trim
from agents.control.row_reference import (
    RowPreview,
    SteadyTurn,
    line_curvature,
    split_params,
    steady_turn,
)
from hemp_env.envs.common.disturbances import DisturbanceParams
from hemp_env.envs.common.env_params import EnvParams
from hemp_env.envs.common.gnss import GnssParams
from hemp_env.envs.common.observation import OBS_INDEX, header_error
from hemp_env.envs.straight import core

DRIFT_WINDOW = 50.0
"""Travel (m) over which the calibration zeroes the header's lateral drift."""
CALIBRATION_DURATION = 60.0
"""Length (s) of the nominal run of the calibration (about 92 m at working speed)."""


def _batch(observation: Any) -> np.ndarray:
    obs = np.asarray(observation, dtype=np.float64)
    if obs.ndim == 1:
        obs = obs[None]
    if obs.ndim != 2 or obs.shape[1] < len(OBS_INDEX) - 1:
        raise ValueError(f"observations must have shape (N, {len(OBS_INDEX) - 1}) or "
                         f"({len(OBS_INDEX) - 1},), got {np.shape(observation)}")
    return obs


def _actions(angle: np.ndarray, alpha_max: float) -> np.ndarray:
    return np.clip(np.asarray(angle) / alpha_max, -1.0, 1.0).astype(np.float32).reshape(-1, 1)


class FixedAlpha:
    """A constant steering angle `alpha` (rad, positive left), whatever the observation."""

    def __init__(self, alpha: float, max_steering_angle: float = math.radians(30.0)) -> None:
        alpha = float(alpha)
        if not math.isfinite(alpha) or abs(alpha) > max_steering_angle:
            raise ValueError(f"fixed steering angle must be finite and within +-"
                             f"{math.degrees(max_steering_angle):.1f} deg, got {alpha!r} rad")
        self.alpha = alpha
        self.max_steering_angle = float(max_steering_angle)

    @classmethod
    def calibrated(cls, params: EnvParams) -> FixedAlpha:
        """The fixed angle from `calibrated_alpha(params)`."""
        return cls(calibrated_alpha(params),
                   float(np.asarray(params.aggregate.max_steering_angle)))

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        n = _batch(observation).shape[0]
        return _actions(np.full(n, self.alpha), self.max_steering_angle), None


def nominal_params(params: EnvParams, duration: float = CALIBRATION_DURATION) -> EnvParams:
    """`params` with every disturbance and GNSS fault switched off (scenario `nominal`) and
    episodes of `duration` s; aggregate, actuator and timing kept."""
    return params.replace(disturbance=DisturbanceParams.preset("nominal"),
                          gnss=GnssParams.preset(False),
                          max_steps=int(round(duration / params.ctrl_dt)))


@partial(jax.jit, static_argnames=("n_steps",))
def _constant_command_run(command: jax.Array, params: EnvParams, n_steps: int
                          ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """x1, header error and tractor offset y1 (n_steps + 1,) of a nominal episode under a
    constant command (seed 0; terminations ignored: the aggregate is simply simulated)."""
    key = jax.random.key(0)
    _, state = core.reset_env(key, params)
    p = params.aggregate

    def record(s: core.EnvState) -> jax.Array:
        q = s.physics[:6]
        return jnp.stack([q[0], header_error(p, q, p.header_offset), q[1]])

    def step(s, _):
        _, s, *_ = core.step_env(key, s, command, params)
        return s, record(s)

    _, rows = jax.lax.scan(step, state, None, length=n_steps)
    rows = jnp.concatenate([record(state)[None], rows])
    return rows[:, 0], rows[:, 1], rows[:, 2]


def drift(x1: np.ndarray, lateral: np.ndarray, window: float = DRIFT_WINDOW) -> float:
    """Lateral change (m) of `lateral` over the last `window` metres of travel x1."""
    x1, lateral = np.asarray(x1, np.float64), np.asarray(lateral, np.float64)
    if x1[-1] - x1[0] < window:
        raise ValueError(f"the episode covers {x1[-1] - x1[0]:.1f} m, less than the "
                         f"{window} m drift window")
    start = np.interp(x1[-1] - window, x1, lateral)
    return float(lateral[-1] - start)


def nominal_drift(params: EnvParams, alpha: float, window: float = DRIFT_WINDOW) -> float:
    """Header drift (m) over the last `window` m of a nominal run (`CALIBRATION_DURATION`) at
    the fixed angle alpha (rad)."""
    nominal = nominal_params(params)
    command = alpha / float(np.asarray(params.aggregate.max_steering_angle))
    x1, error, _ = _constant_command_run(jnp.asarray(command, jnp.result_type(float)), nominal,
                                         int(np.asarray(nominal.max_steps)))
    return drift(np.asarray(x1), np.asarray(error), window)


def _fingerprint(params: EnvParams) -> tuple[Any, ...]:
    leaves = jax.tree_util.tree_leaves(params)
    return (params.ctrl_dt, params.sim_dt, params.include_x1, str(jnp.result_type(float)),
            tuple(np.asarray(x).tobytes() for x in leaves))


_CALIBRATION: dict[tuple[Any, ...], float] = {}


def calibrated_alpha(params: EnvParams, window: float = DRIFT_WINDOW,
                     tolerance: float = 1e-7) -> float:
    """The fixed steering angle (rad) that holds the nominal aggregate straight.

    From the env's start (straight motion at working speed, wheels straight), a fixed angle alpha
    lets the aggregate settle into its crab angles and then run on an arc whose curvature grows
    with alpha - alpha_trim. The calibration finds, by Brent's root finding on nominal runs of the
    env's simulator (`params` with the disturbances off, `CALIBRATION_DURATION` long; actuator and
    aggregate kept), the alpha whose header has no net lateral drift over the last `window` metres.
    It lies close to the trim angle of steady straight motion (`agents.control.lqr.straight_trim`),
    which zeroes the yaw rate but leaves the heading the start-up transient gave (see
    docs/controllers.md). Cached per params (and float precision).
    """
    key = (*_fingerprint(nominal_params(params)), window, tolerance)
    if key in _CALIBRATION:
        return _CALIBRATION[key]
    trim = cached_trim(params.aggregate)
    alpha_max = float(np.asarray(params.aggregate.max_steering_angle))

    def g(alpha: float) -> float:
        return nominal_drift(params, alpha, window)

    width = math.radians(0.05)
    low, high = trim.alpha - width, trim.alpha + width
    g_low, g_high = g(low), g(high)
    for _ in range(8):
        if g_low * g_high < 0:
            break
        width *= 2.0
        low, high = max(trim.alpha - width, -alpha_max), min(trim.alpha + width, alpha_max)
        g_low, g_high = g(low), g(high)
    else:
        raise ValueError("calibration failed: no fixed steering angle near the trim angle "
                         f"{math.degrees(trim.alpha):.3f} deg zeroes the nominal drift")
    alpha = float(scipy.optimize.brentq(g, low, high, xtol=tolerance))
    _CALIBRATION[key] = alpha
    return alpha


@dataclasses.dataclass(frozen=True)
class _Geometry:
    """What the path-tracking laws need of the aggregate, its trim (SI, radians) and, on curved
    rows, the row preview of the observation."""

    a1: float
    wheelbase: float
    alpha_max: float
    trim: StraightTrim
    aggregate: Any
    preview: RowPreview | None

    @classmethod
    def of(cls, params: Any) -> _Geometry:
        env, preview = split_params(params)
        p = env.aggregate
        return cls(float(np.asarray(p.a)[0]), float(np.asarray(p.tractor_wheelbase)),
                   float(np.asarray(p.max_steering_angle)), cached_trim(p), p, preview)

    def line_curvature(self, obs: np.ndarray, ahead_of_c1: float | np.ndarray) -> np.ndarray:
        """Curvature (1/m) of the tractor's line `ahead_of_c1` m ahead of C1: (N,) for a scalar or
        (N,), (N, H) for (N, H); 0 on the straight row."""
        if self.preview is None:
            return np.zeros(obs.shape[0])
        kappa = self.preview.curvature(obs, self.preview.c1_ahead + ahead_of_c1)
        return line_curvature(kappa, float(np.asarray(self.aggregate.header_offset)))

    def turn(self, kappa: np.ndarray) -> SteadyTurn:
        """The kinematic steady turn on the line curvatures `kappa` (N,)."""
        return steady_turn(self.aggregate, kappa)


TARGETS = ("tractor", "header")


def _check_target(target: str) -> str:
    if target not in TARGETS:
        raise ValueError(f"unknown target {target!r}; valid targets: {list(TARGETS)}")
    return target


def _check_gain(name: str, value: float, positive: bool = False) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        raise ValueError(f"gain '{name}' must be finite and {'> 0' if positive else '>= 0'}, "
                         f"got {value!r}")
    return value


class _Integrator:
    """Integral of a cross-track error, per env, held in the policy's recurrent state."""

    def __init__(self, gain: float, limit: float, dt: float) -> None:
        self.gain, self.limit, self.dt = gain, limit, dt

    @classmethod
    def checked(cls, params: Any, k_integral: float, integral_limit: float) -> _Integrator:
        """An integrator at the env's control period (straight or curved-row params), its gain and
        limit validated."""
        return cls(_check_gain("k_integral", k_integral),
                   _check_gain("integral_limit", integral_limit),
                   float(split_params(params)[0].ctrl_dt))

    def __call__(self, error: np.ndarray, state: Any, episode_start: Any
                 ) -> tuple[np.ndarray, np.ndarray | None]:
        """(angle correction (N,) rad, next state) for errors (N,) m."""
        if self.gain == 0:
            return np.zeros_like(error), None
        integral = np.zeros_like(error) if state is None else np.asarray(state, np.float64)
        integral = integral.copy()
        if episode_start is not None:
            integral[np.asarray(episode_start, bool)] = 0.0
        correction = -self.gain * integral
        bound = self.limit / self.gain
        return correction, np.clip(integral + self.dt * error, -bound, bound)


def _tracking_error(obs: np.ndarray, target: str, pivot_ahead: float,
                    curvature: np.ndarray | float = 0.0) -> np.ndarray:
    """Cross-track error (N,) m, + left: of the tractor point `pivot_ahead` m ahead of C1 along its
    axis from the tractor's line (y = 0 on the straight row; on a line of `curvature` the point off
    the tangent lies curvature pivot^2 / 2 right of it) (`target="tractor"`), or the header error
    (`target="header"`)."""
    if target == "header":
        return obs[:, OBS_INDEX["header_error"]]
    return (obs[:, OBS_INDEX["y1"]] + pivot_ahead * np.sin(obs[:, OBS_INDEX["beta1"]])
            - 0.5 * np.asarray(curvature) * pivot_ahead**2)


STANLEY_GAINS = {"tractor": {"k_heading": 0.5, "k_cross": 1.0},
                 "header": {"k_heading": 1.5, "k_cross": 1.0}}
"""Default Stanley gains per target (`python -m agents.tune_baselines`, docs/tune.md)."""
PURE_PURSUIT_GAINS = {"tractor": {"lookahead_time": 0.75, "lookahead_min": 3.0},
                      "header": {"lookahead_time": 2.0, "lookahead_min": 3.0}}
"""Default pure-pursuit gains per target (`python -m agents.tune_baselines`)."""


class Stanley:
    """Stanley path tracking (Hoffmann, Tomlin, Montemerlo, Thrun, "Autonomous automobile
    trajectory tracking for off-road driving", American Control Conference 2007, eq. 1), in the
    form AgOpenGPS's autosteer uses (`CGuidance.cs`: heading-error gain, cross-track term, an
    integral of the distance error), written about the trim of straight motion:

        alpha = alpha* - k_heading (beta1 - beta1*) - atan(k_cross e / (v + v_soft))
                - k_integral * integral(e dt)

    alpha*, beta1*: steering and tractor crab angle of steady straight motion (the trim, which
    balances the offset header draft; AgOpenGPS leaves that to its integral); v: forward speed
    (m/s); e (m, + left): the front-axle offset from the tractor's line y = 0
    (`target="tractor"`) or the header error (`target="header"`). Default gains
    (`STANLEY_GAINS`, from `agents.tune_baselines` on training seeds of the `typical` scenario):
    k_heading 0.5, k_cross 1.0 1/s on the tractor; k_heading 1.5, k_cross 1.0 1/s on the header;
    v_soft 0.5 m/s keeps the law smooth at low speed; the integral is off by default
    (k_integral in rad/(m s), clamped at integral_limit rad).

    On a curved row (HempHarvesterCurved-v2 params; the observation is in the row's frame) the law
    adds the curvature feed-forward of `agents.control.row_reference.steady_turn` at the front
    axle's curvature (read from the preview): the kinematic steering angle of the turn, and the
    tractor heading of the turn as the heading reference.
    """

    def __init__(self, params: EnvParams, target: str = "tractor",
                 k_heading: float | None = None, k_cross: float | None = None,
                 v_soft: float = 0.5, k_integral: float = 0.0,
                 integral_limit: float = math.radians(5.0)) -> None:
        self.target = _check_target(target)
        gains = STANLEY_GAINS[target]
        self.k_heading = _check_gain("k_heading",
                                     gains["k_heading"] if k_heading is None else k_heading)
        self.k_cross = _check_gain("k_cross", gains["k_cross"] if k_cross is None else k_cross,
                                   positive=True)
        self.v_soft = _check_gain("v_soft", v_soft, positive=True)
        self.geometry = _Geometry.of(params)
        self.integrator = _Integrator.checked(params, k_integral, integral_limit)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = _batch(observation)
        g = self.geometry
        beta1 = obs[:, OBS_INDEX["beta1"]]
        kappa = g.line_curvature(obs, g.a1)
        turn = g.turn(kappa)
        error = _tracking_error(obs, self.target, g.a1, kappa)  # front axle
        speed = np.maximum(obs[:, OBS_INDEX["speed"]], 0.0)
        correction, state = self.integrator(error, state, episode_start)
        alpha = (g.trim.alpha + turn.alpha
                 - self.k_heading * (beta1 - g.trim.beta[0] - turn.heading)
                 - np.arctan(self.k_cross * error / (speed + self.v_soft)) + correction)
        return _actions(alpha, g.alpha_max), state


class PurePursuit:
    """Pure pursuit (R. C. Coulter, "Implementation of the Pure Pursuit Path Tracking
    Algorithm", CMU-RI-TR-92-01, 1992), as in AgOpenGPS's autosteer (goal point a look-ahead
    distance ahead on the line, look-ahead growing with speed, optional integral), about the
    trim of straight motion.

    The pivot (tractor rear axle) at lateral offset e from the line aims at the point of the
    line a look-ahead distance L_d = max(lookahead_min, lookahead_time * v) ahead; with eta the
    angle between the tractor's direction of travel (beta1 - beta1*, the crab angle removed) and
    the goal, the arc through the goal has curvature kappa = 2 sin(eta) / L_d and the bicycle
    steering angle is

        alpha = alpha* + atan(wheelbase * kappa) - k_integral * integral(e dt).

    e (m, + left): rear-axle offset from y = 0 (`target="tractor"`) or the header error
    (`target="header"`). Default gains (`PURE_PURSUIT_GAINS`, from `agents.tune_baselines`):
    lookahead_time 0.75 s, lookahead_min 3.0 m on the tractor (L_d = 3.0 m at working speed);
    2.0 s, 3.0 m on the header (L_d = 3.1 m); integral off.

    On a curved row (HempHarvesterCurved-v2) the goal point lies on the curved line: it is moved
    left by kappa L_d^2 / 2 with kappa the line's mean curvature over the look-ahead (from the
    preview), the pivot's offset is measured from the curve, and the travel direction is taken
    to the tangent at the pivot.
    """

    def __init__(self, params: EnvParams, target: str = "tractor",
                 lookahead_time: float | None = None, lookahead_min: float | None = None,
                 k_integral: float = 0.0, integral_limit: float = math.radians(5.0)) -> None:
        self.target = _check_target(target)
        gains = PURE_PURSUIT_GAINS[target]
        self.lookahead_time = _check_gain(
            "lookahead_time", gains["lookahead_time"] if lookahead_time is None
            else lookahead_time)
        self.lookahead_min = _check_gain(
            "lookahead_min", gains["lookahead_min"] if lookahead_min is None else lookahead_min,
            positive=True)
        self.geometry = _Geometry.of(params)
        self.integrator = _Integrator.checked(params, k_integral, integral_limit)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = _batch(observation)
        g = self.geometry
        beta1 = obs[:, OBS_INDEX["beta1"]]
        pivot = g.a1 - g.wheelbase  # rear axle, ahead of C1 (negative: behind)
        kappa_pivot = g.line_curvature(obs, pivot)
        error = _tracking_error(obs, self.target, pivot, kappa_pivot)
        speed = np.maximum(obs[:, OBS_INDEX["speed"]], 0.0)
        lookahead = np.maximum(self.lookahead_min, self.lookahead_time * speed)
        if g.preview is None:
            kappa_ahead = np.zeros_like(error)
        else:
            ahead = pivot + lookahead[:, None] * np.linspace(0.0, 1.0, 5)[None]
            kappa_ahead = np.mean(g.line_curvature(obs, ahead), axis=1)
        goal = -error + 0.5 * kappa_ahead * lookahead**2
        ahead = np.sqrt(np.maximum(lookahead**2 - goal**2, 0.0))
        travel = beta1 - pivot * kappa_pivot - g.trim.beta[0]  # heading to the pivot's tangent
        eta = np.arctan2(goal, ahead) - travel
        curvature = 2.0 * np.sin(eta) / lookahead
        correction, state = self.integrator(error, state, episode_start)
        alpha = g.trim.alpha + np.arctan(g.wheelbase * curvature) + correction
        return _actions(alpha, g.alpha_max), state

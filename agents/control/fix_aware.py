"""Riding through GNSS fix faults: the position channels dead-reckoned from the last RTK fix.

A guidance terminal knows the fix quality its receiver reports (NMEA GGA: 4 RTK fixed, 5 float,
0 no fix; the observation's `fix_quality` element with `observe_fix_quality=True`). While the
fix is not RTK fixed it should not steer on the position: float solutions wander by decimetres
and an outage holds a stale fix or none. `DeadReckoning` keeps an estimate of the two position
channels the controllers use, the tractor's offset `y1` and the header error, from the sensors
the faults leave alone (`hemp_env.envs.common.gnss`: velocity, headings, hitch angles):

- offset: y1_hat += dt (y1_rate_prev + y1_rate) / 2 (the observed lateral velocity, trapezoid);
- header error: e_hat += h_y dy1 + h_beta . d(beta1..beta4), with h the header row of the
  linearised model (`agents.control.lqr`: header error = header_row @ (x - x*)), so the header's
  move from the headings' change is the model's; on curved rows (the curvature preview observed)
  less the change of the row's bend between the header and C1 (the row at the header lies int u
  kappa du left of C1's tangent, `RowPreview.bend_weights`: kappa D^2 / 2 at a constant curvature:
  0.11 m on a 50 m radius with C1 3.3 m ahead), read from the preview;
- where the route's bend leaves a tight turn (the preview's curvature between the header and
  C1 from above `MODEL_CURVATURE` to below it: a headland turn's end), the header error is
  taken again from the model at the residual it had where the route was last gentle:
  e_hat = h_y y1_hat + h_beta . beta - bend + r, r the estimate's residual against the model
  then. Through a tight turn the linear model's increments are wrong by decimetres (a 6 m
  radius, the trailer's heading at 80 deg from the route's), and a float that began in the turn
  would carry that error onto the pass; the residual on gentle routes (cm) is the model's
  steady offset, which stays. On rows gentler than `MODEL_CURVATURE` the rule never acts;
- then, on an RTK fixed reading, the estimate is pulled to the reading by a gain
  (`recovery_gains`). After a float period a receiver reports RTK fixed while its float error
  still decays (first order, `RECOVERY_TIME`), so k steps after the last float reading the
  reading's error std is about sigma_k^2 = RECOVERY_LEVEL^2 exp(-2 (k + 1) dt / RECOVERY_TIME)
  + the fixed noise^2, and the gain is the Kalman gain P / (P + sigma_k^2) of an estimate of
  std `RECKONING_STD`: 0.03 on the first fixed reading, 0.5 after 1 s; from `RECOVERY_STEPS`
  on (a residue of 5 %) the reading itself (gain 1). An outage leaves no residue: its steps
  count towards the recovery, and a fix after an outage alone is taken as it is. On any reading
  that is not RTK fixed the gain is 0 (dead reckoning only).

Without faults every reading is fixed and the filtered observation is the observation itself
(test), so a wrapped controller is the controller. A latency step is reported as fixed and is
not seen. Assumptions: `x1` / `row_s` are not dead-reckoned; in an outage the preview holds the
last known arc position (`hemp_env.envs.common.gnss`), so the bend's change over the outage
enters at its end, while in a float period the preview follows the float fix; velocity noise
integrates to a random walk (0.05 m after 60 s at 0.02 m/s per 0.1 s step).

    policy = FixAwarePolicy(LQRPolicy(params, integral_weight=LQI_WEIGHT), params)
    actions, state = policy.predict(obs, state, episode_start)     # obs with fix_quality
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from agents.control.lqr import lqr_state
from hemp_env.envs.common.gnss import FIX_QUALITY, FIXED, FLOAT
from hemp_env.envs.common.observation import OBS_INDEX

RTK_FIXED = FIX_QUALITY[FIXED]
"""The fix quality (NMEA GGA code 4) whose position the estimate takes."""
RTK_FLOAT = FIX_QUALITY[FLOAT]
"""The fix quality (NMEA GGA code 5) after which the reading's float error still decays."""
RECOVERY_STEPS = 15
"""Control steps after the last float reading from which an RTK fixed reading is taken as it is
(1.5 s at ctrl_dt 0.1 s: three recovery time constants, a residue of 5 %, 1.7 cm at
`RECOVERY_LEVEL`)."""
RECOVERY_TIME = 0.5
"""Time constant (s) of the float error's decay after the fix returns (estimate: the env's
default `float_recovery_time`; a receiver's smoothing of its RTK solution)."""
RECOVERY_LEVEL = 0.35
"""Float error std (m) assumed at the fix's return (estimate: the middle of the env's float
levels 0.2-0.5 m)."""
RECKONING_STD = 0.05
"""Std (m) of the dead-reckoned position after a float period (estimate: 4.9 cm RMS measured
through 20-40 s floats on a 40 m S-curve, `tests/test_fix_aware.py`)."""
FIXED_STD = 0.02
"""Std (m) of an RTK fixed reading (the `typical` scenario's `noise_position`)."""
CHANNELS = ("y1", "header_error")
"""The observation's position channels the estimate replaces."""


def recovery_gains(dt: float, steps: int = RECOVERY_STEPS) -> np.ndarray:
    """Gains (steps + 1,) of an RTK fixed reading k = 0..steps control steps (of dt s) after the
    last float reading (module docstring): P / (P + sigma_k^2) below `steps`, 1 from it on."""
    k = np.arange(steps + 1, dtype=np.float64)
    residue = RECOVERY_LEVEL * np.exp(-(k + 1.0) * dt / RECOVERY_TIME)
    variance = RECKONING_STD**2
    gains = variance / (variance + FIXED_STD**2 + residue**2)
    gains[steps] = 1.0
    return gains


MODEL_CURVATURE = 1.0 / 25.0
"""Curvature (1/m) of the route between the header and C1 below which the linear header model
with its bend holds to centimetres (estimate: the random rows' tightest is 1/40, the headland
turns' 1/7)."""


class DeadReckoningState(NamedTuple):
    """Per env: position (N, 2) the estimated (y1, header error) (m); previous (N, d) the last
    observation; since_float (N,) control steps since the last float reading (capped at
    `RECOVERY_STEPS`); residual (N,) the header error estimate's residual against the linear
    model where the route was last gentler than `MODEL_CURVATURE` (m)."""

    position: Any
    previous: Any
    since_float: Any
    residual: Any


def observes_fix_quality(params: Any) -> bool:
    """Whether the observation of env `params` carries the fix-quality element."""
    from agents.control.row_reference import split_params

    return bool(getattr(split_params(params)[0], "observe_fix_quality", False))


def fix_quality_index(params: Any) -> int:
    """Index of the fix-quality element in the observation of `params` (the last element; on the
    field task before the phase flag and the phase distance); `ValueError` if not observed."""
    from hemp_env.envs.field.params import FieldEnvParams

    if not observes_fix_quality(params):
        raise ValueError("the fix-aware controllers need the fix quality in the observation "
                         "(observe_fix_quality=True)")
    return -3 if isinstance(params, FieldEnvParams) else -1


class DeadReckoning:
    """The position estimate of the module docstring for observations (N, d) of one env layout.

    Args: header_row (12,) the linear header row of `agents.control.lqr`'s model; dt (s) the
    control step; flag (int) the fix-quality element's index; bend (n,) the weights of the
    curvature preview's entries in the row's bend at the header (`RowPreview.bend_weights`; None
    on straight rows and fields) and preview_start their first index in the observation."""

    def __init__(self, header_row: np.ndarray, dt: float, flag: int = -1,
                 bend: np.ndarray | None = None, preview_start: int = 0) -> None:
        self.header_row = np.asarray(header_row, np.float64).reshape(12)
        self.dt, self.flag = float(dt), int(flag)
        self.bend = None if bend is None else np.asarray(bend, np.float64).reshape(-1)
        self.preview_start = int(preview_start)
        self.gains = recovery_gains(self.dt)

    @classmethod
    def of(cls, params: Any) -> DeadReckoning:
        """The estimate for the aggregate, control step and layout of env `params`."""
        from agents.control.lqr import linearise
        from agents.control.row_reference import split_params

        env, preview = split_params(params)
        return cls(linearise(env).header_row, env.ctrl_dt, fix_quality_index(params),
                   None if preview is None else preview.bend_weights(),
                   0 if preview is None else preview.start)

    @property
    def preview_slice(self) -> slice:
        """The observation's curvature-preview entries (empty without a bend)."""
        n = 0 if self.bend is None else self.bend.size
        return slice(self.preview_start, self.preview_start + n)

    def initial(self, obs: Any, xp: Any = np) -> DeadReckoningState:
        """The state at an episode's start (an episode starts RTK fixed): the readings, a zero
        residual (set on the first step on a gentle route)."""
        position = xp.stack([obs[:, OBS_INDEX[c]] for c in CHANNELS], axis=1)
        since = xp.full(obs.shape[:1], RECOVERY_STEPS, xp.int32)
        position = position.astype(xp.result_type(float))
        return DeadReckoningState(position, obs, since, xp.zeros_like(position[:, 0]))

    def model_header_error(self, obs: Any, y: Any, xp: Any = np) -> Any:
        """(N,) the linear model's header error (m) at offset y (N,) and the headings of
        observations (N, d), less the route's bend from the preview."""
        x = lqr_state(obs, xp)
        h = xp.asarray(self.header_row, x.dtype)
        e = h[0] * y + x[:, 1:5] @ h[1:5]
        if self.bend is not None:
            e = e - obs[:, self.preview_slice] @ xp.asarray(self.bend, x.dtype)
        return e

    def gentle(self, obs: Any, xp: Any = np) -> Any:
        """(N,) bool: the route between the header and C1 (the preview entries in the bend) is
        gentler than `MODEL_CURVATURE` in observations (N, d); True without a preview."""
        if self.bend is None:
            return xp.ones(obs.shape[:1], bool)
        used = np.flatnonzero(self.bend != 0.0) + self.preview_start
        return xp.max(xp.abs(obs[:, used]), axis=1) < MODEL_CURVATURE

    def restarted(self, obs: np.ndarray, state: DeadReckoningState | None,
                  start: np.ndarray | None) -> DeadReckoningState:
        """`state` with the envs where `start` (N,) begun afresh from `obs` (N, d) (`initial`);
        all of them when `state` is None."""
        fresh = self.initial(obs)
        if state is None:
            return fresh
        n = obs.shape[0]
        start = np.zeros(n, bool) if start is None else np.asarray(start, bool).reshape(n)
        return DeadReckoningState(*(np.where(start.reshape((n,) + (1,) * (f.ndim - 1)), f, r)
                                    for f, r in zip(fresh, state, strict=True)))

    def update(self, obs: Any, state: DeadReckoningState, xp: Any = np
               ) -> tuple[Any, DeadReckoningState]:
        """(the observation (N, d) with the position channels estimated, the new state) for this
        step's observation (N, d). `xp`: numpy, or jax.numpy inside jit."""
        x_prev, x_now = lqr_state(state.previous, xp), lqr_state(obs, xp)
        h = xp.asarray(self.header_row, x_now.dtype)
        dy = 0.5 * self.dt * (x_prev[:, 6] + x_now[:, 6])
        y_pred = state.position[:, 0] + dy
        e_pred = (state.position[:, 1] + h[0] * dy
                  + (x_now[:, 1:5] - x_prev[:, 1:5]) @ h[1:5])
        if self.bend is not None:
            ahead = self.preview_slice
            e_pred = e_pred - ((obs[:, ahead] - state.previous[:, ahead])
                               @ xp.asarray(self.bend, x_now.dtype))
            # out of a tight turn: the model again, at its residual on the last gentle route
            was_gentle, is_gentle = self.gentle(state.previous, xp), self.gentle(obs, xp)
            residual = xp.where(was_gentle, state.position[:, 1] - self.model_header_error(
                state.previous, state.position[:, 0], xp), state.residual)
            e_pred = xp.where(is_gentle & ~was_gentle,
                              self.model_header_error(obs, y_pred, xp) + residual, e_pred)
        else:
            residual = state.residual
        quality = obs[:, self.flag]
        fixed = quality == RTK_FIXED
        since = xp.minimum(state.since_float, RECOVERY_STEPS)
        gains = xp.asarray(self.gains, x_now.dtype)
        gain = xp.where(fixed, gains[since], 0.0).astype(x_now.dtype)
        y = y_pred + gain * (obs[:, OBS_INDEX["y1"]] - y_pred)
        e = e_pred + gain * (obs[:, OBS_INDEX["header_error"]] - e_pred)
        since = xp.where(quality == RTK_FLOAT, 0, xp.minimum(since + 1, RECOVERY_STEPS))
        estimated = self.replace_channels(obs, y, e, xp)
        return estimated, DeadReckoningState(xp.stack([y, e], axis=1), obs,
                                             since.astype(xp.int32),
                                             xp.asarray(residual, y.dtype))

    @staticmethod
    def replace_channels(obs: Any, y: Any, e: Any, xp: Any = np) -> Any:
        """`obs` (N, d) with y1 and the header error set to y, e (N,)."""
        i, j = OBS_INDEX["y1"], OBS_INDEX["header_error"]
        if xp is np:
            out = np.array(obs, copy=True)
            out[:, i], out[:, j] = y, e
            return out
        return obs.at[:, i].set(y.astype(obs.dtype)).at[:, j].set(e.astype(obs.dtype))


class FixAwarePolicy:
    """A controller steering on the dead-reckoned position while the fix is not RTK fixed (SB3
    `predict`; the recurrent state is (`DeadReckoningState`, the controller's state), reset where
    `episode_start`). The controller sees the observation with its position channels estimated.
    """

    def __init__(self, policy: Any, params: Any) -> None:
        self.policy = policy
        self.estimate = DeadReckoning.of(params)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float64))
        reckoning, inner = (None, None) if state is None else state
        reckoning = self.estimate.restarted(obs, reckoning, episode_start)
        estimated, reckoning = self.estimate.update(obs, reckoning)
        action, inner = self.policy.predict(estimated.astype(np.float32), inner, episode_start,
                                            deterministic)
        return action, (reckoning, inner)


class WithoutFixQuality:
    """A policy trained without the fix-quality element, played on an env that observes it: the
    element (`flag`: its index in the env's observation) is dropped from its observations (SB3
    `predict`; `policy` the wrapped one)."""

    def __init__(self, policy: Any, flag: int = -1) -> None:
        self.policy, self.flag = policy, int(flag)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float32))
        return self.policy.predict(np.delete(obs, obs.shape[1] + self.flag, axis=1), state,
                                   episode_start, deterministic)


class WithFixQuality:
    """A policy trained with the fix-quality element, played on an env that does not report it:
    the element is inserted as RTK fixed (`RTK_FIXED`; an env without faults has a fixed fix
    throughout) where the policy's layout has it (`flag`, the index in that layout)."""

    def __init__(self, policy: Any, flag: int = -1) -> None:
        self.policy, self.flag = policy, int(flag)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float32))
        at = obs.shape[1] + 1 + self.flag
        return self.policy.predict(np.insert(obs, at, np.float32(RTK_FIXED), axis=1), state,
                                   episode_start, deterministic)


def observing_fix_quality(params: Any, on: bool = True) -> Any:
    """`params` with the fix-quality element observed (`on`) or not."""
    from agents.control.row_reference import with_env_options

    return with_env_options(params, observe_fix_quality=bool(on))

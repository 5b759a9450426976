"""GNSS fix-quality faults of the position fix: RTK float periods, outages and latency steps.

A receiver on the tractor gives the guidance system its position; the observation's
position-derived channels (y1, the header error and x1; on curved rows the row-relative offset,
the header error, the header's arc length and the arc position of the curvature preview) come
from it. With the faults on (`make_env_params(gnss_faults=True)`, over any scenario) a
fix-quality process per env switches between modes (`MODES`):

- `fixed`: RTK fixed, the scenario's white position noise (`noise_position`, 2 cm in `typical`).
- `float`: RTK float for a drawn duration: an extra position error whose std rises first-order
  (`float_rise_time`) from 0 towards a level drawn in [`float_std_min`, `float_std_max`] and
  falls back (`float_recovery_time`) once the fix returns. The error is a unit-variance
  Ornstein-Uhlenbeck process per axis (across and along the row, correlation time
  `float_correlation_time`) times that std: float solutions wander and jump by decimetres rather
  than scatter white. The same across-row error shifts y1 and the header error (one antenna).
- `hold`: an outage in which the guidance system holds the last fix: the position channels
  repeat their last value (stale) for the drawn 1-5 s.
- `missing`: an outage in which the fix is missing: the position channels read 0 (a receiver's
  empty GGA fields); the preview keeps the last known arc position.
- `latency`: a latency step: the position channels are the readings of a drawn number of
  control steps ago (`latency_steps_min`..`latency_steps_max`, at most `MAX_DELAY_STEPS`).

Heading, IMU (yaw rates), hitch-angle, velocity (y1_rate, speed) and steering-angle sensors are
not touched. Faults start from `fixed` only (each ends in at least one fixed step) at the rates
`float_rate`, `outage_rate`, `latency_rate` (Poisson, 1/s); an episode starts fixed. The fix
quality a receiver reports (`FIX_QUALITY`: NMEA GGA codes, 4 RTK fixed, 5 RTK float, 0 invalid)
is in `info["fix_quality"]` and, with `observe_fix_quality=True`, the observation's last
element: 0 in both outage kinds, 4 during a latency step (a receiver does not know it is late).

Randomness: the step key's counter-hash stream (`hemp_env.envs.common.noise`) at `DRAW_OFFSET`,
so the other draws of a step are unchanged; with every rate 0 the observation is the one without
faults, bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env._pytree import float_array, pytree_dataclass, replace_checked, validated
from hemp_env.envs.common.noise import uniform_normal

MODES = ("fixed", "float", "hold", "missing", "latency")
"""Fix-quality modes (`GnssState.mode` is the index)."""
FIXED, FLOAT, HOLD, MISSING, LATENCY = range(len(MODES))
FIX_QUALITY = (4, 5, 0, 0, 4)
"""NMEA GGA fix-quality code a receiver reports in each mode: 4 RTK fixed, 5 RTK float,
0 invalid (no fix: both outage kinds); a latency step is reported as fixed."""
FIX_QUALITY_BOUNDS = (0.0, 9.0)
"""Bounds of the fix-quality observation element (the GGA codes 0-9)."""
MAX_DELAY_STEPS = 5
"""Longest latency step (control steps: 0.5 s at ctrl_dt 0.1 s): the readings kept."""
DRAW_OFFSET = 256
"""Counter offset of the GNSS draws in a key's hash stream (the step's other draws use the
first few dozen counters)."""
N_UNIFORMS = 4
"""Uniform draws per step: event, kind, duration, level (or hold/missing, or delay)."""
N_NORMALS = 2
"""Normal draws per step: the float error's two axes."""

GNSS_FAULTS: dict[str, float] = {
    "float_rate": 1.0 / 120.0,
    "float_duration_min": 10.0,
    "float_duration_max": 60.0,
    "float_std_min": 0.2,
    "float_std_max": 0.5,
    "float_rise_time": 2.0,
    "float_recovery_time": 0.5,
    "float_correlation_time": 5.0,
    "outage_rate": 1.0 / 30.0,
    "outage_duration_min": 1.0,
    "outage_duration_max": 5.0,
    "hold_share": 0.5,
    "latency_rate": 1.0 / 60.0,
    "latency_duration_min": 5.0,
    "latency_duration_max": 20.0,
    "latency_steps_min": 1.0,
    "latency_steps_max": 5.0,
}
"""The fault process of `gnss_faults=True` (SI units; `GnssParams` documents each). Estimates
for a stress test of a field with poor sky view (tree lines, a weak correction link), not a
typical day (RTK availability there is well above 95 %): in the long run 62 % of the time
fixed, 18 % float, 6 % outage, 13 % latency (`expected_shares`); a 60 s episode, started fixed,
has 2.4 faults on average. Float accuracy 10 cm-1 m
with 10-50 cm jumps and 10-60 s to regain a fix (rtkgpt.com, "Float vs Fix"; NMEA fix types
of ArcGIS Runtime: float "typically around 20 cm to 1 meter"): levels 20-50 cm, periods 10-60
s. Outages 1-5 s and the latency step (0.1-0.5 s for 5-20 s, a congested correction or CAN
link) as the task asks; receivers keep an RTK fix 10-60 s after the corrections stop
(lefebure.com, "RTK correction data age"), so short losses are outages of the fix output, not
float periods."""
RATE_FIELDS = ("float_rate", "outage_rate", "latency_rate")
"""The fields that switch the faults on (all 0: off)."""


@pytree_dataclass()
class GnssParams:
    """Fault process of the position fix (`GNSS_FAULTS` for the values and their reasoning).

    float_rate (1/s): RTK float periods per second of fixed time; float_duration_min/max (s):
    uniform range of a period's length; float_std_min/max (m): uniform range of the error std
    it rises to; float_rise_time (s), float_recovery_time (s): first-order time constants of
    that std towards the level and back to 0; float_correlation_time (s): of the float error;
    outage_rate (1/s), outage_duration_min/max (s); hold_share (-): share of outages that hold
    the last fix (the rest miss it); latency_rate (1/s), latency_duration_min/max (s);
    latency_steps_min/max (control steps, integers 1..`MAX_DELAY_STEPS`): uniform range of the
    delay. Durations are rounded to whole control steps (at least one).
    """

    float_rate: Any
    float_duration_min: Any
    float_duration_max: Any
    float_std_min: Any
    float_std_max: Any
    float_rise_time: Any
    float_recovery_time: Any
    float_correlation_time: Any
    outage_rate: Any
    outage_duration_min: Any
    outage_duration_max: Any
    hold_share: Any
    latency_rate: Any
    latency_duration_min: Any
    latency_duration_max: Any
    latency_steps_min: Any
    latency_steps_max: Any

    @classmethod
    def preset(cls, on: bool = True) -> GnssParams:
        """`GNSS_FAULTS`, with the rates 0 when not `on`."""
        values = {**GNSS_FAULTS, **({} if on else dict.fromkeys(RATE_FIELDS, 0.0))}
        return validated(cls(**{k: float_array(k, v) for k, v in values.items()}))

    def replace(self, **changes: Any) -> GnssParams:
        """A new object with `changes` applied (validated)."""
        return replace_checked(self, changes, float_array)

    @property
    def active(self) -> bool:
        """Whether any fault rate is non-zero (concrete params only)."""
        return any(bool(np.any(np.asarray(getattr(self, n)) > 0)) for n in RATE_FIELDS)

    def validate(self) -> None:
        """Raise `ValueError` naming the first field out of range."""
        values = {f.name: np.asarray(getattr(self, f.name), np.float64)
                  for f in dataclasses.fields(self)}
        for name, value in values.items():
            if not np.all(np.isfinite(value)) or not np.all(value >= 0):
                raise ValueError(f"gnss '{name}' must be finite and >= 0, got {value.tolist()}")
        for name in ("float_rise_time", "float_recovery_time", "float_correlation_time"):
            if not np.all(values[name] > 0):
                raise ValueError(f"gnss '{name}' must be > 0 s, got {values[name].tolist()}")
        if not np.all(values["hold_share"] <= 1):
            raise ValueError(f"gnss 'hold_share' must be <= 1, got "
                             f"{values['hold_share'].tolist()}")
        for stem in ("float_duration", "float_std", "outage_duration", "latency_duration",
                     "latency_steps"):
            if not np.all(values[f"{stem}_min"] <= values[f"{stem}_max"]):
                raise ValueError(f"gnss '{stem}_min' must be <= '{stem}_max', got "
                                 f"{values[f'{stem}_min'].tolist()} and "
                                 f"{values[f'{stem}_max'].tolist()}")
        for name in ("latency_steps_min", "latency_steps_max"):
            value = values[name]
            if not np.all((value == np.round(value)) & (value >= 1) & (value <= MAX_DELAY_STEPS)):
                raise ValueError(f"gnss '{name}' must be an integer in 1..{MAX_DELAY_STEPS} "
                                 f"control steps, got {value.tolist()}")


def make_gnss_params(gnss_faults: bool | Mapping[str, Any] | GnssParams | None) -> GnssParams:
    """`GnssParams` of the `gnss_faults` option: False/None off, True `GNSS_FAULTS`, a mapping
    `GNSS_FAULTS` with those fields changed, or `GnssParams` as they are."""
    if isinstance(gnss_faults, GnssParams):
        return gnss_faults
    if gnss_faults is None or isinstance(gnss_faults, (bool, np.bool_)):
        return GnssParams.preset(bool(gnss_faults))
    if isinstance(gnss_faults, Mapping):
        return GnssParams.preset(True).replace(**gnss_faults)
    raise ValueError(f"gnss_faults must be a bool, a mapping of GnssParams fields or "
                     f"GnssParams, got {type(gnss_faults).__name__}")


@pytree_dataclass()
class GnssState:
    """Fix-quality state of one env: mode (int32 index into `MODES`); remaining (int32):
    control steps left in the current fault; delay (int32): steps of the current latency;
    level (m): the float period's drawn std; float_std (m): the float error's current std;
    float_z (2,): unit OU state of the float error (across, along the row); history
    (MAX_DELAY_STEPS + 1, 3): the last position readings (y1 or the row-relative offset,
    header error, along-row position; newest first); held (3,): the last position output
    other than a missing fix."""

    mode: jax.Array
    remaining: jax.Array
    delay: jax.Array
    level: jax.Array
    float_std: jax.Array
    float_z: jax.Array
    history: jax.Array
    held: jax.Array


def start(key: jax.Array, position: jax.Array) -> GnssState:
    """The reset's state: fixed, the readings `position` (3,) (m) as history and held fix, the
    float error's OU state drawn stationary from `key` (the reset key)."""
    _, z = uniform_normal(key, 0, N_NORMALS, offset=DRAW_OFFSET)
    zero_i = jnp.zeros((), jnp.int32)
    zero = jnp.zeros((), position.dtype)
    return GnssState(mode=zero_i, remaining=zero_i, delay=zero_i, level=zero, float_std=zero,
                     float_z=z.astype(position.dtype),
                     history=jnp.broadcast_to(position, (MAX_DELAY_STEPS + 1, 3)),
                     held=position)


def _steps(duration: jax.Array, dt: float) -> jax.Array:
    return jnp.maximum(jnp.round(duration / dt), 1.0).astype(jnp.int32)


def transition(u: jax.Array, state: GnssState, g: GnssParams, dt: float
               ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """(mode, remaining, delay, level) after one control step of `dt` s, from (N_UNIFORMS,)
    uniforms: the current fault ages by one step (back to fixed at its end); from fixed a
    new fault starts with probability 1 - exp(-rate dt), its kind in proportion to the
    rates, its duration, level, hold/missing choice and delay drawn uniformly."""
    was_fixed = state.mode == FIXED
    remaining = state.remaining - 1
    mode = jnp.where(~was_fixed & (remaining <= 0), FIXED, state.mode)
    total = g.float_rate + g.outage_rate + g.latency_rate
    event = was_fixed & (u[0] < -jnp.expm1(-total * dt))
    share = u[1] * total
    kind = jnp.where(share < g.float_rate, FLOAT,
                     jnp.where(share < g.float_rate + g.outage_rate, HOLD, LATENCY))
    kind = jnp.where((kind == HOLD) & (u[3] >= g.hold_share), MISSING, kind)
    low = jnp.where(kind == FLOAT, g.float_duration_min,
                    jnp.where(kind == LATENCY, g.latency_duration_min, g.outage_duration_min))
    high = jnp.where(kind == FLOAT, g.float_duration_max,
                     jnp.where(kind == LATENCY, g.latency_duration_max, g.outage_duration_max))
    steps = _steps(low + u[2] * (high - low), dt)
    level = g.float_std_min + u[3] * (g.float_std_max - g.float_std_min)
    span = g.latency_steps_max - g.latency_steps_min + 1.0
    delay = jnp.clip(jnp.floor(g.latency_steps_min + u[3] * span), g.latency_steps_min,
                     g.latency_steps_max).astype(jnp.int32)
    return (jnp.where(event, kind, mode).astype(jnp.int32),
            jnp.where(event, steps, jnp.where(was_fixed, 0, remaining)).astype(jnp.int32),
            jnp.where(event & (kind == LATENCY), delay, state.delay),
            jnp.where(event & (kind == FLOAT), level.astype(state.level.dtype), state.level))


def advance(key: jax.Array, state: GnssState, g: GnssParams, dt: float, position: jax.Array
            ) -> tuple[GnssState, jax.Array]:
    """One control step: the new state and the position output (3,) (m) from this step's
    readings `position` (3,) (true values + white sensor noise) and the step `key`."""
    u, z = uniform_normal(key, N_UNIFORMS, N_NORMALS, offset=DRAW_OFFSET)
    dtype = position.dtype
    mode, remaining, delay, level = transition(u, state, g, dt)
    floating = mode == FLOAT
    target = jnp.where(floating, level, 0.0)
    tau = jnp.where(floating, g.float_rise_time, g.float_recovery_time)
    float_std = target + (state.float_std - target) * jnp.exp(-dt / tau)
    decay = jnp.exp(-dt / g.float_correlation_time)
    float_z = decay * state.float_z + jnp.sqrt(1.0 - decay**2) * z.astype(dtype)
    error = float_std * jnp.stack([float_z[0], float_z[0], float_z[1]])
    measured = position + error
    history = jnp.concatenate([measured[None], state.history[:-1]])
    output = jnp.where(mode == LATENCY, history[delay],
                       jnp.where(mode == HOLD, state.held,
                                 jnp.where(mode == MISSING, jnp.zeros_like(measured),
                                           measured)))
    held = jnp.where(mode == MISSING, state.held, output)
    new = GnssState(mode=mode, remaining=remaining, delay=delay, level=level,
                    float_std=float_std.astype(dtype), float_z=float_z, history=history,
                    held=held)
    return new, output


def fix_quality(state: GnssState) -> jax.Array:
    """The NMEA GGA fix-quality code (int32) a receiver reports in `state`'s mode."""
    return jnp.asarray(FIX_QUALITY, jnp.int32)[state.mode]


def known_along(state: GnssState, output: jax.Array) -> jax.Array:
    """The along-row position (m) the guidance system knows after a step with `output`: the
    output's, or the last held one while the fix is missing."""
    return jnp.where(state.mode == MISSING, state.held[2], output[2])


def expected_shares(g: GnssParams, dt: float) -> dict[str, float]:
    """Long-run share of the time in each mode (renewal argument: the mean fixed run
    dt / (1 - exp(-rate dt)) steps before each fault, the faults' mean durations; concrete,
    unbatched params; durations in whole steps as drawn, rounding ignored)."""
    rates = {k: float(np.asarray(getattr(g, k))) for k in RATE_FIELDS}
    total = sum(rates.values())
    if total == 0:
        return {m: float(m == "fixed") for m in MODES}
    fixed = dt / -math.expm1(-total * dt)

    def mean(stem: str) -> float:
        return 0.5 * float(np.asarray(getattr(g, f"{stem}_min"))
                           + np.asarray(getattr(g, f"{stem}_max")))

    hold = float(np.asarray(g.hold_share))
    faults = {"float": rates["float_rate"] / total * mean("float_duration"),
              "hold": rates["outage_rate"] / total * hold * mean("outage_duration"),
              "missing": rates["outage_rate"] / total * (1 - hold) * mean("outage_duration"),
              "latency": rates["latency_rate"] / total * mean("latency_duration")}
    cycle = fixed + sum(faults.values())
    return {"fixed": fixed / cycle, **{k: v / cycle for k, v in faults.items()}}

"""Field disturbances and domain randomisation of the environment.

Each disturbance term has amplitudes in `DisturbanceParams` (zero switches it off) and draws its
randomness at reset from the episode key into a `FieldSample` of unit-scaled numbers, so one key
gives the same "common random numbers" whatever the amplitudes (switching a term off changes
nothing else). Terms (`TERMS` maps each to its fields):

- `stalk_density`: relative stalk density rho(s) along the row, s the header's position along x:
  a smooth Gaussian random field (random Fourier features, correlation length `density_length`)
  plus `N_PATCHES` patches of heavy (rho > 1) and thin (rho < 1) crop; clipped to [0.05, 3].
- `slope`: cross-slope theta(x1) (rad): a per-episode offset plus a slowly varying random field.
- `soil_force`: lateral soil force on each of the 5 axles, an Ornstein-Uhlenbeck process (N).
- `sensor_noise`: Gaussian noise on the observation (RTK-GNSS position, heading, hitch-angle
  sensors, gyros, speed, steering-angle sensor).
- `parameter_ranges`: per-episode draws of the uncertain physical parameters
  (`RANDOMISED_FIELDS`) from their documented ranges (`AggregateParams.ranges()`), scaled by
  `range_spread`: 1 spans the whole range, 0.5 half of it around the default. A user's own
  machine keeps the same relative uncertainty (the draw moves a field by the same factor as it
  would move the default; fields whose default is 0 by the same amount).
- `mass_rel_std`, `stiffness_rel_std` (no term of their own): extra relative normal perturbations
  of m_i (with I_i) and of the axle cornering coefficients, 0 in every preset (the presets draw
  those parameters from their ranges); set them through `make_env_params(disturbance=...)`.
- `trailer_fill`: the trailer receives part of the yield: m4 grows by `trailer_fill` kg per metre
  of row harvested at rho = 1 (I4 grows in proportion).
- `initial_perturbation`: random lateral offset, body angles and speed at reset.

Scenarios (`SCENARIOS`): `nominal` (every term off: deterministic), `typical` (default: the
moderate disturbances of typical field conditions) and `hard`. `field`, the former name of
`typical`, is read as `typical` wherever a scenario is named (`scenario_name`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env._names import check_names, unknown_name
from hemp_env._pytree import float_array, pytree_dataclass, replace_checked, validated
from hemp_env.physics.forces import FieldConditions
from hemp_env.physics.linalg import sum_items
from hemp_env.physics.params import N_AXLES, N_BODIES, AggregateParams

N_MODES = 16
"""Random Fourier features per random field."""
N_PATCHES = 8
"""Crop patches (heavy or thin) per episode."""
DENSITY_RANGE = (0.05, 3.0)
"""Clip range of the relative stalk density rho."""
MAX_SLOPE = 0.3
"""Clip of the cross-slope (rad, about 17 deg)."""
SCALE_RANGE = (0.5, 1.5)
"""Clip range of the randomised mass and stiffness factors."""
PATCH_EDGE = 1.0
"""Length (m) over which a patch fades in and out."""


@pytree_dataclass()
class DisturbanceParams:
    """Amplitudes of the disturbance terms (SI units; 0 switches a term off).

    density_std: std of the smooth part of rho (-); density_length: its correlation length (m);
    patch_amplitude: largest |rho - 1| of a patch (-); patch_width: mean patch length (m);
    row_length: the patches lie in the first `row_length` m of the row (a 60 s episode covers
    about 92 m);
    slope_offset_std: std of the per-episode mean cross-slope (rad); slope_std: std of its slow
    variation (rad); slope_length: correlation length of the slope (m); soil_force_std: std of
    the lateral soil force per axle (N); soil_force_time: its correlation time (s);
    noise_position (m), noise_heading (rad), noise_joint (rad), noise_rate (rad/s),
    noise_velocity (m/s), noise_steering (rad): sensor noise stds; mass_rel_std,
    stiffness_rel_std: relative stds of masses/inertias and cornering coefficients (-);
    range_spread: share (0-1) of the parameter ranges that the per-episode draws span (-);
    trailer_fill: trailer mass gain per metre of row at rho = 1 (kg/m); init_lateral (m),
    init_angle (rad), init_speed (m/s): stds of the initial perturbation.
    """

    density_std: Any
    density_length: Any
    patch_amplitude: Any
    patch_width: Any
    row_length: Any
    slope_offset_std: Any
    slope_std: Any
    slope_length: Any
    soil_force_std: Any
    soil_force_time: Any
    noise_position: Any
    noise_heading: Any
    noise_joint: Any
    noise_rate: Any
    noise_velocity: Any
    noise_steering: Any
    mass_rel_std: Any
    stiffness_rel_std: Any
    range_spread: Any
    trailer_fill: Any
    init_lateral: Any
    init_angle: Any
    init_speed: Any

    def validate(self) -> None:
        """Raise `ValueError` naming the first field that is non-finite or out of range."""
        for f in dataclasses.fields(self):
            value = np.asarray(getattr(self, f.name))
            if not np.all(np.isfinite(value)):
                raise ValueError(f"disturbance '{f.name}' must be finite, got {value.tolist()}")
            strict = f.name in _POSITIVE_FIELDS
            if not np.all(value > 0 if strict else value >= 0):
                raise ValueError(f"disturbance '{f.name}' must be {'>' if strict else '>='} 0, "
                                 f"got {value.tolist()}")
        if not np.all(np.asarray(self.range_spread) <= 1.0):
            raise ValueError(f"disturbance 'range_spread' must be <= 1 (1 spans the whole "
                             f"parameter ranges), got {np.asarray(self.range_spread).tolist()}")
        for name in ("mass_rel_std", "stiffness_rel_std"):
            if not np.all(np.asarray(getattr(self, name)) <= 0.5):
                raise ValueError(f"disturbance '{name}' must be <= 0.5 (factors are clipped "
                                 f"to {SCALE_RANGE})")

    def replace(self, **changes: Any) -> DisturbanceParams:
        """A new object with `changes` applied (validated)."""
        return replace_checked(self, changes, float_array)

    @classmethod
    def preset(cls, scenario: str) -> DisturbanceParams:
        """The amplitudes of a named scenario (see `SCENARIOS`, `scenario_name`)."""
        scenario = scenario_name(scenario)
        return validated(cls(**{k: float_array(k, v) for k, v in SCENARIOS[scenario].items()}))

    def with_terms(self, terms: Mapping[str, bool], scenario: str = "typical"
                   ) -> DisturbanceParams:
        """Switch terms on (True: the values of `scenario`, or of `typical` if that is
        nominal) or off (False: amplitudes zero). Unknown term names raise `ValueError`."""
        check_names("disturbance term", terms, list(TERMS))
        scenario = scenario_name(scenario)
        source = SCENARIOS["typical" if scenario == "nominal" else scenario]
        changes = {}
        for term, enabled in terms.items():
            for name in TERMS[term]:
                changes[name] = source[name] if enabled else 0.0
        return self.replace(**changes)

    def active_terms(self) -> dict[str, bool]:
        """Which terms have a non-zero amplitude (concrete params only)."""
        return {term: any(bool(np.any(np.asarray(getattr(self, n)) != 0)) for n in names)
                for term, names in TERMS.items()}


_POSITIVE_FIELDS = frozenset({"density_length", "patch_width", "row_length", "slope_length",
                              "soil_force_time"})

TERMS: dict[str, tuple[str, ...]] = {
    "stalk_density": ("density_std", "patch_amplitude"),
    "slope": ("slope_offset_std", "slope_std"),
    "soil_force": ("soil_force_std",),
    "sensor_noise": ("noise_position", "noise_heading", "noise_joint", "noise_rate",
                     "noise_velocity", "noise_steering"),
    "parameter_ranges": ("range_spread",),
    "trailer_fill": ("trailer_fill",),
    "initial_perturbation": ("init_lateral", "init_angle", "init_speed"),
}
"""Disturbance term -> the `DisturbanceParams` amplitudes it owns."""

_SHAPE = {"density_length": 10.0, "patch_width": 6.0, "row_length": 100.0, "slope_length": 40.0,
          "soil_force_time": 0.5}
EXTRA_PERTURBATIONS = ("mass_rel_std", "stiffness_rel_std")
"""Relative perturbations on top of the parameter ranges, off in every preset."""
_OFF = {name: 0.0 for names in (*TERMS.values(), EXTRA_PERTURBATIONS) for name in names}
_TYPICAL = {
    "density_std": 0.15, "patch_amplitude": 0.4,
    "slope_offset_std": math.radians(1.0), "slope_std": math.radians(1.5),
    "soil_force_std": 250.0,
    "noise_position": 0.02, "noise_heading": math.radians(0.2), "noise_joint": math.radians(0.3),
    "noise_rate": math.radians(0.5), "noise_velocity": 0.02, "noise_steering": math.radians(0.2),
    "mass_rel_std": 0.0, "stiffness_rel_std": 0.0, "range_spread": 0.5,
    "trailer_fill": 6.0,
    "init_lateral": 0.1, "init_angle": math.radians(0.5), "init_speed": 0.05,
}
_HARD = {
    "density_std": 0.3, "patch_amplitude": 0.7,
    "slope_offset_std": math.radians(3.0), "slope_std": math.radians(3.0),
    "soil_force_std": 700.0,
    "noise_position": 0.05, "noise_heading": math.radians(0.5), "noise_joint": math.radians(0.8),
    "noise_rate": math.radians(1.5), "noise_velocity": 0.05, "noise_steering": math.radians(0.5),
    "mass_rel_std": 0.0, "stiffness_rel_std": 0.0, "range_spread": 1.0,
    "trailer_fill": 12.0,
    "init_lateral": 0.3, "init_angle": math.radians(1.5), "init_speed": 0.1,
}
SCENARIOS: dict[str, dict[str, float]] = {
    "nominal": {**_SHAPE, **_OFF},
    "typical": {**_SHAPE, **_TYPICAL},
    "hard": {**_SHAPE, **_HARD, "density_length": 6.0, "patch_width": 8.0, "slope_length": 25.0},
}
"""Named presets of `DisturbanceParams` values (SI units)."""
SCENARIO_ALIASES = {"field": "typical"}
"""Former scenario names -> the scenario they name now (run folders, command lines and the
shipped agents' config.json that name them are read as the current name)."""


def scenario_name(scenario: str) -> str:
    """The `SCENARIOS` key `scenario` names (an alias in `SCENARIO_ALIASES` mapped);
    `ValueError` (the closest and all valid names) for an unknown one."""
    scenario = SCENARIO_ALIASES.get(scenario, scenario)
    if scenario not in SCENARIOS:
        raise unknown_name("scenario", scenario, list(SCENARIOS))
    return scenario


@pytree_dataclass()
class FieldSample:
    """Per-episode random draws, unit-scaled (the amplitudes are applied when evaluated).

    density_freq, slope_freq (N_MODES,): standard normal wave numbers (divided by the
    correlation length on use); density_phase, slope_phase (N_MODES,): phases (rad);
    patch_centre (N_PATCHES,) m along the row; patch_width (N_PATCHES,) relative (0.5-1.5);
    patch_gain (N_PATCHES,) in +-[0.5, 1] (sign: heavy or thin crop); slope_offset ():
    standard normal; mass_z (4,), stiffness_z (5,): standard normals; range_u
    (N_RANGE_DRAWS,): uniforms in [0, 1), one per element of `RANDOMISED_FIELDS`.
    """

    density_freq: jax.Array
    density_phase: jax.Array
    patch_centre: jax.Array
    patch_width: jax.Array
    patch_gain: jax.Array
    slope_freq: jax.Array
    slope_phase: jax.Array
    slope_offset: jax.Array
    mass_z: jax.Array
    stiffness_z: jax.Array
    range_u: jax.Array


RANDOMISED_FIELDS = ("m", "I", "cornering_coeff", "relaxation_length", "mass_centre_lateral",
                     "harvester_axle", "trailer_axle", "lateral_friction", "rolling_resistance",
                     "turn_slip_saturation", "load_sensitivity", "drawbar_height")
"""`AggregateParams` fields drawn per episode from their ranges (`parameter_ranges` term):
those whose value is uncertain and that move the results (docs/parameters.md). Geometry the
user measures (a, l, wheelbase, header offset) and the drive setting are not randomised."""


def _range_table() -> tuple[tuple[str, int, np.ndarray, np.ndarray, np.ndarray], ...]:
    """(field, first draw index, default, low, high) of each randomised field.

    Host numpy only: this runs at import, before `hemp_env` configures JAX's dispatch (creating
    a JAX array here would start the backend with the default settings)."""
    ranges = AggregateParams.ranges()
    defaults = {f.name: f.default for f in dataclasses.fields(AggregateParams)}
    table, start = [], 0
    for name in RANDOMISED_FIELDS:
        default = np.asarray(defaults[name], np.float64)
        low, high = ranges[name]
        table.append((name, start, default, low, high))
        start += default.size
    return tuple(table)


_RANGES = _range_table()
N_RANGE_DRAWS = sum(default.size for _, _, default, _, _ in _RANGES)
"""Uniform draws per episode for the parameter ranges."""
FIELD_UNIFORMS = 2 * N_MODES + 4 * N_PATCHES + N_RANGE_DRAWS
"""Uniform draws `sample_field` needs."""
FIELD_NORMALS = 2 * N_MODES + 1 + N_BODIES + N_AXLES
"""Standard normal draws `sample_field` needs."""


def sample_field(uniform: jax.Array, normal: jax.Array, row_length: jax.Array | float
                 ) -> FieldSample:
    """The episode's random field features from (FIELD_UNIFORMS,) uniforms in [0, 1) and
    (FIELD_NORMALS,) standard normals; patches are spread over `row_length` (m)."""
    phases = 2.0 * jnp.pi * uniform[:2 * N_MODES]
    patch = uniform[2 * N_MODES:2 * N_MODES + 4 * N_PATCHES].reshape(4, N_PATCHES)
    sign = jnp.where(patch[3] < 0.5, 1.0, -1.0)
    scales = normal[2 * N_MODES + 1:]
    return FieldSample(
        density_freq=normal[:N_MODES],
        density_phase=phases[:N_MODES],
        patch_centre=patch[0] * row_length,
        patch_width=0.5 + patch[1],
        patch_gain=sign * (0.5 + 0.5 * patch[2]),
        slope_freq=normal[N_MODES:2 * N_MODES],
        slope_phase=phases[N_MODES:],
        slope_offset=normal[2 * N_MODES],
        mass_z=scales[:N_BODIES],
        stiffness_z=scales[N_BODIES:],
        range_u=uniform[2 * N_MODES + 4 * N_PATCHES:],
    )


def _random_field(freq: jax.Array, phase: jax.Array, length: jax.Array,
                  position: jax.Array) -> jax.Array:
    """Unit-variance stationary Gaussian-like field at `position` (m), correlation `length`."""
    return jnp.sqrt(2.0 / N_MODES) * sum_items(jnp.cos(freq / length * position + phase))


def stalk_density(d: DisturbanceParams, sample: FieldSample, position: jax.Array) -> jax.Array:
    """Relative stalk density rho (-) at `position` (m along the row), scalar."""
    smooth = d.density_std * _random_field(sample.density_freq, sample.density_phase,
                                           d.density_length, position)
    half = 0.5 * d.patch_width * sample.patch_width
    offset = position - sample.patch_centre
    window = 0.5 * (jnp.tanh((offset + half) / PATCH_EDGE) - jnp.tanh((offset - half) / PATCH_EDGE))
    patches = d.patch_amplitude * sum_items(sample.patch_gain * window)
    return jnp.clip(1.0 + smooth + patches, *DENSITY_RANGE)


def cross_slope(d: DisturbanceParams, sample: FieldSample, position: jax.Array) -> jax.Array:
    """Cross-slope theta (rad) at `position` (m along the row), scalar."""
    varying = d.slope_std * _random_field(sample.slope_freq, sample.slope_phase, d.slope_length,
                                          position)
    return jnp.clip(d.slope_offset_std * sample.slope_offset + varying, -MAX_SLOPE, MAX_SLOPE)


def field_conditions(d: DisturbanceParams, sample: FieldSample, header_x: jax.Array,
                     tractor_x: jax.Array, soil_z: jax.Array) -> FieldConditions:
    """Conditions for one control step: rho at the header, slope at the tractor, soil forces."""
    return FieldConditions(stalk_density=stalk_density(d, sample, header_x),
                           slope=cross_slope(d, sample, tractor_x),
                           soil_force=d.soil_force_std * soil_z)


def soil_force_update(d: DisturbanceParams, noise: jax.Array, soil_z: jax.Array,
                      dt: float) -> jax.Array:
    """One exact Ornstein-Uhlenbeck step (unit variance) of the soil-force state, (5,).

    noise: (5,) standard normal draws for this step.
    """
    decay = jnp.exp(-dt / d.soil_force_time)
    return decay * soil_z + jnp.sqrt(1.0 - decay**2) * noise


def ranged_parameters(base: AggregateParams, spread: jax.Array, range_u: jax.Array
                      ) -> dict[str, jax.Array]:
    """The `RANDOMISED_FIELDS` of `base` moved by this episode's range draws.

    Each element's draw x = low + u (high - low) from the default machine's range moves the
    default by x - default: a field with a non-zero default is scaled by
    1 + spread (x - default) / default, one whose default is 0 shifted by spread (x - 0).
    """
    changes = {}
    for name, start, default, low, high in _RANGES:
        u = range_u[..., start:start + default.size].reshape(range_u.shape[:-1] + default.shape)
        delta = spread.reshape(spread.shape + (1,) * default.ndim) * (low + u * (high - low)
                                                                   - default)
        relative = np.where(default != 0, default, 1.0)
        value = getattr(base, name)
        changes[name] = jnp.where(default != 0, value * (1.0 + delta / relative), value + delta)
    return changes


def parameter_bounds(base: AggregateParams, d: DisturbanceParams, name: str
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) host arrays of field `name` over every draw of `ranged_parameters` at the
    widest `range_spread` of `d` (the field of `base` itself where it is not randomised or the
    spread is 0); concrete params only."""
    value = np.asarray(getattr(base, name), np.float64)
    entry = [row for row in _RANGES if row[0] == name]
    if not entry:
        return value, value
    _, _, default, low, high = entry[0]
    spread = float(np.max(np.asarray(d.range_spread)))
    ends = []
    for x in (low, high):
        delta = spread * (x - default)
        relative = np.where(default != 0, default, 1.0)
        ends.append(np.where(default != 0, value * (1.0 + delta / relative), value + delta))
    return np.minimum(*ends), np.maximum(*ends)


def episode_aggregate(base: AggregateParams, d: DisturbanceParams, sample: FieldSample,
                      trailer_load: jax.Array) -> AggregateParams:
    """The aggregate of this episode: parameters drawn from their ranges, then the relative
    mass and stiffness perturbations, and the trailer `trailer_load` (kg) heavier. Inertias
    follow their masses (I_i scales with m_i, I4 with the loaded trailer)."""
    drawn = ranged_parameters(base, jnp.asarray(d.range_spread), sample.range_u)
    mass_scale = jnp.clip(1.0 + d.mass_rel_std * sample.mass_z, *SCALE_RANGE)
    stiffness_scale = jnp.clip(1.0 + d.stiffness_rel_std * sample.stiffness_z, *SCALE_RANGE)
    m = drawn["m"] * mass_scale
    fill = jnp.zeros_like(m).at[..., 3].set(trailer_load)
    I = drawn["I"] * (m + fill) / base.m
    drawn.update(m=m + fill, I=I, cornering_coeff=drawn["cornering_coeff"] * stiffness_scale)
    return dataclasses.replace(base, **drawn)

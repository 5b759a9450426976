"""Physical parameters of the trailed hemp harvesting aggregate.

`AggregateParams` is a frozen dataclass registered as a JAX pytree, so it can be passed through
`jax.jit`, stacked and `jax.vmap`-ed. All values are SI (kg, m, s, N, rad). Paper notation is kept
for `m`, `I`, `a`, `l` (seed paper, eq. 2-3). Each field carries its unit, meaning and source in
`dataclasses.fields(AggregateParams)[k].metadata`; `AggregateParams.describe()` prints them.

Bodies: 1 tractor, 2 harvester, 3 hitch mechanism (drawbar with the trailer's front axle),
4 trailer body. Axles (5): tractor front (steered), tractor rear (driven), harvester, hitch
mechanism (trailer turntable axle), trailer rear.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace
from typing import Any

import jax
import numpy as np

from hemp_env._pytree import float_array, validated
from hemp_env.physics import params_file
from hemp_env.physics.statics import static_axle_loads

N_BODIES = 4
N_AXLES = 5
AXLE_NAMES = ("tractor_front", "tractor_rear", "harvester", "hitch", "trailer_rear")


def _param(default: Any, unit: str, doc: str, source: str, shape: tuple[int, ...] = (),
           constraint: str = "finite", spread: Any = None) -> Any:
    """A dataclass field with physical metadata; `constraint` is one of finite, >0, >=0.

    spread: the uncertainty range of the default machine's value, (low, high), or one such
    pair per element for a vector field; None for a value known exactly (or a numerical
    choice). The `typical` and `hard` domain randomisation draws from these ranges.
    """
    return dataclasses.field(
        default=default,
        metadata={"unit": unit, "doc": doc, "source": source, "shape": shape,
                  "constraint": constraint, "range": spread},
    )


@dataclasses.dataclass(frozen=True)
class AggregateParams:
    """Every physical parameter of the aggregate (SI units; see module docstring for numbering).

    Leaves may carry leading batch dimensions (for `jax.vmap` over parameter sets), the same
    for every field; the trailing shape must be the documented one. Construct with `default()`,
    `from_dict()`, `load()` or `replace()`, which validate concrete values (`ValueError` naming
    the field). The constructor itself does not validate: JAX rebuilds the pytree through it
    with tracers, cotangents and `in_axes` markers (`jax.grad`, `jax.tree.map`, `jax.vmap`
    all work on it); call `validate()` after building one by hand.
    """

    # --- masses and geometry (paper notation) ---
    m: Any = _param((3435.0, 2200.0, 350.0, 3000.0), "kg",
                    "masses m1..m4 of tractor, harvester, hitch mechanism, trailer",
                    "m1: MTZ-80 operating weight 33.7 kN (range up to ballasted); m2, m3 "
                    "estimate; m4: 2PTS-4 1.7 t empty, 4 t payload; 3 t is its body filled with "
                    "baled-density hemp stalks (estimate), up to 5.7 t fully loaded", (4,), ">0",
                    ((3435.0, 4100.0), (1900.0, 2600.0), (300.0, 450.0), (1700.0, 5700.0)))
    I: Any = _param((4150.0, 4400.0, 120.0, 5000.0), "kg m^2",
                    "yaw moments of inertia I1..I4 about the vertical axis through C_i",
                    "estimate: I1 radius of gyration 1.1 m; I2 a 1500 kg frame (4 m x 2 m) plus "
                    "a 700 kg header 1 m to the right and 1.1 m ahead of C2; I4 a 4.0 m x 2.2 m "
                    "trailer platform", (4,), ">0",
                    ((3500.0, 5000.0), (3000.0, 5500.0), (90.0, 160.0), (4000.0, 6500.0)))
    a: Any = _param((1.45, 2.6, 1.3, 1.6), "m",
                    "a1: front axle -> C1; a2..a4: front joint O_i -> mass centre C_i",
                    "estimate (a1: about 39 % of tractor weight on the front axle)", (4,), ">=0",
                    ((1.35, 1.55), (2.3, 2.9), (1.1, 1.5), (1.4, 1.9)))
    l: Any = _param((3.27, 4.2, 1.6), "m",
                    "l1: front axle -> hitch O2; l2: O2 -> O3; l3: O3 -> king pin O4",
                    "estimate (l1: hitch 0.9 m behind the rear axle)", (3,), ">=0",
                    ((3.17, 3.37), (3.9, 4.5), (1.4, 1.8)))
    tractor_wheelbase: Any = _param(2.37, "m", "tractor front axle -> rear (driven) axle",
                                    "MTZ-80 specification (2370 mm)", (), ">0")
    harvester_axle: Any = _param(2.9, "m", "O2 -> harvester axle, along the harvester axis",
                                 "estimate (second largest elasticity of the settling "
                                 "distance, docs/parameters.md)", (), ">0", (2.5, 3.3))
    hitch_axle: Any = _param(1.6, "m",
                             "O3 -> axle of the hitch mechanism (trailer turntable axle at O4)",
                             "estimate (= l3: the axle sits under the king pin)", (), ">0",
                             (1.4, 1.8))
    trailer_axle: Any = _param(3.2, "m", "king pin O4 -> trailer rear axle",
                               "estimate (2PTS-4 wheelbase about 3 m)", (), ">0", (2.9, 3.5))
    header_behind: Any = _param(1.5, "m", "O2 -> header (pulling apparatus), along the axis",
                                "estimate", (), ">=0", (1.2, 1.8))
    header_offset: Any = _param(1.0, "m",
                                "header offset from the harvester axis, positive to the right",
                                "estimate (half the 1.9 m width beside the axis)", (),
                                "finite", (0.9, 1.1))
    working_width: Any = _param(1.9, "m", "working width B of the pulling apparatus",
                                "KK-1.9 harvester", (), ">0")
    max_steering_angle: Any = _param(math.radians(30.0), "rad",
                                     "largest front-wheel steering angle |alpha|",
                                     "AgOpenGPS default (30 deg)", (), ">0")
    # --- tyres and soil ---
    cornering_coeff: Any = _param((4.5, 5.5, 5.0, 5.0, 5.0), "1/rad",
                                  "cornering stiffness of each axle per unit axle load "
                                  "(k_y = coeff * N, the lateral withdrawal resistance)",
                                  "estimate: 4-6 per rad on firm soil, about half on loose "
                                  "soil (range)", (5,), ">0", ((2.5, 6.0),) * 5)
    lateral_friction: Any = _param(0.6, "-", "lateral adhesion mu_y: |F_y| saturates at mu_y N",
                                   "estimate for tyres on stubble", (), ">0", (0.4, 0.8))
    rolling_resistance: Any = _param(0.08, "-", "rolling resistance coefficient f_r",
                                     "estimate for stubble (firm 0.05 to tilled 0.12)", (),
                                     ">=0", (0.05, 0.12))
    speed_eps: Any = _param(0.3, "m/s",
                            "low-speed regularisation of slip angle and resistance signs",
                            "numerical choice", (), ">0")
    # --- traction (tractor rear axle) ---
    adhesion: Any = _param(0.65, "-", "traction adhesion coefficient phi of the driven axle",
                           "estimate (tractor tyres on stubble 0.6-0.8)", (), ">0", (0.5, 0.8))
    drive_no_load_speed: Any = _param(1.65, "m/s",
                                      "speed at which the governor characteristic gives "
                                      "zero draft force (gear and throttle setting)",
                                      "estimate, tuned for about 1.5 m/s working speed", (), ">0")
    drive_governor_slope: Any = _param(1.0e5, "N s/m",
                                       "slope of the falling draft-force characteristic",
                                       "estimate (regulator branch of the governor)", (), ">0",
                                       (5.0e4, 2.0e5))
    # --- turning resistance ---
    turn_resistance_arm: Any = _param((0.06, 0.05, 0.04, 0.05), "m",
                                      "turning resistance moment per unit normal load of "
                                      "each body's wheels: M_max_i = arm_i * N_i",
                                      "estimate (f_r x half track)", (4,), ">=0",
                                      ((0.03, 0.09), (0.025, 0.075), (0.02, 0.06),
                                       (0.025, 0.075)))
    turn_rate_eps: Any = _param(0.05, "rad/s", "yaw-rate scale of the saturating M_rf_i",
                                "numerical choice", (), ">0")
    turn_slip_saturation: Any = _param(6.7, "1/m",
                                       "magnitude of the turn slip omega_i / v_i at which "
                                       "M_rf_i nears its bore-torque limit; 0: the limit at "
                                       "any speed (the bore torque law)",
                                       "estimate: 1 / contact-patch half-length (0.15 m; "
                                       "0.1-0.25 m for these tyres)", (), ">=0", (4.0, 10.0))
    # --- tyre transients and load transfer ---
    relaxation_length: Any = _param((0.45, 0.8, 0.5, 0.45, 0.5), "m",
                                    "lateral relaxation length sigma_j of each axle's tyres: "
                                    "the side force lags the slip angle over sigma_j of "
                                    "rolling (time constant sigma_j / v); all 0: no lag "
                                    "(the state then has no tyre entries)",
                                    "estimate: of the order of the tyre's rolling radius "
                                    "(front 9.00-20: 0.47 m, rear 15.5R38: 0.78 m, implement "
                                    "tyres 0.45-0.5 m); transient model after Pacejka, Tyre "
                                    "and Vehicle Dynamics", (5,), ">=0",
                                    ((0.3, 0.7), (0.5, 1.1), (0.3, 0.7), (0.3, 0.7),
                                     (0.3, 0.7)))
    drawbar_height: Any = _param(0.45, "m",
                                 "height of the drawbar pull above ground at the hitch O2: "
                                 "the towed units' resistance P moves P h / wheelbase of "
                                 "load from the tractor's front to its rear axle; 0: none",
                                 "estimate (tractor drawbars 0.35-0.55 m above ground)", (),
                                 ">=0", (0.35, 0.55))
    mass_centre_height: Any = _param((0.9, 0.8, 0.6, 1.2), "m",
                                     "height of the mass centres C1..C4 above ground "
                                     "(cross-slope lateral load transfer)", "estimate",
                                     (4,), ">=0", ((0.8, 1.0), (0.6, 1.0), (0.4, 0.8),
                                                   (1.0, 1.6)))
    track_width: Any = _param((1.45, 1.6, 1.8, 1.8, 1.8), "m",
                              "track width of each axle (distance between its wheels)",
                              "MTZ-80: front 1.2-1.8 m, rear 1.4-2.1 m adjustable (the row "
                              "setting shown); implements estimate", (5,), ">0",
                              ((1.2, 1.8), (1.4, 2.1), (1.6, 2.0), (1.6, 2.0), (1.6, 2.0)))
    load_sensitivity: Any = _param(1.0 / 3.0, "-",
                                   "degression kappa of a wheel's cornering stiffness with its "
                                   "load: c N_w (1 - kappa (N_w / N_bar - 1)); an axle whose "
                                   "wheels carry N/2 (1 +- r) keeps c N (1 - kappa r^2); 0: "
                                   "linear tyres, lateral load transfer has no effect",
                                   "estimate: 1/3 puts a wheel's peak cornering stiffness at "
                                   "twice its even load", (), ">=0", (0.2, 0.5))
    mass_centre_lateral: Any = _param((0.0, 0.3, 0.0, 0.0), "m",
                                      "lateral offset of C1..C4 from the body axis, positive "
                                      "to the right (as header_offset); with c1 != 0 the "
                                      "coordinates (x1, y1) locate the tractor axis point "
                                      "level with C1",
                                      "estimate: c2 from a 700 kg header 1 m right of the "
                                      "axis on the 2200 kg harvester", (4,), "finite",
                                      ((0.0, 0.0), (0.1, 0.45), (0.0, 0.0), (-0.1, 0.1)))
    # --- crop ---
    stalk_p0: Any = _param(800.0, "N/m", "pulling resistance per metre of width at zero speed",
                           "estimate: P_th = B rho (p0 + p1 v) about 2.5 kN at 1.5 m/s", (),
                           ">=0", (500.0, 1100.0))
    stalk_p1: Any = _param(350.0, "N s/m^2", "speed coefficient of the pulling resistance",
                           "estimate", (), ">=0", (200.0, 500.0))
    gravity: Any = _param(9.81, "m/s^2", "gravitational acceleration", "standard", (), ">0")

    # ------------------------------------------------------------------ construction
    @classmethod
    def default(cls) -> AggregateParams:
        """The documented MTZ-80 + KK-1.9 + 2PTS-4 aggregate (parameter table in the README)."""
        return cls.from_dict({})

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> AggregateParams:
        """Defaults overridden by `values` (name -> number or sequence); unknown keys raise."""
        names = cls.field_names()
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ValueError(f"unknown parameter(s) {unknown}; valid names: {list(names)}")
        kwargs = {}
        for f in dataclasses.fields(cls):
            raw = values.get(f.name, f.default)
            kwargs[f.name] = float_array(f.name, raw)
        return validated(cls(**kwargs))

    def replace(self, **changes: Any) -> AggregateParams:
        """A new params object with `changes` applied (validated unless a value is traced)."""
        unknown = sorted(set(changes) - set(self.field_names()))
        if unknown:
            raise ValueError(f"unknown parameter(s) {unknown}; "
                             f"valid names: {list(self.field_names())}")
        converted = {k: float_array(k, v) for k, v in changes.items()}
        return validated(dataclasses.replace(self, **converted))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def load(cls, path: str | Any) -> AggregateParams:
        """Parameters from a TOML or YAML file (missing names keep their defaults, unknown
        names raise `ValueError`, `hemp_env.physics.params_file`)."""
        return cls.from_dict(params_file.read_table(path))

    def save(self, path: str | Any) -> Any:
        """Write all parameters (unbatched) to a TOML or YAML file (chosen by suffix), with
        their units; returns the path."""
        units = {f.name: f.metadata["unit"] for f in dataclasses.fields(self)}
        return params_file.write_table(self.to_dict(), units, path)

    def to_dict(self) -> dict[str, float | list[float]]:
        """Plain-Python values (floats or nested lists), e.g. for TOML/YAML/JSON files."""
        return {k: _shortest_floats(np.asarray(getattr(self, k))) for k in self.field_names()}

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        """Raise `ValueError` naming the first invalid field (shape, NaN/inf, sign, geometry)."""
        batch_shape = None
        for f in dataclasses.fields(self):
            value = np.asarray(getattr(self, f.name))
            shape = f.metadata["shape"]
            if value.ndim < len(shape) or tuple(value.shape[value.ndim - len(shape):]) != shape:
                raise ValueError(f"parameter '{f.name}' must have trailing shape {shape}, "
                                 f"got {value.shape}")
            leading = value.shape[: value.ndim - len(shape)]
            batch_shape = leading if batch_shape is None else batch_shape
            if leading != batch_shape:
                raise ValueError(f"parameter '{f.name}' has shape {value.shape}: expected "
                                 f"{batch_shape + shape} (all fields share the batch shape "
                                 f"{batch_shape})")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"parameter '{f.name}' must be finite, got {value.tolist()}")
            constraint = f.metadata["constraint"]
            if constraint == ">0" and not np.all(value > 0):
                raise ValueError(f"parameter '{f.name}' ({f.metadata['doc']}) must be > 0, "
                                 f"got {value.tolist()}")
            if constraint == ">=0" and not np.all(value >= 0):
                raise ValueError(f"parameter '{f.name}' ({f.metadata['doc']}) must be >= 0, "
                                 f"got {value.tolist()}")
        if not np.all(np.asarray(self.max_steering_angle) < np.pi / 2):
            raise ValueError("parameter 'max_steering_angle' must be below pi/2 rad")
        host = SimpleNamespace(**{k: np.asarray(getattr(self, k)) for k in self.field_names()})
        loads = static_axle_loads(host, xp=np)
        if not np.all(loads > 0):
            bad = [AXLE_NAMES[j] for j in range(N_AXLES) if not np.all(loads[j] > 0)]
            raise ValueError(f"geometry gives non-positive static load on axle(s) {bad} "
                             f"(loads {loads.tolist()} N): check 'a', 'l' and the axle positions")

    @classmethod
    def ranges(cls) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Uncertainty range (low, high) of every field that has one, arrays of the field's
        shape (SI units): the default machine's plausible values (see `describe`)."""
        out = {}
        for f in dataclasses.fields(cls):
            spread = f.metadata["range"]
            if spread is not None:
                bounds = np.asarray(spread, dtype=np.float64)  # (2,) or (k, 2)
                out[f.name] = (bounds[..., 0], bounds[..., 1])
        return out

    @classmethod
    def describe(cls) -> str:
        """A Markdown table of every parameter: name, default, range, unit, meaning, source."""
        rows = ["| name | default | range | unit | meaning | source |",
                "|---|---|---|---|---|---|"]
        for f in dataclasses.fields(cls):
            md = f.metadata
            rows.append(f"| `{f.name}` | {_fmt(f.default)} | {_fmt_range(md['range'])} | "
                        f"{md['unit']} | {md['doc']} | {md['source']} |")
        return "\n".join(rows)


FORMER_DEFAULTS: dict[str, Any] = {
    "m": (3700.0, 2200.0, 350.0, 3000.0), "I": (4500.0, 3500.0, 120.0, 5000.0),
    "turn_slip_saturation": 0.0, "relaxation_length": (0.0,) * 5, "drawbar_height": 0.0,
    "load_sensitivity": 0.0, "mass_centre_lateral": (0.0,) * 4,
}
"""The earlier defaults where today's differ: the bore torque law, tyres without lag, no load
transfer, mass centres on the body axes and the former masses and inertias
(`AggregateParams.default().replace(**FORMER_DEFAULTS)`, for comparisons with the former model;
see scripts/physics_changes.py)."""


def _fmt(value: Any) -> str:
    if isinstance(value, tuple):
        return "(" + ", ".join(f"{v:g}" for v in value) + ")"
    return f"{value:g}"


def _fmt_range(spread: Any) -> str:
    if spread is None:
        return "-"
    if isinstance(spread[0], tuple):
        return "; ".join(f"{lo:g}-{hi:g}" for lo, hi in spread)
    return f"{spread[0]:g}-{spread[1]:g}"


def _shortest_floats(value: np.ndarray) -> float | list:
    """Python floats with the shortest repr that round-trips at the array's own precision."""
    if value.dtype == np.float32:
        flat = [float(np.format_float_positional(v, unique=True, trim="0"))
                for v in value.reshape(-1)]
        return np.asarray(flat).reshape(value.shape).tolist()
    return value.astype(np.float64).tolist()


jax.tree_util.register_dataclass(
    AggregateParams,
    data_fields=[f.name for f in dataclasses.fields(AggregateParams)],
    meta_fields=[],
)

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

N_BODIES = 4
N_AXLES = 5
AXLE_NAMES = ("tractor_front", "tractor_rear", "harvester", "hitch", "trailer_rear")


def _param(default: Any, unit: str, doc: str, source: str, shape: tuple[int, ...] = (),
           constraint: str = "finite") -> Any:
    """A dataclass field with physical metadata; `constraint` is one of finite, >0, >=0."""
    return dataclasses.field(
        default=default,
        metadata={"unit": unit, "doc": doc, "source": source, "shape": shape,
                  "constraint": constraint},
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
    m: Any = _param((3700.0, 2200.0, 350.0, 3000.0), "kg",
                    "masses m1..m4 of tractor, harvester, hitch mechanism, trailer",
                    "m1: MTZ-80 operating weight about 33.7 kN; m2..m4 estimate "
                    "(m4: 2PTS-4 1.7 t empty + load)", (4,), ">0")
    I: Any = _param((4500.0, 3500.0, 120.0, 5000.0), "kg m^2",
                    "yaw moments of inertia I1..I4 about the vertical axis through C_i",
                    "estimate (I1: radius of gyration about 1.1 m)", (4,), ">0")
    a: Any = _param((1.45, 2.6, 1.3, 1.6), "m",
                    "a1: front axle -> C1; a2..a4: front joint O_i -> mass centre C_i",
                    "estimate (a1: about 39 % of tractor weight on the front axle)", (4,), ">=0")
    l: Any = _param((3.27, 4.2, 1.6), "m",
                    "l1: front axle -> hitch O2; l2: O2 -> O3; l3: O3 -> king pin O4",
                    "estimate (l1: hitch 0.9 m behind the rear axle)", (3,), ">=0")
    tractor_wheelbase: Any = _param(2.37, "m", "tractor front axle -> rear (driven) axle",
                                    "commonly quoted for MTZ-80", (), ">0")
    harvester_axle: Any = _param(2.9, "m", "O2 -> harvester axle, along the harvester axis",
                                 "estimate", (), ">0")
    hitch_axle: Any = _param(1.6, "m",
                             "O3 -> axle of the hitch mechanism (trailer turntable axle at O4)",
                             "estimate (= l3: the axle sits under the king pin)", (), ">0")
    trailer_axle: Any = _param(3.2, "m", "king pin O4 -> trailer rear axle", "estimate", (), ">0")
    header_behind: Any = _param(1.5, "m", "O2 -> header (pulling apparatus), along the axis",
                                "estimate", (), ">=0")
    header_offset: Any = _param(1.0, "m",
                                "header offset from the harvester axis, positive to the right",
                                "estimate", ())
    working_width: Any = _param(1.9, "m", "working width B of the pulling apparatus",
                                "KK-1.9 harvester", (), ">0")
    max_steering_angle: Any = _param(math.radians(30.0), "rad",
                                     "largest front-wheel steering angle |alpha|",
                                     "AgOpenGPS default (30 deg)", (), ">0")
    # --- tyres and soil ---
    cornering_coeff: Any = _param((4.5, 5.5, 5.0, 5.0, 5.0), "1/rad",
                                  "cornering stiffness of each axle per unit axle load "
                                  "(k_y = coeff * N, the lateral withdrawal resistance)",
                                  "estimate: 4-6 x axle load per rad on soil", (5,), ">0")
    lateral_friction: Any = _param(0.6, "-", "lateral adhesion mu_y: |F_y| saturates at mu_y N",
                                   "estimate for tyres on stubble", (), ">0")
    rolling_resistance: Any = _param(0.08, "-", "rolling resistance coefficient f_r",
                                     "estimate for stubble", (), ">=0")
    speed_eps: Any = _param(0.3, "m/s",
                            "low-speed regularisation of slip angle and resistance signs",
                            "numerical choice", (), ">0")
    # --- traction (tractor rear axle) ---
    adhesion: Any = _param(0.65, "-", "traction adhesion coefficient phi of the driven axle",
                           "estimate (tractor tyres on stubble 0.6-0.8)", (), ">0")
    drive_no_load_speed: Any = _param(1.65, "m/s",
                                      "speed at which the governor characteristic gives "
                                      "zero draft force (gear and throttle setting)",
                                      "estimate, tuned for about 1.5 m/s working speed", (), ">0")
    drive_governor_slope: Any = _param(1.0e5, "N s/m",
                                       "slope of the falling draft-force characteristic",
                                       "estimate (regulator branch of the governor)", (), ">0")
    # --- turning resistance ---
    turn_resistance_arm: Any = _param((0.06, 0.05, 0.04, 0.05), "m",
                                      "turning resistance moment per unit normal load of "
                                      "each body's wheels: M_max_i = arm_i * N_i",
                                      "estimate (f_r x half track)", (4,), ">=0")
    turn_rate_eps: Any = _param(0.05, "rad/s", "yaw-rate scale of the saturating M_rf_i",
                                "numerical choice", (), ">0")
    turn_slip_saturation: Any = _param(0.0, "1/m",
                                       "magnitude of the turn slip omega_i / v_i at which "
                                       "M_rf_i nears its "
                                       "bore-torque limit; 0: the limit at any speed (bore "
                                       "torque law)",
                                       "0 keeps the bore torque law; about 1 / contact-patch "
                                       "half-length, 5-10 1/m, for rolling tyres (estimate)",
                                       (), ">=0")
    # --- crop ---
    stalk_p0: Any = _param(800.0, "N/m", "pulling resistance per metre of width at zero speed",
                           "estimate: P_th = B rho (p0 + p1 v) about 2.5 kN at 1.5 m/s", (), ">=0")
    stalk_p1: Any = _param(350.0, "N s/m^2", "speed coefficient of the pulling resistance",
                           "estimate", (), ">=0")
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
        """Parameters from a TOML or YAML file (missing names keep their defaults)."""
        from hemp_env.physics.params_file import load_params

        return load_params(path)

    def save(self, path: str | Any) -> Any:
        """Write all parameters to a TOML or YAML file (chosen by suffix); returns the path."""
        from hemp_env.physics.params_file import save_params

        return save_params(self, path)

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
        from hemp_env.physics.forces import static_axle_loads  # local: forces imports this module

        host = SimpleNamespace(**{k: np.asarray(getattr(self, k)) for k in self.field_names()})
        loads = static_axle_loads(host, xp=np)
        if not np.all(loads > 0):
            bad = [AXLE_NAMES[j] for j in range(N_AXLES) if not np.all(loads[j] > 0)]
            raise ValueError(f"geometry gives non-positive static load on axle(s) {bad} "
                             f"(loads {loads.tolist()} N): check 'a', 'l' and the axle positions")

    @classmethod
    def describe(cls) -> str:
        """A Markdown table of every parameter: name, default, unit, meaning, source."""
        rows = ["| name | default | unit | meaning | source |", "|---|---|---|---|---|"]
        for f in dataclasses.fields(cls):
            md = f.metadata
            rows.append(f"| `{f.name}` | {_fmt(f.default)} | {md['unit']} | {md['doc']} | "
                        f"{md['source']} |")
        return "\n".join(rows)


def _fmt(value: Any) -> str:
    if isinstance(value, tuple):
        return "(" + ", ".join(f"{v:g}" for v in value) + ")"
    return f"{value:g}"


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

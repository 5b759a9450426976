"""`OperatingPoint`: the steady straight motion at which the aggregate is trimmed.

A pytree (speed, stalk density, slope), so analyses can `jit`, `vmap` and differentiate through
it. Concrete values are checked by `OperatingPoint.checked` and `replace`; the plain constructor
does not validate, because JAX rebuilds the tree with tracers, cotangents or `in_axes` markers.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import numpy as np

OPERATING_NAMES = ("speed", "stalk_density", "slope")
OPERATING_UNITS = {"speed": "m/s", "stalk_density": "-", "slope": "rad"}
OPERATING_DOCS = {"speed": "travel speed of the aggregate",
                  "stalk_density": "relative stalk density rho",
                  "slope": "cross-slope angle"}


@dataclasses.dataclass(frozen=True)
class OperatingPoint:
    """Where the aggregate is trimmed: steady straight motion along +x.

    speed: travel speed of the tractor's mass centre (m/s), > 0.
    stalk_density: relative stalk density rho (1 = nominal yield), >= 0.
    slope: cross-slope angle theta (rad), positive falling towards -y (see FieldConditions),
    within +-pi/4.
    """

    speed: Any = 1.5
    stalk_density: Any = 1.0
    slope: Any = 0.0

    @classmethod
    def checked(cls, **values: Any) -> OperatingPoint:
        """An operating point from keyword values (defaults for the others), validated."""
        return cls().replace(**values)

    def replace(self, **changes: Any) -> OperatingPoint:
        """A new operating point with `changes` applied and validated; unknown names raise."""
        unknown = sorted(set(changes) - set(OPERATING_NAMES))
        if unknown:
            raise ValueError(f"unknown operating condition(s) {unknown}; valid: {OPERATING_NAMES}")
        new = dataclasses.replace(self, **changes)
        new.validate()
        return new

    def validate(self) -> None:
        """`ValueError` naming the first bad condition (non-numeric, non-finite, out of range)."""
        arrays = {}
        for name in OPERATING_NAMES:
            value = getattr(self, name)
            if isinstance(value, jax.core.Tracer):
                return  # inside a transformation: nothing concrete to check
            try:
                arrays[name] = np.asarray(value, dtype=float)
            except (TypeError, ValueError) as err:
                raise ValueError(f"operating point '{name}' must be a number, got "
                                 f"{value!r}") from err
            if not np.all(np.isfinite(arrays[name])):
                raise ValueError(f"operating point '{name}' must be finite, got {value}")
        if not np.all(arrays["speed"] > 0):
            raise ValueError(f"operating point 'speed' must be > 0 m/s, got {arrays['speed']}")
        if not np.all(arrays["stalk_density"] >= 0):
            raise ValueError("operating point 'stalk_density' must be >= 0, got "
                             f"{arrays['stalk_density']}")
        if not np.all(np.abs(arrays["slope"]) < math.pi / 4):
            raise ValueError(f"operating point 'slope' must be within +-pi/4 rad, got "
                             f"{arrays['slope']}")


jax.tree_util.register_dataclass(OperatingPoint, data_fields=list(OPERATING_NAMES),
                                 meta_fields=[])

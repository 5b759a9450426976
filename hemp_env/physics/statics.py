"""Statics of the aggregate at rest on level ground: the vertical axle loads from masses and
geometry (the base of the tyres' load-dependent forces and of parameter validation)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp


def static_axle_loads(p: Any, xp: Any = jnp) -> jax.Array:
    """Vertical loads on the 5 axles on level ground from masses and geometry, (5, *batch) N.

    Statics of the chain from the rear: the trailer rests on its rear axle and the king pin, the
    hitch mechanism on its axle and O3, the harvester on its axle and O2, the tractor on its two
    axles (its hitch load lifts the front axle). `xp=numpy` evaluates it on the host (used by
    parameter validation, which must not compile anything). `p`: `AggregateParams`, or any
    object with its fields.
    """
    g = p.gravity
    m, a, l = (xp.moveaxis(xp.asarray(v), -1, 0) for v in (p.m, p.a, p.l))
    trailer = m[3] * g * a[3] / p.trailer_axle
    king_pin = m[3] * g - trailer
    hitch = (m[2] * g * a[2] + king_pin * l[2]) / p.hitch_axle
    o3_load = m[2] * g + king_pin - hitch
    harvester = (m[1] * g * a[1] + o3_load * l[1]) / p.harvester_axle
    o2_load = m[1] * g + o3_load - harvester
    behind_rear = l[0] - p.tractor_wheelbase  # rear axle -> hitch O2
    rear_to_centre = p.tractor_wheelbase - a[0]
    front = (m[0] * g * rear_to_centre - o2_load * behind_rear) / p.tractor_wheelbase
    rear = m[0] * g + o2_load - front
    return xp.stack([front, rear, harvester, hitch, trailer])

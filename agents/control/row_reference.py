"""What the classical controllers need to follow a curved row (HempHarvesterCurved-v2): the row's
curvature where the tractor is, from the observation's preview, and the steady turn of the
aggregate on a curvature (the feed-forward).

`RowPreview.of(params)` reads the curvature preview of a curved-row observation (None on the
straight row, where every curvature is 0). `steady_turn(p, curvature)` is the kinematic chain in
steady turning with rolling tyres (no slip: each axle moves along its body, so the turning centre
lies on every axle's line; a body hitched at radius r with its axle L behind runs the axle at
sqrt(r^2 - L^2)): the steering angle, the tractor's heading to the row's tangent at C1, the joint
angles, the yaw rate per unit speed and the header's off-tracking when C1 runs on its line (the row
shifted left by `header_offset`). All vectorised over curvatures (N,) 1/m, + left.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np

from hemp_env.envs.common.env_params import EnvParams
from hemp_env.envs.curved.params import RowEnvParams
from hemp_env.physics.params import AggregateParams


def split_params(params: Any) -> tuple[EnvParams, RowPreview | None]:
    """(EnvParams, the preview reader) of `EnvParams` (the straight row: no preview) or
    `RowEnvParams`."""
    if isinstance(params, RowEnvParams):
        return params.env, RowPreview.of(params)
    return params, None


def with_env_options(params: Any, **changes: Any) -> Any:
    """`params` (straight `EnvParams` or curved `RowEnvParams`) with `changes` to its
    `EnvParams` fields."""
    if isinstance(params, RowEnvParams):
        return params.replace(env=params.env.replace(**changes))
    return params.replace(**changes)


@dataclasses.dataclass(frozen=True)
class RowPreview:
    """Where the curvature preview sits in a curved-row observation and how far ahead it looks.

    start: index of the first preview entry; distances (n,): m ahead of the header's projection;
    c1_ahead: C1's distance ahead of the header along the row in straight motion (m).
    """

    start: int
    distances: np.ndarray
    c1_ahead: float

    @classmethod
    def of(cls, params: RowEnvParams) -> RowPreview:
        p = params.env.aggregate
        c1_ahead = float(np.asarray(p.l)[0] - np.asarray(p.a)[0] + np.asarray(p.header_behind))
        return cls(17 + int(params.env.include_x1), np.asarray(params.preview, np.float64),
                   c1_ahead)

    def curvature(self, obs: Any, ahead: float | np.ndarray) -> Any:
        """Row curvature (1/m) at `ahead` m ahead of the header, linear between the preview's
        distances and held beyond them, from observations (N, d) (numpy, or jax inside jit;
        `ahead` is numpy): (N,) for a scalar or (N,) `ahead`, (N, H) for (N, H)."""
        table = obs[:, self.start:self.start + self.distances.size]
        ahead = np.asarray(ahead, np.float64)
        d = self.distances
        clipped = np.clip(ahead, d[0], d[-1])
        k = np.clip(np.searchsorted(d, clipped, side="right") - 1, 0, d.size - 2)
        w = (clipped - d[k]) / (d[k + 1] - d[k])
        if not ahead.ndim:  # one distance for every row: columns, whatever the batch size
            return (1.0 - w) * table[:, k] + w * table[:, k + 1]
        k, w = k.reshape(ahead.shape[0], -1), w.reshape(ahead.shape[0], -1)
        rows = np.arange(obs.shape[0])[:, None]
        value = (1.0 - w) * table[rows, k] + w * table[rows, k + 1]
        return value if ahead.ndim == 2 else value[:, 0]

    def bend_weights(self) -> np.ndarray:
        """Weights w (n,) of the preview entries such that `obs[:, start:start + n] @ w` is how
        far (m, + left) the row at the header lies left of the tangent at C1's projection.

        In the tangent frame at C1 the row's offset a distance D = `c1_ahead` behind is
        int_0^D u kappa(u) du, u measured ahead of the header (kappa(D - u) weighted by the
        lever arm back to C1); Simpson's rule gives D^2 / 6 (2 kappa(D / 2) + kappa(D)), the
        kappa D^2 / 2 of a constant curvature. The header error is the straight-row linear
        model's less this bend (the MPC's `header_kappa` term, there at kappa(D / 2))."""
        n, d = self.distances.size, self.c1_ahead
        unit = np.zeros((n, self.start + n))
        unit[:, self.start:] = np.eye(n)
        return d**2 / 6.0 * (2.0 * self.curvature(unit, 0.5 * d) + self.curvature(unit, d))


def line_curvature(curvature: Any, header_offset: float, xp: Any = np) -> Any:
    """Curvature (1/m) of the tractor's line, the row shifted left by `header_offset` m."""
    curvature = xp.asarray(curvature, float)
    return curvature / xp.maximum(1.0 - curvature * header_offset, 0.05)


class SteadyTurn(NamedTuple):
    """Kinematic steady turn, each (N,): alpha (rad) front-wheel angle; heading (rad) tractor
    heading minus the tangent of C1's path; joints (N, 3) rad; yaw_rate_per_speed (1/m, yaw
    rate over C1's speed); header_error (m, + left) of the header when C1 runs on its line of a
    row whose tractor line has this curvature."""

    alpha: np.ndarray
    heading: np.ndarray
    joints: np.ndarray
    yaw_rate_per_speed: np.ndarray
    header_error: np.ndarray


def _trailing_gap(k: Any, length: float, xp: Any = np) -> Any:
    """R^2 - R_axle^2 (m^2) between the squared turn radii of a point on curvature k and of
    the axle `length` m behind it (`_trailing`, with its bound 1 - (length k)^2 >= 1e-9):
    min(length^2, (1 - 1e-9) / k^2), the curvature held at 0.5 / length or above where the
    bound cannot act, so that the gradient stays finite on a straight row."""
    if length <= 0.0:
        return xp.zeros_like(k)
    return xp.minimum(length ** 2, (1.0 - 1e-9) / xp.maximum(k, 0.5 / length) ** 2)


def _behind(k: Any, length: float, xp: Any = np) -> tuple[Any, Any]:
    """A point `length` m behind a point moving on curvature k along the body's axis, the body
    moving along that axis there: (its curvature, its angle about the turning centre)."""
    return k / xp.sqrt(1.0 + (length * k) ** 2), xp.arctan(length * k)


def _trailing(k: Any, length: float, xp: Any = np) -> tuple[Any, Any]:
    """The axle `length` m behind a hitch on curvature k, its body hitched there: (the axle's
    curvature, the angle between hitch and axle about the turning centre)."""
    k_axle = k / xp.sqrt(xp.maximum(1.0 - (length * k) ** 2, 1e-9))
    return k_axle, xp.arctan(length * k_axle)


def steady_turn(p: AggregateParams, curvature: Any, xp: Any = np) -> SteadyTurn:
    """The kinematic steady turn of the aggregate with C1 on a path of `curvature` (N,) 1/m.
    `xp`: the array module of `curvature` (numpy, or jax.numpy inside jit; `p` concrete)."""
    kappa = xp.atleast_1d(xp.asarray(curvature, float))
    side, k = xp.sign(kappa), xp.abs(kappa)
    a, l = np.asarray(p.a, np.float64), np.asarray(p.l, np.float64)
    wheelbase = float(np.asarray(p.tractor_wheelbase))
    c1_ahead_of_rear = wheelbase - a[0]
    hitch_behind_rear = (l[0] - a[0]) - c1_ahead_of_rear
    # tractor: its rear axle moves along its axis; C1 is ahead of it
    k_rear = k / xp.sqrt(xp.maximum(1.0 - (c1_ahead_of_rear * k) ** 2, 1e-9))
    heading = -side * xp.arctan(c1_ahead_of_rear * k_rear)
    alpha = side * xp.arctan(wheelbase * k_rear)
    k_hitch, to_hitch = _behind(k_rear, hitch_behind_rear, xp)
    k_behind_rear = k_hitch
    # harvester, hitch mechanism, trailer: axle behind the hitch, next hitch behind the axle
    lengths = [(float(np.asarray(p.harvester_axle)), l[1] - float(np.asarray(p.harvester_axle))),
               (float(np.asarray(p.hitch_axle)), l[2] - float(np.asarray(p.hitch_axle))),
               (float(np.asarray(p.trailer_axle)), 0.0)]
    joints, lead = [], to_hitch  # angle from the previous axle to this body's hitch
    for axle, next_hitch in lengths:
        k_axle, to_axle = _trailing(k_hitch, axle, xp)
        joints.append(side * (lead + to_axle))
        if axle == lengths[0][0]:
            k_harvester_axle = k_axle
        k_hitch, lead = _behind(k_axle, next_hitch, xp)
    # the header: header_behind behind the tractor hitch, header_offset right of the axis;
    # its offset from the row is not taken as a difference of two radii of the turn (which
    # loses centimetres in float32 on gentle bends) but from the chain's gap R^2 - R_axle^2
    # between C1's and the harvester axle's squared radii, under the same clamps
    harvester_axle = float(np.asarray(p.harvester_axle))
    gap = (_trailing_gap(k, c1_ahead_of_rear, xp) - hitch_behind_rear ** 2
           + _trailing_gap(k_behind_rear, harvester_axle, xp))
    offset = float(np.asarray(p.header_offset))
    r_c1 = 1.0 / xp.maximum(k, 1e-12)
    r_axle = 1.0 / xp.maximum(k_harvester_axle, 1e-12)
    closer = gap / (r_c1 + r_axle)  # R - R_axle
    ahead_of_axle = harvester_axle - float(np.asarray(p.header_behind))
    # left turns (side +1): inside = left = +, (R + o) - hypot(A, R_axle + o); right turns
    # mirror (header to the outside): hypot(A, R_axle - o) - (R - o)
    left = ((gap + 2.0 * offset * closer - ahead_of_axle ** 2)
            / (r_c1 + offset + xp.hypot(ahead_of_axle, r_axle + offset)))
    right = -((gap - 2.0 * offset * closer - ahead_of_axle ** 2)
              / (r_c1 - offset + xp.hypot(ahead_of_axle, r_axle - offset)))
    header_error = xp.where(k > 1e-9, xp.where(side >= 0, left, right), 0.0)
    return SteadyTurn(alpha, heading, xp.stack(joints, axis=1), kappa, header_error)

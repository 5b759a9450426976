"""The aggregate's bodies along a planned path of C1: the kinematic trailed chain (rolling tyres,
no slip), for the boundary check of the whole aggregate.

Every body is a trailer of the point ahead of it: its axle moves towards its hitch point, so its
axis points from the axle to the hitch (the tractrix). The tractor's rear axle trails C1
(d = wheelbase - a1 ahead of it), the harvester's axle trails the hitch O2, the hitch
mechanism's axle trails O3 and the trailer's axle trails the king pin O4 (`kinematics`). Each
step of the path is split into `SUBSTEPS`; per substep the follower moves to the point at its
axle distance from the new hitch position on the line to its old position (first-order tractrix
step, error O(step^2 / length)). The body angles give the configuration q = (x1, y1, beta1..4)
of `kinematics`; the bodies' outlines along it are `hemp_env.envs.field.outlines.outlines`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hemp_env.physics.params import AggregateParams

SUBSTEPS = 4
"""Substeps of the tractrix per path sample step."""


def follow(p: AggregateParams, xy: np.ndarray, heading0: float,
           start: list[list[float]] | None = None) -> tuple[np.ndarray, list[list[float]]]:
    """Configurations q (K, 6) = (x1, y1, beta1..beta4) along C1's path xy (K, 2) and the
    followers' axle positions at its end (to continue from); the chain starts from `start`
    (the axle positions a previous call returned) or straight behind C1 at heading0 (rad)."""
    a1 = float(np.asarray(p.a)[0])
    l1, l2, l3 = (float(v) for v in np.asarray(p.l))
    lengths = (float(np.asarray(p.tractor_wheelbase)) - a1, float(np.asarray(p.harvester_axle)),
               float(np.asarray(p.hitch_axle)), float(np.asarray(p.trailer_axle)))
    if lengths[0] <= 0:
        raise ValueError("the kinematic chain needs C1 ahead of the tractor's rear axle "
                         f"(wheelbase > a1), got wheelbase - a1 = {lengths[0]:.2f} m")
    hitch_back = (l1 - a1, l2, l3)  # O2 behind C1 on the tractor, O3 behind O2, O4 behind O3
    c, s = math.cos(heading0), math.sin(heading0)
    x, y = float(xy[0, 0]), float(xy[0, 1])
    # followers' axle positions, the chain straight behind C1
    offsets = (lengths[0], hitch_back[0] + lengths[1], hitch_back[0] + hitch_back[1] + lengths[2],
               hitch_back[0] + hitch_back[1] + hitch_back[2] + lengths[3])
    axles = ([[x - d * c, y - d * s] for d in offsets] if start is None else
             [list(a) for a in start])
    beta = np.empty((len(xy), 4))
    previous = xy[0]
    for k in range(len(xy)):
        for sub in range(1 if k == 0 else SUBSTEPS):
            w = (sub + 1) / SUBSTEPS if k else 1.0
            hx = previous[0] + w * (xy[k, 0] - previous[0])
            hy = previous[1] + w * (xy[k, 1] - previous[1])
            for body in range(4):
                ax, ay = axles[body]
                dx, dy = hx - ax, hy - ay
                norm = math.hypot(dx, dy)
                ux, uy = dx / norm, dy / norm
                axles[body] = [hx - lengths[body] * ux, hy - lengths[body] * uy]
                beta[k, body] = math.atan2(uy, ux)
                if body < 3:  # the next body's hitch: O2, O3, O4 behind this body's front
                    hx, hy = hx - hitch_back[body] * ux, hy - hitch_back[body] * uy
        previous = xy[k]
    beta = np.unwrap(beta, axis=0)
    return np.concatenate([np.asarray(xy, np.float64), beta], axis=1), axles


def steering_demand(q: np.ndarray, spacing: float, speed: float, wheelbase: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(steering angle (K,) rad, steering rate (K,) rad/s) the kinematic chain asks for along
    the path: tan(alpha) = wheelbase * the curvature of the rear axle's path (its heading is
    beta1), at `speed` (m/s) of C1 on a path sampled every `spacing` m."""
    beta1 = q[:, 2]
    # the rear axle's arc length step: C1's step along the tractor axis (rigid body, no slip)
    step = np.diff(q[:, :2], axis=0)
    along = step[:, 0] * np.cos(beta1[1:]) + step[:, 1] * np.sin(beta1[1:])
    curvature = np.diff(beta1) / np.maximum(along, 1e-9)
    alpha = np.arctan(wheelbase * curvature)
    alpha = np.concatenate([alpha[:1], alpha])
    rate = np.gradient(alpha, spacing) * speed
    return alpha, rate


def steady_joints(p: AggregateParams, radius: Any) -> np.ndarray:
    """Joint angles |beta1 - beta2|, |beta2 - beta3|, |beta3 - beta4| (rad), (N, 3), of the
    kinematic chain in a steady turn with C1 on a circle of `radius` (N,) m. A body hitched at
    a point P on radius r_P, whose velocity makes the angle gamma with the body ahead's axis,
    with its axle L behind P, runs its axle on sqrt(r_P^2 - L^2) at the angle asin(L / r_P) to
    P's velocity, P's velocity turned out of the turn by gamma from the axis ahead: its joint
    angle is asin(L / r_P) + gamma; the next hitch, b behind P, lies b - L behind the axle, at
    gamma' = atan((b - L) / r_axle). NaN where a radius is too small
    for a body (r_P < L)."""
    radius = np.atleast_1d(np.asarray(radius, np.float64))
    a1 = float(np.asarray(p.a)[0])
    l1, l2, l3 = (float(v) for v in np.asarray(p.l))
    d = float(np.asarray(p.tractor_wheelbase)) - a1
    with np.errstate(invalid="ignore"):
        r_axle = np.sqrt(radius ** 2 - d ** 2)
        behind = l1 - a1 - d  # O2 behind the tractor's rear axle
        out = []
        for length, back in ((float(np.asarray(p.harvester_axle)), l2),
                             (float(np.asarray(p.hitch_axle)), l3),
                             (float(np.asarray(p.trailer_axle)), 0.0)):
            r_hitch = np.hypot(r_axle, behind)
            gamma = np.arctan2(behind, r_axle)
            out.append(np.arcsin(length / r_hitch) + gamma)
            r_axle = np.sqrt(r_hitch ** 2 - length ** 2)
            behind = back - length
    return np.abs(np.stack(out, axis=1))

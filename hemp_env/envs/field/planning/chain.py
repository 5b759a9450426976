"""The aggregate's bodies along a planned path of C1: the kinematic trailed chain (rolling tyres,
no slip) and the outlines of the bodies, for the boundary check of the whole aggregate.

Every body is a trailer of the point ahead of it: its axle moves towards its hitch point, so its
axis points from the axle to the hitch (the tractrix). The tractor's rear axle trails C1
(d = wheelbase - a1 ahead of it), the harvester's axle trails the hitch O2, the hitch
mechanism's axle trails O3 and the trailer's axle trails the king pin O4 (`kinematics`). Each
step of the path is split into `SUBSTEPS`; per substep the follower moves to the point at its
axle distance from the new hitch position on the line to its old position (first-order tractrix
step, error O(step^2 / length)). The body angles give the configuration q = (x1, y1, beta1..4)
of `kinematics`; `placement` evaluates its `axle_points`, `joints` and `header_point` in numpy
for whole paths (tests/test_field.py checks it equals them).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from hemp_env.physics.params import AggregateParams

SUBSTEPS = 4
"""Substeps of the tractrix per path sample step."""


@dataclasses.dataclass(frozen=True)
class Footprint:
    """Plan-view outlines of the bodies as rectangles (m; estimates from the drawings the
    renderer uses and the machines' overall sizes).

    tractor_nose / tractor_tail: ahead of the front axle / behind the rear axle;
    tractor_half_width: MTZ-80 overall width 1.97 m / 2; harvester_tail: frame behind the
    harvester axle (from the hitch O2); harvester_half_width: track 1.6 m + tyres; header_depth:
    along the harvester axis; header_margin: beyond the working width on each side (dividers);
    hitch_half_length / hitch_half_width: the turntable axle's wheels about O4; trailer_nose /
    trailer_tail: ahead of the king pin / behind the trailer's axle; trailer_half_width: a
    2.2 m platform / 2. clearance: the distance every outline keeps from the field boundary."""

    tractor_nose: float = 0.7
    tractor_tail: float = 0.6
    tractor_half_width: float = 0.985
    harvester_tail: float = 0.6
    harvester_half_width: float = 0.95
    header_depth: float = 0.6
    header_margin: float = 0.05
    hitch_half_length: float = 0.5
    hitch_half_width: float = 1.05
    trailer_nose: float = 0.4
    trailer_tail: float = 1.0
    trailer_half_width: float = 1.1
    clearance: float = 0.3


BODIES = ("tractor", "harvester", "header", "hitch", "trailer")
"""The outlines checked, in `outlines` order."""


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


def _boxes(centre: np.ndarray, forward: np.ndarray, ahead: Any, behind: Any, left: Any,
           right: Any) -> np.ndarray:
    """Rectangle outlines (K, 8, 2): corners and edge midpoints about `centre` (K, 2)."""
    left_n = np.stack([-forward[:, 1], forward[:, 0]], axis=1)
    along = np.array([ahead, ahead, ahead, 0.5 * (ahead - behind), -behind, -behind, -behind,
                      0.5 * (ahead - behind)])
    across = np.array([left, 0.5 * (left - right), -right, -right, -right, 0.5 * (left - right),
                       left, left])
    return (centre[:, None] + along[None, :, None] * forward[:, None]
            + across[None, :, None] * left_n[:, None])


def placement(p: AggregateParams, q: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(axles (K, 5, 2), joints O2..O4 (K, 3, 2), header (K, 2), forward unit vectors
    (K, 4, 2)) of configurations q (K, 6), as `kinematics.axle_points`, `joints` and
    `header_point` place them (bodies' mass centres on their axes)."""
    q = np.asarray(q, np.float64)
    a = np.asarray(p.a, np.float64)
    l = np.asarray(p.l, np.float64)
    beta = q[:, 2:6]
    e = np.stack([np.cos(beta), np.sin(beta)], axis=-1)
    n = np.stack([-e[..., 1], e[..., 0]], axis=-1)
    o2 = q[:, :2] - (l[0] - a[0]) * e[:, 0]
    o3 = o2 - l[1] * e[:, 1]
    o4 = o3 - l[2] * e[:, 2]
    front = q[:, :2] + a[0] * e[:, 0]
    axles = np.stack([front, front - float(np.asarray(p.tractor_wheelbase)) * e[:, 0],
                      o2 - float(np.asarray(p.harvester_axle)) * e[:, 1],
                      o3 - float(np.asarray(p.hitch_axle)) * e[:, 2],
                      o4 - float(np.asarray(p.trailer_axle)) * e[:, 3]], axis=1)
    header = (o2 - float(np.asarray(p.header_behind)) * e[:, 1]
              - float(np.asarray(p.header_offset)) * n[:, 1])
    return axles, np.stack([o2, o3, o4], axis=1), header, e


def outlines(p: AggregateParams, q: np.ndarray, footprint: Footprint = Footprint()
             ) -> np.ndarray:
    """Outline points (K, 5, 8, 2) of tractor, harvester, header, hitch mechanism and trailer
    (`BODIES`) for configurations q (K, 6); 8 points per rectangle (corners, edge midpoints)."""
    f = footprint
    axles, joint, header, e = placement(p, q)
    wheelbase = float(np.asarray(p.tractor_wheelbase))
    half_header = 0.5 * float(np.asarray(p.working_width)) + f.header_margin
    harvester_ahead = 0.0
    harvester_behind = float(np.asarray(p.harvester_axle)) + f.harvester_tail
    trailer_behind = float(np.asarray(p.trailer_axle)) + f.trailer_tail
    return np.stack([
        _boxes(axles[:, 0], e[:, 0], f.tractor_nose, wheelbase + f.tractor_tail,
               f.tractor_half_width, f.tractor_half_width),
        _boxes(joint[:, 0], e[:, 1], harvester_ahead, harvester_behind,
               f.harvester_half_width, f.harvester_half_width),
        _boxes(header, e[:, 1], 0.5 * f.header_depth, 0.5 * f.header_depth, half_header,
               half_header),
        _boxes(axles[:, 3], e[:, 2], f.hitch_half_length, f.hitch_half_length,
               f.hitch_half_width, f.hitch_half_width),
        _boxes(joint[:, 2], e[:, 3], f.trailer_nose, trailer_behind, f.trailer_half_width,
               f.trailer_half_width),
    ], axis=1)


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

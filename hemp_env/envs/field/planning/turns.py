"""Forward-only headland turns with continuous curvature for the path of the tractor's mass
centre C1 (the point the rows' tractor line guides).

Limits (`TurnLimits.of`), in the quasi-steady kinematic model (rolling tyres: the rear axle runs
on a circle of radius L / tan(alpha), L the wheelbase, and C1 lies d = L - a1 ahead of it):

    kappa(alpha) = tan(alpha) / sqrt(L^2 + d^2 tan^2(alpha))          curvature of C1's path
    kappa_max = kappa(margin * alpha_max)
    dkappa/ds = (dkappa/dalpha) alpha_dot / v,  dkappa/dalpha >= 1/L (its value at alpha = 0)
    sigma_max = margin * alpha_dot_max / (L v)                        largest curvature rate

so a path with |kappa| <= kappa_max and |dkappa/ds| <= sigma_max asks for at most
margin * alpha_max of steering and margin * alpha_dot_max of steering rate at speed v (the
margin leaves the rest for the controller's corrections). The trailed chain bounds the curvature
too: in a steady turn of C1's radius R each towed body's joint angle grows as R shrinks
(`chain.steady_joints`); kappa_max is also kept below the curvature at which the largest reaches
margin * the jackknife angle (for the default aggregate this decides: the harvester's joint
reaches 32 deg, 80 % of 40, on a 7.0 m circle of C1, while the steering allows 5.4 m at 80 % of
its lock).

A CC turn (Fraichard and Scheuer, "From Reeds and Shepp's to continuous-curvature paths", IEEE
T-RO 20(6), 2004) of deflection delta: a clothoid from 0 to kappa_max, an arc, a clothoid back
to 0; for delta < kappa_max^2 / sigma_max two clothoids meeting at sqrt(delta sigma_max).
`csc_turns` joins two zero-curvature poses by CC turn - straight - CC turn (the Dubins CSC
families LSL, LSR, RSL, RSR with CC turns, the turns up to a full loop each): between far-apart
passes the two quarter turns of a corner turn with a straight along the headland, between close
ones the bulb turn (away from the next pass, then round by more than 180 degrees), loops where
the pass ends are slanted. Every solution comes back, shortest first: the planner keeps the first
whose swept path stays inside the field (Fields2Cover's `DubinsCurvesCC` likewise wraps the
CC-Dubins steering functions of that paper).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np
from scipy.optimize import brentq, least_squares
from scipy.special import fresnel

from hemp_env.envs.field.planning.chain import steady_joints
from hemp_env.envs.field.planning.curves import Clothoid, Pose

STEERING_MARGIN = 0.8
"""Fraction of the largest steering angle and of the steering rate limit a planned turn may ask
for (estimate: leaves 20 % of each to the controller)."""
GRID = 720
"""Samples of the first turn's deflection over a full circle when solving for CSC turns."""


@dataclasses.dataclass(frozen=True)
class TurnLimits:
    """Bounds of a planned path of C1: kappa_max (1/m), sigma_max (1/m^2, |dkappa/ds|);
    speed (m/s) the turn is driven at; wheelbase (m) and c1_ahead d (m, C1 ahead of the rear
    axle) for the steering angle a curvature asks for."""

    kappa_max: float
    sigma_max: float
    speed: float
    wheelbase: float
    c1_ahead: float

    @classmethod
    def of(cls, p: Any, steering_rate_limit: float, speed: float,
           margin: float = STEERING_MARGIN, jackknife_angle: float | None = None
           ) -> TurnLimits:
        """The limits of aggregate `p` (AggregateParams) with steering rate limit (rad/s) at
        `speed` (m/s), using `margin` of the steering range and rate and, if given, of the
        jackknife angle (rad) in a steady turn (module docstring)."""
        if not (0 < margin <= 1):
            raise ValueError(f"steering margin must be in (0, 1], got {margin}")
        if not (speed > 0 and steering_rate_limit > 0):
            raise ValueError(f"turn speed and steering rate limit must be > 0, got {speed} m/s "
                             f"and {steering_rate_limit} rad/s")
        wheelbase = float(np.asarray(p.tractor_wheelbase))
        c1_ahead = wheelbase - float(np.asarray(p.a)[0])
        alpha = margin * float(np.asarray(p.max_steering_angle))
        kappa = float(curvature_of_steering(alpha, wheelbase, c1_ahead))
        if jackknife_angle is not None:
            def excess(k: float) -> float:
                joints = steady_joints(p, 1.0 / k)
                return (float(np.max(joints)) if np.all(np.isfinite(joints)) else math.pi) \
                    - margin * jackknife_angle
            if excess(kappa) > 0:
                kappa = brentq(excess, 1e-4, kappa, xtol=1e-10)
        return cls(kappa,
                   margin * steering_rate_limit / (wheelbase * speed), speed, wheelbase,
                   c1_ahead)

    @property
    def radius(self) -> float:
        """Smallest turning radius of C1's path (m)."""
        return 1.0 / self.kappa_max


def curvature_of_steering(alpha: Any, wheelbase: float, c1_ahead: float) -> Any:
    """Steady curvature (1/m) of C1's path at steering angle alpha (rad)."""
    tan = np.tan(alpha)
    return tan / np.sqrt(wheelbase ** 2 + (c1_ahead * tan) ** 2)


def cc_turn(sign: int, delta: float, limits: TurnLimits) -> list[Clothoid]:
    """The CC turn of deflection delta >= 0 (rad) to the left (sign +1) or right (-1)."""
    kappa, sigma = limits.kappa_max, limits.sigma_max
    if delta <= 1e-12:
        return []
    if delta >= kappa * kappa / sigma:
        ramp = kappa / sigma
        arc = (delta - kappa * kappa / sigma) / kappa
        pieces = [Clothoid(ramp, 0.0, sign * kappa), Clothoid(arc, sign * kappa, sign * kappa),
                  Clothoid(ramp, sign * kappa, 0.0)]
        return [p for p in pieces if p.length > 1e-12]
    peak = math.sqrt(delta * sigma)
    ramp = peak / sigma
    return [Clothoid(ramp, 0.0, sign * peak), Clothoid(ramp, sign * peak, 0.0)]


def _turn_ends(sign: int, delta: np.ndarray, limits: TurnLimits
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(dx, dy, length) of CC turns of deflections `delta` (N,) from the origin heading 0, in
    closed form: the rising clothoid ends at (X, Y) = sqrt(pi / sigma) (C(z), S(z)) (Fresnel
    integrals, z = ramp sqrt(sigma / pi)) turned by phi = sigma ramp^2 / 2, the arc of angle
    beta adds R(phi) (sin beta, 1 - cos beta) / kappa, and the falling clothoid (the rising one
    run backwards) adds R(2 phi + beta) (X, -Y); `curves.displacement` integrates the same."""
    kappa, sigma = limits.kappa_max, limits.sigma_max
    delta = np.maximum(np.asarray(delta, np.float64), 0.0)
    peak = np.minimum(kappa, np.sqrt(delta * sigma))
    ramp = peak / sigma
    phi = 0.5 * sigma * ramp * ramp
    beta = np.maximum(delta - 2.0 * phi, 0.0)
    scale = math.sqrt(math.pi / sigma)
    fs, fc = fresnel(ramp / scale)
    x_up, y_up = scale * fc, scale * fs
    radius = np.where(peak > 0, 1.0 / np.where(peak > 0, peak, 1.0), 0.0)
    ax, ay = radius * np.sin(beta), radius * (1.0 - np.cos(beta))
    c1, s1 = np.cos(phi), np.sin(phi)
    c2, s2 = np.cos(2 * phi + beta), np.sin(2 * phi + beta)
    dx = x_up + c1 * ax - s1 * ay + c2 * x_up + s2 * y_up
    dy = y_up + s1 * ax + c1 * ay + s2 * x_up - c2 * y_up
    return dx, sign * dy, 2 * ramp + beta * radius


class Turn(NamedTuple):
    """A turn: family (e.g. "RSL", "LRL"), the deflections of its CC turns (rad), the
    straight (m), the pieces and the total length (m)."""

    family: str
    deltas: tuple[float, ...]
    straight: float
    pieces: list[Clothoid]
    length: float


def csc_turns(start: Pose, goal: Pose, limits: TurnLimits) -> list[Turn]:
    """Every CC turn - straight - CC turn path from `start` to `goal` (both of zero curvature),
    shortest first (empty only if none exists, which for equal turn circles cannot happen)."""
    delta1 = np.linspace(0.0, 2 * np.pi, GRID + 1)[:-1]
    p0 = np.array([start.x, start.y])
    pg = np.array([goal.x, goal.y])
    found: list[Turn] = []
    for s1 in (1, -1):
        for s2 in (1, -1):

            def residual(d1: Any, s1: int = s1, s2: int = s2) -> tuple[Any, Any, Any]:
                d1 = np.atleast_1d(np.asarray(d1, np.float64))
                a, b, la = _turn_ends(s1, d1, limits)
                theta1 = start.heading + s1 * d1
                d2 = np.mod(s2 * (goal.heading - theta1), 2 * np.pi)
                c, d, lb = _turn_ends(s2, d2, limits)
                cos0, sin0 = math.cos(start.heading), math.sin(start.heading)
                px = p0[0] + cos0 * a - sin0 * b
                py = p0[1] + sin0 * a + cos0 * b
                cos1, sin1 = np.cos(theta1), np.sin(theta1)
                rx = pg[0] - px - (cos1 * c - sin1 * d)
                ry = pg[1] - py - (sin1 * c + cos1 * d)
                return cos1 * ry - sin1 * rx, cos1 * rx + sin1 * ry, np.stack([d2, la + lb])

            f, straight, extra = residual(delta1)
            d2 = extra[0]
            roots = []
            for k in range(GRID):
                j = (k + 1) % GRID
                if abs(d2[j] - d2[k]) > np.pi:   # the second deflection wraps: no root here
                    continue
                if abs(f[k]) < 1e-10:
                    roots.append(float(delta1[k]))
                elif f[k] * f[j] < 0:
                    upper = delta1[j] if j else 2 * np.pi
                    roots.append(brentq(lambda v: float(residual(v)[0][0]), delta1[k], upper,
                                        xtol=1e-13))
            for root in roots:
                f_root, length, (d2_root, turns_length) = (np.asarray(v)[..., 0] if np.ndim(v)
                                                           else v for v in residual(root))
                length = float(length)
                if length < -1e-7 or abs(float(f_root)) > 1e-6:
                    continue
                length = max(length, 0.0)
                d2_root = float(d2_root)
                pieces = (cc_turn(s1, root, limits)
                          + ([Clothoid(length, 0.0, 0.0)] if length > 1e-9 else [])
                          + cc_turn(s2, d2_root, limits))
                family = ("L" if s1 > 0 else "R") + "S" + ("L" if s2 > 0 else "R")
                found.append(Turn(family, (root, d2_root), length, pieces,
                                  float(turns_length) + length))
    found.sort(key=lambda t: t.length)
    return _distinct(found)


def ccc_turns(start: Pose, goal: Pose, limits: TurnLimits) -> list[Turn]:
    """Every CC turn - CC turn - CC turn path (LRL, RLR: the omega turn, away from the next
    pass, round it and back) from `start` to `goal`, shortest first; found by least squares on
    the first two deflections from the best 4 points of a 24 x 24 grid."""
    grid = np.linspace(0.0, 2 * np.pi, 25)[:-1]
    found: list[Turn] = []
    p0 = np.array([start.x, start.y])
    pg = np.array([goal.x, goal.y])
    for s in (1, -1):

        def parts(d1: Any, d2: Any, s: int = s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            d1, d2 = np.broadcast_arrays(np.asarray(d1, np.float64), np.asarray(d2, np.float64))
            d3 = np.mod(s * (goal.heading - start.heading) - d1 + d2, 2 * np.pi)
            x = np.full(d1.shape, p0[0])
            y = np.full(d1.shape, p0[1])
            heading = np.full(d1.shape, start.heading)
            length = np.zeros(d1.shape)
            for sign, delta in ((s, d1), (-s, d2), (s, d3)):
                a, b, ell = _turn_ends(sign, delta, limits)
                x = x + np.cos(heading) * a - np.sin(heading) * b
                y = y + np.sin(heading) * a + np.cos(heading) * b
                heading = heading + sign * delta
                length = length + ell
            return np.stack([x - pg[0], y - pg[1]]), d3, length

        d1, d2 = np.meshgrid(grid, grid, indexing="ij")
        miss, _, _ = parts(d1, d2)
        norm = np.hypot(*miss).ravel()
        for k in np.argsort(norm)[:4]:
            guess = (float(d1.ravel()[k]), float(d2.ravel()[k]))
            fit = least_squares(lambda v, parts=parts: parts(v[0], v[1])[0], guess,
                                bounds=([0.0, 0.0], [2 * np.pi, 2 * np.pi]), xtol=1e-14,
                                ftol=1e-14, gtol=1e-14)
            miss_fit, d3, length = parts(fit.x[0], fit.x[1])
            if np.hypot(*miss_fit) > 1e-7:
                continue
            a, b, c = float(fit.x[0]), float(fit.x[1]), float(d3)
            pieces = cc_turn(s, a, limits) + cc_turn(-s, b, limits) + cc_turn(s, c, limits)
            family = "LRL" if s > 0 else "RLR"
            found.append(Turn(family, (a, b, c), 0.0, pieces, float(length)))
    found.sort(key=lambda t: t.length)
    return _distinct(found)


def turns_between(start: Pose, goal: Pose, limits: TurnLimits) -> list[Turn]:
    """Every CSC turn from `start` to `goal` and, where they lie closer than 6 turning radii
    (CCC paths are shorter only within 4 radii for Dubins' circles; the clothoids widen the
    CC circles), every CCC turn, shortest first."""
    close = math.hypot(goal.x - start.x, goal.y - start.y) < 6.0 * limits.radius
    ccc = ccc_turns(start, goal, limits) if close else []
    return sorted(csc_turns(start, goal, limits) + ccc, key=lambda t: t.length)


def _distinct(turns: list[Turn]) -> list[Turn]:
    """Drop repeats of one solution found from two grid intervals."""
    out: list[Turn] = []
    for t in turns:
        if not any(t.family == o.family and abs(t.length - o.length) < 1e-6 for o in out):
            out.append(t)
    return out

"""Curves of linearly varying curvature (clothoids, arcs and straights as special cases) and
paths made of them, in the field frame (metres, radians, + left / counter-clockwise).

A `Clothoid` piece starts at a pose (x, y, heading) and has curvature kappa0 -> kappa1 linear
over its length: heading(u) = heading0 + kappa0 u + (kappa1 - kappa0) u^2 / (2 length);
positions are the integral of (cos, sin) of it, evaluated by Gauss-Legendre quadrature (32
nodes per evaluated stretch: the heading is a quadratic in u, so the error stays below 1e-12 m
for the turns here, whose pieces turn by at most 2 pi).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(32)


class Pose(NamedTuple):
    """A point of a path: x, y (m), heading (rad), curvature (1/m)."""

    x: float
    y: float
    heading: float
    curvature: float = 0.0


class Clothoid(NamedTuple):
    """A piece of linearly varying curvature: length (m), kappa0 -> kappa1 (1/m)."""

    length: float
    kappa0: float
    kappa1: float


def displacement(heading0: Any, kappa0: Any, kappa1: Any, length: Any,
                 upto: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(dx, dy, heading) after `upto` m (default the whole length) of the clothoid pieces
    (heading0 rad, kappa0, kappa1 1/m, length m; arrays broadcast together)."""
    upto = length if upto is None else upto
    heading0, kappa0, kappa1, length, upto = np.broadcast_arrays(
        *(np.asarray(v, np.float64) for v in (heading0, kappa0, kappa1, length, upto)))
    rate = np.where(length > 0, (kappa1 - kappa0) / np.where(length > 0, length, 1.0), 0.0)
    u = 0.5 * upto[..., None] * (1.0 + _NODES)
    theta = heading0[..., None] + kappa0[..., None] * u + 0.5 * rate[..., None] * u * u
    half = 0.5 * upto
    dx = half * np.sum(_WEIGHTS * np.cos(theta), axis=-1)
    dy = half * np.sum(_WEIGHTS * np.sin(theta), axis=-1)
    heading = heading0 + kappa0 * upto + 0.5 * rate * upto * upto
    return dx, dy, heading


def end_pose(start: Pose, pieces: list[Clothoid]) -> Pose:
    """The pose at the end of clothoid `pieces` laid one after the other from `start`."""
    x, y, heading = start.x, start.y, start.heading
    curvature = start.curvature
    for piece in pieces:
        dx, dy, heading = displacement(heading, piece.kappa0, piece.kappa1, piece.length)
        x, y, heading, curvature = x + float(dx), y + float(dy), float(heading), piece.kappa1
    return Pose(x, y, heading, curvature)


def sample_pieces(start: Pose, pieces: list[Clothoid], u: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (n, 2), headings (n,) and curvatures (n,) at arc lengths `u` (n,) m from
    `start` along clothoid `pieces` (u clipped to the pieces' total length)."""
    u = np.asarray(u, np.float64)
    xy = np.empty((u.size, 2))
    heading = np.empty(u.size)
    kappa = np.empty(u.size)
    pose, begin = start, 0.0
    total = sum(p.length for p in pieces)
    u = np.clip(u, 0.0, total)
    for k, piece in enumerate(pieces):
        last = k == len(pieces) - 1
        mask = (u >= begin) & ((u <= begin + piece.length) if last else
                               (u < begin + piece.length))
        local = u[mask] - begin
        dx, dy, th = displacement(pose.heading, piece.kappa0, piece.kappa1, piece.length,
                                  local)
        xy[mask] = np.stack([pose.x + dx, pose.y + dy], axis=-1)
        heading[mask] = th
        kappa[mask] = piece.kappa0 + (piece.kappa1 - piece.kappa0) * local / max(
            piece.length, 1e-300)
        pose = end_pose(pose, [piece])
        begin += piece.length
    return xy, heading, kappa


def transition(kappa0: float, kappa1: float, sharpness: float) -> list[Clothoid]:
    """The clothoid from kappa0 to kappa1 at curvature rate `sharpness` (1/m^2), or no piece."""
    if abs(kappa1 - kappa0) < 1e-12:
        return []
    return [Clothoid(abs(kappa1 - kappa0) / sharpness, kappa0, kappa1)]

"""Plane polygons in local metres (numpy, host side): validation, inward offset, point tests.

A polygon is an (M, 2) array of vertices, not closed (the last vertex is not repeated), stored
counter-clockwise (interior on the left of every edge, positive signed area). `as_polygon`
accepts either winding and reverses a clockwise ring. Edge i runs from vertex i to i + 1 (mod M).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hemp_env.envs.curved.geometry import drop_repeated

DUPLICATE_TOLERANCE = 1e-3
"""Distance (m) below which a vertex repeats the previous one and is dropped."""
ARC_STEP = np.radians(5.0)
"""Largest angle (rad) between the vertices of a rounded corner of `inset`."""


def signed_area(poly: np.ndarray) -> float:
    """Shoelace area (m^2): > 0 for a counter-clockwise ring."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _fmt(point: Any) -> str:
    return f"({point[0]:.2f}, {point[1]:.2f})"


def as_polygon(points: Any, what: str = "field boundary") -> np.ndarray:
    """The validated counter-clockwise polygon (M, 2) of `points` (K, 2) metres, either winding,
    closed or not. `ValueError` (one line naming `what` and where) for a wrong shape, a non-finite
    vertex, fewer than 3 distinct vertices, zero area or crossing edges."""
    pts, _ = drop_repeated(points, DUPLICATE_TOLERANCE, what, f"{what} vertex")
    if len(pts) > 1 and np.linalg.norm(pts[-1] - pts[0]) < DUPLICATE_TOLERANCE:
        pts = pts[:-1]  # a closed ring
    if len(pts) < 3:
        raise ValueError(f"{what} needs at least 3 distinct vertices, got {len(pts)}")
    crossing = first_crossing(pts)
    if crossing is not None:
        i, j, point = crossing
        raise ValueError(f"{what} is self-intersecting: edge {i} {_fmt(pts[i])}-"
                         f"{_fmt(pts[(i + 1) % len(pts)])} crosses edge {j} {_fmt(pts[j])}-"
                         f"{_fmt(pts[(j + 1) % len(pts)])} at {_fmt(point)}")
    area = signed_area(pts)
    if abs(area) < 1e-6:
        raise ValueError(f"{what} has zero area (its {len(pts)} vertices are collinear)")
    if area < 0:
        pts = pts[::-1].copy()
    return pts


def _segment_intersections(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairwise intersection of segments a (N, 2) and b (M, 2): (hit (N, M) bool, t (N, M)
    along a, u (N, M) along b). Parallel segments count as hitting when they overlap."""
    da, db = (a1 - a0)[:, None], (b1 - b0)[None]
    diff = b0[None] - a0[:, None]
    denom = da[..., 0] * db[..., 1] - da[..., 1] * db[..., 0]
    cross_diff_db = diff[..., 0] * db[..., 1] - diff[..., 1] * db[..., 0]
    cross_diff_da = diff[..., 0] * da[..., 1] - diff[..., 1] * da[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross_diff_db / denom
        u = cross_diff_da / denom
    scale = np.abs(da[..., 0] * da[..., 0] + da[..., 1] * da[..., 1]) ** 0.5 * np.abs(
        db[..., 0] * db[..., 0] + db[..., 1] * db[..., 1]) ** 0.5
    parallel = np.abs(denom) <= 1e-12 * np.maximum(scale, 1e-300)
    hit = ~parallel & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    # collinear overlap: parallel, on one line, projections overlapping
    collinear = parallel & (np.abs(cross_diff_da) <= 1e-9 * np.maximum(scale, 1e-300))
    if np.any(collinear):
        length2 = np.sum(da * da, axis=-1)
        s0 = np.sum(diff * da, axis=-1) / length2
        s1 = np.sum((diff + db) * da, axis=-1) / length2
        overlap = (np.maximum(s0, s1) >= 0) & (np.minimum(s0, s1) <= 1)
        hit |= collinear & overlap
        t = np.where(collinear, np.clip(np.minimum(s0, s1), 0.0, 1.0), t)
    return hit, t, u


def first_crossing(poly: np.ndarray) -> tuple[int, int, np.ndarray] | None:
    """The first pair of non-adjacent edges (i < j) of a ring that meet, and where; None if
    the ring is simple."""
    m = len(poly)
    a0, a1 = poly, np.roll(poly, -1, axis=0)
    hit, t, _ = _segment_intersections(a0, a1, a0, a1)
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    adjacent = (j - i) % m <= 1
    adjacent |= (i - j) % m <= 1
    hit &= ~adjacent & (i < j)
    found = np.argwhere(hit)
    if not found.size:
        return None
    i0, j0 = (int(v) for v in found[0])
    point = a0[i0] + t[i0, j0] * (a1[i0] - a0[i0])
    return i0, j0, point


def inset(poly: np.ndarray, distance: float, what: str = "field boundary") -> np.ndarray:
    """The boundary moved `distance` m inwards (counter-clockwise polygon (M, 2) in and out):
    every edge shifted along its inner normal; convex corners mitred (the shifted edges meet),
    reflex (concave) corners rounded by an arc of radius `distance` about the vertex, as the
    set of points `distance` inside the boundary has them. `ValueError` where an edge collapses
    (a field too small or too narrow for the offset) or the result crosses itself."""
    if distance <= 0:
        return poly.copy()
    m = len(poly)
    tangent = np.roll(poly, -1, axis=0) - poly
    lengths = np.linalg.norm(tangent, axis=1)
    tangent = tangent / lengths[:, None]
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)  # inner (left) normals
    out: list[np.ndarray] = []
    first_of_edge = np.zeros(m, dtype=int)   # index in `out` of edge i's start point
    last_of_edge = np.zeros(m, dtype=int)    # index in `out` of edge i's end point
    for i in range(m):
        ta, tb, na, nb = tangent[i - 1], tangent[i], normal[i - 1], normal[i]
        turn = ta[0] * tb[1] - ta[1] * tb[0]
        if turn >= -1e-9:  # convex (or straight): mitre
            point = poly[i] + distance * (na + nb) / (1.0 + float(na @ nb))
            last_of_edge[i - 1] = len(out)
            first_of_edge[i] = len(out)
            out.append(point)
        else:  # reflex: arc about the vertex from na to nb, turning clockwise
            start, end = np.arctan2(na[1], na[0]), np.arctan2(nb[1], nb[0])
            sweep = (start - end) % (2 * np.pi)
            count = max(int(np.ceil(sweep / ARC_STEP)), 1)
            angles = start - sweep * np.arange(count + 1) / count
            last_of_edge[i - 1] = len(out)
            out.extend(poly[i] + distance * np.stack([np.cos(angles), np.sin(angles)], axis=1))
            first_of_edge[i] = len(out) - 1
    result = np.asarray(out)
    for i in range(m):
        edge = result[last_of_edge[i]] - result[first_of_edge[i]]
        if float(edge @ tangent[i]) <= 0:
            raise ValueError(f"{what} offset {distance:.2f} m inwards collapses its edge {i} "
                             f"{_fmt(poly[i])}-{_fmt(poly[(i + 1) % m])} "
                             f"({lengths[i]:.1f} m long): the field is too small or too "
                             f"narrow there for the offset")
    crossing = first_crossing(result)
    if crossing is not None:
        raise ValueError(f"{what} offset {distance:.2f} m inwards crosses itself at "
                         f"{_fmt(crossing[2])}: the field is too narrow there for the offset")
    if signed_area(result) <= 0:
        raise ValueError(f"{what} offset {distance:.2f} m inwards leaves no area")
    return result


def contains(poly: np.ndarray, points: Any) -> np.ndarray:
    """Whether each point (N, 2) lies inside the polygon (even-odd rule): (N,) bool."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    a, b = poly, np.roll(poly, -1, axis=0)
    inside = np.zeros(len(pts), dtype=bool)
    for start in range(0, len(pts), 4096):
        p = pts[start:start + 4096, None]
        straddle = (a[None, :, 1] > p[..., 1]) != (b[None, :, 1] > p[..., 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[None, :, 0] + (p[..., 1] - a[None, :, 1]) * (
                b[None, :, 0] - a[None, :, 0]) / (b[None, :, 1] - a[None, :, 1])
        inside[start:start + 4096] = np.sum(straddle & (p[..., 0] < x_cross), axis=1) % 2 == 1
    return inside


def signed_distance(poly: np.ndarray, points: Any) -> np.ndarray:
    """Distance (m) of each point (N, 2) to the polygon's boundary, positive inside: (N,)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    a, b = poly, np.roll(poly, -1, axis=0)
    seg = b - a
    length2 = np.sum(seg * seg, axis=1)
    nearest = np.empty(len(pts))
    for start in range(0, len(pts), 4096):
        p = pts[start:start + 4096, None]
        t = np.clip(np.sum((p - a[None]) * seg[None], axis=-1) / length2[None], 0.0, 1.0)
        foot = a[None] + t[..., None] * seg[None]
        nearest[start:start + 4096] = np.min(np.linalg.norm(p - foot, axis=-1), axis=1)
    return np.where(contains(poly, pts), nearest, -nearest)


def inside_intervals(poly: np.ndarray, xy: np.ndarray) -> list[tuple[float, float]]:
    """Where a polyline (K, 2) runs inside the polygon, as (start, end) sample coordinates
    (fractional indices into the polyline, the crossings refined on the polygon's edges)."""
    inside = contains(poly, xy)
    intervals = []
    k = 0
    count = len(xy)
    while k < count:
        if not inside[k]:
            k += 1
            continue
        start = k
        while k < count and inside[k]:
            k += 1
        end = k - 1
        begin = float(start) if start == 0 else start - 1 + _crossing(poly, xy[start - 1],
                                                                     xy[start])
        finish = float(end) if end == count - 1 else end + _crossing(poly, xy[end], xy[end + 1])
        intervals.append((begin, finish))
    return intervals


def _crossing(poly: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> float:
    """Fraction along p0 -> p1 of its first crossing of the polygon's boundary."""
    hit, t, _ = _segment_intersections(p0[None], p1[None], poly, np.roll(poly, -1, axis=0))
    return float(np.min(t[hit])) if np.any(hit) else 0.5

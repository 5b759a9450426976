"""The pass pattern of an aggregate whose header is offset to the right: strips parallel to the
first pass, worked round the land from its edges inwards, always clockwise.

The header cuts the strip right of the harvester's axis, so the uncut crop must be on the right
and the tractor, the harvester's left wheels and the trailer on cut ground on the left. Strip j
lies j working widths right of the first pass (its header line, the centre of the cut strip, is
the first pass's line offset by j B to the right), so strip j's left cut edge meets the right
edge of strip j - 1. Working the strips back and forth, as a centre-mounted implement does, would
put the uncut crop on the tractor's side on every other pass. Instead the passes go round the
land clockwise (the land on the right): strip 0 along the first pass, strip n - 1 back along the
far edge, then 1, n - 2, 2, ... (casting: Fields2Cover's `SpiralOrder` visits swaths in this
order), each pass with the crop on its right and cut ground (the previous strips, the side
headland) on its left; the turns between them are all to the right, from wide corner turns at
first to omega turns between the last two, adjacent strips.

The tractor's reference line (the path of C1) is the header line shifted left by the header
offset (in straight motion the harvester's axis runs on the tractor's). A pass works from where
the header enters the working area to where it leaves it: the first and last crossing of the
working area's edge by the strip's two edges and its centre.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from hemp_env.envs.curved import geometry
from hemp_env.envs.field.planning.polygon import inside_intervals

SLIVER = 0.02
"""Fraction of the working width below which a strip's overlap with the working area is left
uncut (no pass for a sliver narrower than 2 % of B)."""

EDGE_INSET = 1e-3
"""The strip's edges are tested 1 mm inside it (m): an edge on the working area's boundary."""
MERGE_GAP = 1.0
"""Gaps (m) shorter than this along a pass are closed (numerical, not a notch)."""


@dataclasses.dataclass(frozen=True)
class Pass:
    """One pass: order (0, 1, ... as worked); strip j (0 = the first pass's, counted to its
    right); direction +1 along the first pass, -1 against it; header: the header line (a `Row`,
    the strip's centre, in the direction of travel, extended beyond the field); tractor: C1's
    reference line (a `Row`, header shifted left by header_offset, direction of travel);
    work: (start, end) arc lengths on `header` where the header enters and leaves the working
    area (m); strip: the cut strip's polygon (P, 2), the header's edges between start and end."""

    order: int
    strip: int
    direction: int
    header: geometry.Row
    tractor: geometry.Row
    work: tuple[float, float]
    strip_polygon: np.ndarray

    @property
    def length(self) -> float:
        """Worked length of the header line (m)."""
        return self.work[1] - self.work[0]


def first_line(reference: Any, reach: float, spacing: float = geometry.SPACING) -> geometry.Row:
    """The first pass's header line: an AB line (2, 2) or a recorded curve (K >= 3, 2) metres,
    continued straight along its end tangents by `reach` m at both ends (so that it spans the
    field), sampled every `spacing` m."""
    pts, _ = geometry.drop_repeated(reference)
    if len(pts) < 2:
        raise ValueError(f"the first pass needs 2 distinct points (an AB line) or a recorded "
                         f"curve, got {len(pts)}")
    if len(pts) == 2:
        direction = (pts[1] - pts[0]) / np.linalg.norm(pts[1] - pts[0])
        start = pts[0] - reach * direction
        length = float(np.linalg.norm(pts[1] - pts[0])) + 2 * reach
        line = geometry.straight(length, spacing)
        angle = float(np.arctan2(direction[1], direction[0]))
        return _placed(line, start, angle)
    curve = geometry.from_waypoints(pts, spacing)
    head = np.asarray(curve.heading)
    t0 = np.array([np.cos(head[0]), np.sin(head[0])])
    t1 = np.array([np.cos(head[-1]), np.sin(head[-1])])
    ext = np.arange(1, int(reach / spacing) + 1)[:, None] * spacing
    xy = np.asarray(curve.xy)
    return geometry.from_waypoints(np.concatenate([xy[0] - ext[::-1] * t0, xy,
                                               xy[-1] + ext * t1]), spacing)


def _placed(line: geometry.Row, start: np.ndarray, angle: float) -> geometry.Row:
    c, s = np.cos(angle), np.sin(angle)
    xy = np.asarray(line.xy) @ np.array([[c, s], [-s, c]]) + start
    return geometry.Row(np.asarray(line.s), xy, np.asarray(line.heading) + angle,
                    np.asarray(line.curvature))


def normals(line: geometry.Row) -> np.ndarray:
    """Left unit normals (K, 2) of a row."""
    heading = np.asarray(line.heading)
    return np.stack([-np.sin(heading), np.cos(heading)], axis=1)


def offset(line: geometry.Row, distance: float, spacing: float = geometry.SPACING) -> geometry.Row:
    """The row shifted `distance` m to its left (negative: right), resampled by arc length.
    `ValueError` where the shift passes a centre of curvature (|distance kappa| >= 1)."""
    kappa = np.asarray(line.curvature)
    if np.any(distance * kappa >= 1.0):
        k = int(np.argmax(distance * kappa))
        side = "left" if distance > 0 else "right"
        raise ValueError(f"a pass {abs(distance):.2f} m to the {side} of the first pass folds "
                         f"over at its arc length {float(np.asarray(line.s)[k]):.1f} m "
                         f"(radius {1 / abs(kappa[k]):.2f} m)")
    xy = np.asarray(line.xy) + distance * normals(line)
    if np.all(np.abs(kappa) < 1e-12):
        return geometry.Row(np.asarray(line.s), xy, np.asarray(line.heading), kappa)
    return geometry.from_waypoints(xy, spacing)


def reversed_row(line: geometry.Row) -> geometry.Row:
    """The row traversed the other way."""
    s = np.asarray(line.s)
    return geometry.Row(s[-1] - s[::-1], np.asarray(line.xy)[::-1],
                    np.asarray(line.heading)[::-1] + np.pi, -np.asarray(line.curvature)[::-1])


def lateral_extent(line: geometry.Row, points: np.ndarray) -> tuple[float, float]:
    """(min, max) signed distance (m, + right) of `points` (N, 2) from the row (nearest
    sample, refined on the tangent there)."""
    xy = np.asarray(line.xy)
    normal = normals(line)
    d2 = np.sum((points[:, None] - xy[None]) ** 2, axis=-1)
    k = np.argmin(d2, axis=1)
    right = -np.sum((points - xy[k]) * normal[k], axis=1)
    return float(np.min(right)), float(np.max(right))


def strip_order(count: int) -> list[tuple[int, int]]:
    """(strip, direction) of the passes of a land of `count` strips, in working order:
    0 (+1), count - 1 (-1), 1 (+1), count - 2 (-1), ..."""
    low, high = 0, count - 1
    out = []
    while low <= high:
        out.append((low, 1))
        if high != low:
            out.append((high, -1))
        low, high = low + 1, high - 1
    return out


def make_passes(working_area: np.ndarray, first: geometry.Row, working_width: float,
                header_offset: float, spacing: float = geometry.SPACING) -> list[Pass]:
    """The passes covering `working_area` (counter-clockwise polygon, m) with strips of
    `working_width` (m) right of the `first` pass's header line, in working order (module
    docstring). `ValueError` if the working area reaches left of the first strip or is split
    along a pass (a concave notch the pattern cannot go round)."""
    low, high = lateral_extent(first, working_area)
    w = working_width
    if low < -0.5 * w - SLIVER * w:
        raise ValueError(f"the working area reaches {-low - 0.5 * w:.2f} m left of the first "
                         f"pass's strip: the header works to the right, so put the first pass "
                         f"(AB line) along the working area's left edge")
    count = max(int(np.ceil(high / w + 0.5 - SLIVER)), 0)
    if count < 1 or high - low < SLIVER * w:
        raise ValueError(f"the working area is {high - low:.2f} m across: too narrow for one "
                         f"pass of {w:.2f} m")
    passes = []
    for order, (strip, direction) in enumerate(strip_order(count)):
        header = offset(first, -strip * w, spacing)
        if direction < 0:
            header = reversed_row(header)
        tractor = offset(header, header_offset, spacing)
        normal = normals(header)
        xy = np.asarray(header.xy)
        spans = []
        for side in (0.5 * w - EDGE_INSET, 0.0, EDGE_INSET - 0.5 * w):
            intervals = _merged(inside_intervals(working_area, xy + side * normal), spacing)
            if len(intervals) > 1:
                gap = xy[int(round(intervals[0][1]))] + side * normal[0]
                raise ValueError(f"pass {order} (strip {strip}) leaves the working area and "
                                 f"enters it again after ({gap[0]:.1f}, {gap[1]:.1f}): a "
                                 f"concave notch splits the land; the pattern does not go "
                                 f"round it")
            spans.extend(intervals)
        if not spans:
            continue
        start = min(a for a, _ in spans) * spacing
        end = max(b for _, b in spans) * spacing
        passes.append(Pass(len(passes), strip, direction, header, tractor, (start, end),
                           _strip_polygon(header, start, end, w, spacing)))
    return passes


def _merged(intervals: list[tuple[float, float]], spacing: float) -> list[tuple[float, float]]:
    """Intervals (fractional sample indices) with gaps shorter than `MERGE_GAP` m closed."""
    out: list[tuple[float, float]] = []
    for a, b in intervals:
        if out and (a - out[-1][1]) * spacing < MERGE_GAP:
            out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
    return out


def _strip_polygon(header: geometry.Row, start: float, end: float, width: float,
                   spacing: float) -> np.ndarray:
    s = np.asarray(header.s)
    inside = np.concatenate([[start], s[(s > start) & (s < end)], [end]])
    xy = np.stack([np.interp(inside, s, np.asarray(header.xy)[:, i]) for i in range(2)], axis=1)
    heading = np.interp(inside, s, np.asarray(header.heading))
    normal = np.stack([-np.sin(heading), np.cos(heading)], axis=1)
    left = xy + 0.5 * width * normal
    right = xy - 0.5 * width * normal
    return np.concatenate([right, left[::-1]])  # counter-clockwise: right edge forwards

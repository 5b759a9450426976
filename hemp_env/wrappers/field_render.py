"""Plan view of HempHarvesterField-v2 (Pillow): the whole field, the uncut and cut crop, the
passes so far and the aggregate.

The frame shows the field inside its boundary (headland in field colour, the working area's
strips as uncut hemp, dark green), the strips of the passes before the episode's first as cut
(the plan assumes them worked), the swath the header has cut so far (stubble: drawn step by step
from the header bar's ends while the header is down, so a missed sliver stays green), the route
(C1's reference: dashed white on passes, orange in the headland), the traced paths of C1 (blue)
and the trailer's rear axle (grey), and the bodies' outlines (`field.outlines.outlines`). A text
line gives time, pass, phase, C1's offset, the header error and the speed.
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from hemp_env.envs.field.outlines import Footprint, outlines
from hemp_env.physics.params import AggregateParams
from hemp_env.wrappers.render import CROP, SOIL, STUBBLE, TEXT

BODY_COLOURS = ((200, 45, 35), (60, 120, 200), (245, 165, 20), (90, 90, 90), (130, 130, 140))
"""Outline fill of tractor, harvester, header, hitch mechanism and trailer."""
OUTSIDE = (235, 235, 228)
ROUTE_PASS = (250, 250, 250)
ROUTE_HEADLAND = (240, 140, 40)
TRACE = ((40, 90, 220), (110, 110, 110))


class FieldRenderer:
    """Frames (H, W, 3) uint8 of the whole field, fitted into `width` x `height` pixels.

    Args: boundary (M, 2) m, strips (list of (P_i, 2) polygons of the passes' planned strips in
    pass order), route_xy (K, 2) and route_headland (K,) bool of the route's samples, the
    aggregate `p` and its `footprint`, the working width (m).
    """

    def __init__(self, boundary: np.ndarray, strips: list[np.ndarray], route_xy: np.ndarray,
                 route_headland: np.ndarray, p: AggregateParams, footprint: Footprint,
                 width: int = 480, height: int = 480, margin: float = 4.0) -> None:
        self.width, self.height = int(width), int(height)
        low = boundary.min(axis=0) - margin
        high = boundary.max(axis=0) + margin
        self.scale = min(self.width / (high[0] - low[0]), (self.height - 16) / (high[1] - low[1]))
        self.origin = low
        self.p, self.footprint = p, footprint
        self.boundary, self.strips = boundary, strips
        self.route_xy, self.route_headland = route_xy, route_headland
        self.first_pass = 0
        self._base: Image.Image | None = None
        self._cut_done = 0

    def _px(self, points: np.ndarray) -> list[tuple[float, float]]:
        points = np.atleast_2d(points)
        u = (points[:, 0] - self.origin[0]) * self.scale
        v = self.height - 16 - (points[:, 1] - self.origin[1]) * self.scale
        return list(zip(u.tolist(), v.tolist(), strict=True))

    def start(self, first_pass: int) -> None:
        """A new episode from pass `first_pass`: the earlier strips are drawn as cut."""
        self.first_pass = int(first_pass)
        image = Image.new("RGB", (self.width, self.height), OUTSIDE)
        draw = ImageDraw.Draw(image)
        draw.polygon(self._px(self.boundary), fill=SOIL, outline=TEXT)
        for k, strip in enumerate(self.strips):
            draw.polygon(self._px(strip), fill=STUBBLE if k < self.first_pass else CROP)
        for mask, colour in ((~self.route_headland, ROUTE_PASS),
                             (self.route_headland, ROUTE_HEADLAND)):
            line = np.where(mask[:, None], self.route_xy, np.nan)
            for piece in np.split(line, np.flatnonzero(np.isnan(line[:, 0]))):
                piece = piece[~np.isnan(piece[:, 0])]
                if len(piece) > 1:
                    draw.line(self._px(piece[::5]), fill=colour, width=1)
        self._base = image
        self._cut_done = 0

    def draw(self, q: np.ndarray, bars: np.ndarray, down: np.ndarray, traces: np.ndarray,
             text: str) -> np.ndarray:
        """The frame for configuration q (6,), the header bar ends (T, 2, 2) and header-down
        flags (T,) of the steps so far, the traced points (T, 2, 2) (C1, trailer axle)."""
        if self._base is None:
            self.start(self.first_pass)
        base_draw = ImageDraw.Draw(self._base)
        for t in range(max(self._cut_done, 1), len(bars)):  # the new swath pieces
            if down[t] and down[t - 1]:
                quad = np.array([bars[t - 1, 0], bars[t - 1, 1], bars[t, 1], bars[t, 0]])
                base_draw.polygon(self._px(quad), fill=STUBBLE)
        self._cut_done = len(bars)
        image = self._base.copy()
        draw = ImageDraw.Draw(image)
        for j, colour in enumerate(TRACE):
            if len(traces) > 1:
                draw.line(self._px(traces[:, j]), fill=colour, width=1)
        bodies = outlines(self.p, np.asarray(q)[None], self.footprint)[0]
        for b in (4, 3, 1, 2, 0):
            corners = bodies[b][[0, 2, 4, 6]]
            draw.polygon(self._px(corners), fill=BODY_COLOURS[b], outline=TEXT)
        draw.rectangle([0, self.height - 16, self.width, self.height], fill=(250, 250, 250))
        draw.text((4, self.height - 14), text, fill=TEXT)
        return np.asarray(image, dtype=np.uint8)

"""Top-down rendering of the aggregate on the field (Pillow drawing; matplotlib window for human).

The view follows the aggregate along the row (x to the right, y up). It shows the field, the crop
strip the header must pull (uncut hemp dark green, the harvested swath behind the header in
stubble colour, so a missed piece of strip stays green), the tractor's target line (dashed
white) and the strip centre line (dashed yellow), metre marks every 5 m, the traced paths of the
tractor mass centre (blue), the header (red) and the trailer rear axle (grey), and the four
bodies with their wheels (the tractor's front wheels turned by the actual steering angle) and the
header bar. A text line gives time, y1, header error, speed and steering angle.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from PIL import Image, ImageDraw

from hemp_env._compile import jit
from hemp_env.physics.kinematics import axle_points, header_point, joints, mass_centres
from hemp_env.physics.params import AggregateParams

SOIL = (196, 176, 128)
CROP = (46, 110, 38)
CROP_DOT = (96, 170, 64)
STUBBLE = (214, 196, 140)
TARGET = (250, 250, 250)
STRIP_LINE = (250, 220, 60)
PATH_COLOURS = ((40, 90, 220), (220, 40, 40), (110, 110, 110))
TRACTOR = (200, 45, 35)
HARVESTER = (60, 120, 200)
HITCH = (90, 90, 90)
TRAILER = (130, 130, 140)
HEADER = (245, 165, 20)
WHEEL = (25, 25, 25)
TEXT = (20, 20, 20)


@jit
def geometry_array(p: AggregateParams, physics: jax.Array, steering_angle: jax.Array
                   ) -> jax.Array:
    """Flat (31,): C1..C4 (4,2), O2..O4 (3,2), 5 axles (5,2), header (2,), beta1..4, alpha."""
    q = physics[:6]
    return jnp.concatenate([mass_centres(p, q).ravel(), joints(p, q).ravel(),
                            axle_points(p, q).ravel(), header_point(p, q), q[2:6],
                            jnp.reshape(steering_angle, (1,))])


def geometry(p: AggregateParams, physics: Any, steering_angle: Any) -> dict[str, np.ndarray]:
    """Points of the aggregate (m) and its angles (rad) as numpy arrays, by name."""
    flat = np.asarray(geometry_array(p, jnp.asarray(physics), jnp.asarray(steering_angle)),
                      dtype=np.float64)
    return {"centres": flat[0:8].reshape(4, 2), "joints": flat[8:14].reshape(3, 2),
            "axles": flat[14:24].reshape(5, 2), "header": flat[24:26], "beta": flat[26:30],
            "alpha": float(flat[30])}


class Renderer:
    """Draws frames (H, W, 3) uint8 of a `view_length` m wide window following the aggregate.

    Args: header_offset (m, positive right), working_width B (m), width/height in pixels.
    """

    def __init__(self, header_offset: float, working_width: float, width: int = 640,
                 height: int = 400, view_length: float = 26.0) -> None:
        if width < 64 or height < 64:
            raise ValueError(f"frame must be at least 64 x 64 pixels, got {width} x {height}")
        self.width, self.height = int(width), int(height)
        self.scale = self.width / float(view_length)
        self.strip_centre = -float(header_offset)
        self.working_width = float(working_width)
        self.view_centre = np.zeros(2)

    # ------------------------------------------------------------------ coordinates
    def _px(self, points: np.ndarray) -> list[tuple[float, float]]:
        points = np.atleast_2d(points)
        u = (points[:, 0] - self.view_centre[0]) * self.scale + self.width / 2
        v = self.height / 2 - (points[:, 1] - self.view_centre[1]) * self.scale
        return list(zip(u.tolist(), v.tolist(), strict=True))

    def _box(self, centre: np.ndarray, heading: float, length: float, width: float
             ) -> list[tuple[float, float]]:
        forward = np.array([math.cos(heading), math.sin(heading)])
        left = np.array([-forward[1], forward[0]])
        corners = [centre + sx * 0.5 * length * forward + sy * 0.5 * width * left
                   for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
        return self._px(np.array(corners))

    def _dashed(self, draw: ImageDraw.ImageDraw, y: float, colour: tuple[int, int, int],
                dash: float = 1.0) -> None:
        x0 = self.view_centre[0] - self.width / self.scale / 2
        start = math.floor(x0 / (2 * dash)) * 2 * dash
        for k in range(int(self.width / self.scale / dash) + 4):
            xa = start + 2 * k * dash
            draw.line(self._px(np.array([[xa, y], [xa + dash, y]])), fill=colour, width=2)

    # ------------------------------------------------------------------ drawing
    def draw(self, geo: dict[str, np.ndarray], traces: np.ndarray | None = None,
             text: str = "") -> np.ndarray:
        """A frame for the geometry `geo` (see `geometry`) and traced paths (n, 3, 2) m."""
        self.view_centre = self._view_centre(geo)
        image = Image.new("RGB", (self.width, self.height), SOIL)
        draw = ImageDraw.Draw(image)
        self._draw_field(draw, traces)
        if traces is not None and len(traces) > 1:
            for j, colour in enumerate(PATH_COLOURS):
                draw.line(self._px(traces[:, j]), fill=colour, width=2)
        self._draw_bodies(draw, geo)
        if text:
            draw.text((6, 4), text, fill=TEXT)
        return np.asarray(image, dtype=np.uint8)

    def _view_centre(self, geo: dict[str, np.ndarray]) -> np.ndarray:
        """Midway between the tractor's front and the trailer's rear along x, between the
        target line and the strip centre across."""
        axles = geo["axles"]
        return np.array([0.5 * (axles[0, 0] + 0.6 + axles[4, 0] - 1.0), self.strip_centre / 2])

    def _draw_field(self, draw: ImageDraw.ImageDraw, traces: np.ndarray | None) -> None:
        half_view = self.width / self.scale / 2
        x0, x1 = self.view_centre[0] - half_view - 1, self.view_centre[0] + half_view + 1
        half = self.working_width / 2
        y_lo, y_hi = self.strip_centre - half, self.strip_centre + half
        draw.polygon(self._px(np.array([[x0, y_lo], [x1, y_lo], [x1, y_hi], [x0, y_hi]])),
                     fill=CROP)
        # stalk texture: a fixed lattice in field coordinates, so it scrolls with the view
        step = 0.5
        for xs in np.arange(math.floor(x0 / step) * step, x1, step):
            for k, ys in enumerate(np.arange(y_lo + 0.2, y_hi, 0.45)):
                u, v = self._px(np.array([xs + 0.25 * (k % 2), ys]))[0]
                draw.ellipse((u - 1.5, v - 1.5, u + 1.5, v + 1.5), fill=CROP_DOT)
        if traces is not None and len(traces) > 1:
            # the swath the header has cut: its path widened by B across the row
            path = traces[:, 1]
            upper = path + np.array([0.0, half])
            lower = path - np.array([0.0, half])
            draw.polygon(self._px(np.concatenate([upper, lower[::-1]])), fill=STUBBLE)
        self._dashed(draw, 0.0, TARGET)
        self._dashed(draw, self.strip_centre, STRIP_LINE, dash=0.5)
        for xm in np.arange(math.ceil(x0 / 5.0) * 5.0, x1, 5.0):
            u, _ = self._px(np.array([xm, 0.0]))[0]
            draw.line([(u, self.height - 12), (u, self.height)], fill=TEXT, width=1)
            draw.text((u + 2, self.height - 12), f"{xm:.0f} m", fill=TEXT)

    def _wheel_pair(self, draw: ImageDraw.ImageDraw, axle: np.ndarray, heading: float,
                    track: float, length: float, width: float,
                    wheel_heading: float | None = None) -> None:
        left = np.array([-math.sin(heading), math.cos(heading)])
        angle = heading if wheel_heading is None else wheel_heading
        for side in (1.0, -1.0):
            draw.polygon(self._box(axle + side * 0.5 * track * left, angle, length, width),
                         fill=WHEEL)

    def _draw_bodies(self, draw: ImageDraw.ImageDraw, geo: dict[str, np.ndarray]) -> None:
        o, axles, header = geo["joints"], geo["axles"], geo["header"]
        b1, b2, b3, b4 = (float(b) for b in geo["beta"])
        e = [np.array([math.cos(b), math.sin(b)]) for b in (b1, b2, b3, b4)]
        # trailer (4): body over the king pin and its rear axle
        self._wheel_pair(draw, axles[4], b4, 1.9, 1.0, 0.35)
        front, back = o[2] + 0.4 * e[3], axles[4] - 1.0 * e[3]
        draw.polygon(self._box(0.5 * (front + back), b4, float(np.linalg.norm(front - back)),
                               2.2), fill=TRAILER, outline=WHEEL)
        # hitch mechanism (3): drawbar O3 -> O4 with the turntable axle
        self._wheel_pair(draw, axles[3], b3, 1.9, 1.0, 0.35)
        draw.line(self._px(np.array([o[1], o[2]])), fill=HITCH, width=4)
        # harvester (2): drawbar from O2, frame over its axle, header bar
        self._wheel_pair(draw, axles[2], b2, 2.0, 0.9, 0.3)
        frame_front = o[0] - 1.0 * e[1]
        frame_back = axles[2] - 0.6 * e[1]
        draw.line(self._px(np.array([o[0], frame_front])), fill=HITCH, width=4)
        draw.line(self._px(np.array([frame_back, o[1]])), fill=HITCH, width=3)
        draw.polygon(self._box(0.5 * (frame_front + frame_back), b2,
                               float(np.linalg.norm(frame_front - frame_back)), 1.4),
                     fill=HARVESTER, outline=WHEEL)
        draw.line(self._px(np.array([o[0] - 1.5 * e[1], header])), fill=HITCH, width=3)
        draw.polygon(self._box(header, b2, 0.6, self.working_width), fill=HEADER, outline=WHEEL)
        # tractor (1): rear and steered front wheels, body, cab
        self._wheel_pair(draw, axles[1], b1, 1.6, 1.4, 0.45)
        self._wheel_pair(draw, axles[0], b1, 1.5, 0.9, 0.3, wheel_heading=b1 + geo["alpha"])
        nose, tail = axles[0] + 0.7 * e[0], axles[1] - 0.5 * e[0]
        draw.polygon(self._box(0.5 * (nose + tail), b1, float(np.linalg.norm(nose - tail)), 1.0),
                     fill=TRACTOR, outline=WHEEL)
        draw.polygon(self._box(axles[1] + 0.5 * e[0], b1, 1.3, 1.2), fill=(235, 235, 235),
                     outline=WHEEL)
        u, v = self._px(geo["centres"][0])[0]
        draw.ellipse((u - 3, v - 3, u + 3, v + 3), fill=PATH_COLOURS[0])


class RowRenderer(Renderer):
    """`Renderer` for HempHarvesterCurved-v2: the view follows the aggregate along a curved row
    (world frame, x right, y up) and draws the row's crop strip (B wide, centred on the row),
    the harvested swath, the tractor's line (the row shifted left by the header offset, dashed
    white), the row (dashed yellow) and arc-length marks every 5 m.

    Args: rows (a `RowSet`; `select` picks the episode's row), header_offset (m), working_width
    B (m), frame size and view length as `Renderer`.
    """

    def __init__(self, rows: Any, header_offset: float, working_width: float,
                 **kwargs: Any) -> None:
        super().__init__(header_offset, working_width, **kwargs)
        self.header_offset = float(header_offset)
        self._rows = rows
        self.select(0)

    def select(self, index: int) -> None:
        """Draw row `index` of the row set (on the host)."""
        row = self._rows.row(index)
        self.s, self.xy = np.asarray(row.s), np.asarray(row.xy, dtype=np.float64)
        heading = np.asarray(row.heading, dtype=np.float64)
        self.normal = np.stack([-np.sin(heading), np.cos(heading)], axis=1)

    def _view_centre(self, geo: dict[str, np.ndarray]) -> np.ndarray:
        """Midway between the tractor's front axle and the trailer's rear axle."""
        return 0.5 * (geo["axles"][0] + geo["axles"][4])

    def _visible(self) -> np.ndarray:
        reach = 0.75 * math.hypot(self.width, self.height) / self.scale
        return np.linalg.norm(self.xy - self.view_centre, axis=1) < reach

    def _dashed_curve(self, draw: ImageDraw.ImageDraw, points: np.ndarray,
                      colour: tuple[int, int, int], dash: float) -> None:
        period = max(int(round(2 * dash / (self.s[1] - self.s[0]))), 2)
        for k in range(0, len(points) - period // 2, period):
            draw.line(self._px(points[k:k + period // 2 + 1]), fill=colour, width=2)

    def _draw_field(self, draw: ImageDraw.ImageDraw, traces: np.ndarray | None) -> None:
        visible = self._visible()
        if visible.sum() < 2:
            return
        first, last = np.flatnonzero(visible)[[0, -1]]
        xy, normal = self.xy[first:last + 1], self.normal[first:last + 1]
        half = self.working_width / 2
        draw.polygon(self._px(np.concatenate([xy + half * normal, (xy - half * normal)[::-1]])),
                     fill=CROP)
        # stalk texture: a fixed lattice along the row, so it moves with the field
        stride = max(int(round(0.5 / (self.s[1] - self.s[0]))), 1)
        for k in range(0, len(xy), stride):
            for j, across in enumerate(np.arange(-half + 0.2, half, 0.45)):
                u, v = self._px(xy[k] + across * normal[k])[0]
                if j % 2 == (k // stride) % 2:
                    draw.ellipse((u - 1.5, v - 1.5, u + 1.5, v + 1.5), fill=CROP_DOT)
        if traces is not None and len(traces) > 2:
            path = traces[:, 1]
            tangent = np.gradient(path, axis=0)
            length = np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-9)
            across = half * np.stack([-tangent[:, 1], tangent[:, 0]], axis=1) / length
            draw.polygon(self._px(np.concatenate([path + across, (path - across)[::-1]])),
                         fill=STUBBLE)
        self._dashed_curve(draw, xy + self.header_offset * normal, TARGET, 1.0)
        self._dashed_curve(draw, xy, STRIP_LINE, 0.5)
        marks = np.flatnonzero(np.isclose(np.mod(self.s[first:last + 1] + 1e-6, 5.0), 0.0,
                                          atol=1e-3))
        for k in marks:
            inner = xy[k] - (half + 0.2) * normal[k]
            outer = xy[k] - (half + 0.8) * normal[k]
            draw.line(self._px(np.array([inner, outer])), fill=TEXT, width=1)
            u, v = self._px(outer)[0]
            draw.text((u + 2, v), f"{self.s[first + k]:.0f} m", fill=TEXT)


class HumanWindow:
    """A matplotlib window showing frames at `fps` (draws off-screen on non-GUI backends)."""

    def __init__(self, fps: float, title: str = "HempHarvesterStraight-v2") -> None:
        import matplotlib.pyplot as plt

        self._plt = plt
        self.fps = float(fps)
        self.figure, self.axes = plt.subplots(figsize=(8, 5))
        if self.figure.canvas.manager is not None:
            self.figure.canvas.manager.set_window_title(title)
        self.axes.set_axis_off()
        self.figure.tight_layout(pad=0)
        self.image = None
        self.interactive = self.figure.canvas.required_interactive_framework is not None

    def show(self, frame: np.ndarray) -> None:
        """Display `frame` (H, W, 3) uint8 and wait 1/fps s on GUI backends."""
        if self.image is None:
            self.image = self.axes.imshow(frame)
            if self.interactive:
                self._plt.show(block=False)
        else:
            self.image.set_data(frame)
        self.figure.canvas.draw_idle()
        if self.interactive:
            self._plt.pause(1.0 / self.fps)
        else:
            self.figure.canvas.draw()

    def close(self) -> None:
        self._plt.close(self.figure)

"""Figures and animations of recorded episodes (matplotlib, Agg backend; GIF via Pillow)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

from agents.evaluation.rollout import EpisodeBatch  # noqa: E402

BODY_NAMES = ("tractor C1", "harvester C2", "hitch C3", "trailer C4")


def lateral_error(batches: Mapping[str, EpisodeBatch], path: Path) -> None:
    """Header (left) and tractor (right) lateral error against distance, one row per policy:
    every episode thin, the first episode bold."""
    n = len(batches)
    fig, axes = plt.subplots(n, 2, figsize=(11, 1.9 * n + 0.8), sharex=True, squeeze=False)
    for row, (name, batch) in enumerate(batches.items()):
        # each policy on its own scale (the fixed angles leave the corridor, the controllers
        # stay within centimetres)
        largest = max(float(np.nanmax(np.abs(getattr(batch, f)[batch.valid])))
                      for f in ("header_error", "lateral_offset"))
        limit = min(max(1.1 * largest, 0.05), 1.6)
        for col, (field, label) in enumerate((("header_error", "header error (m)"),
                                              ("lateral_offset", "tractor y1 (m)"))):
            ax = axes[row, col]
            values = getattr(batch, field)
            for i in range(batch.n_episodes):
                n_i = int(batch.length[i]) + 1
                ax.plot(batch.x1[i, :n_i], values[i, :n_i], lw=0.5, alpha=0.35, color="0.4")
            n_0 = int(batch.length[0]) + 1
            ax.plot(batch.x1[0, :n_0], values[0, :n_0], lw=1.4, color="C3" if col == 0 else "C0")
            ax.axhline(0.0, color="k", lw=0.6)
            ax.set_ylim(-limit, limit)
            ax.set_ylabel(label, fontsize=8)
            ax.set_title(name, fontsize=9, loc="left")
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("distance along the row (m): x1 on the straight row, the header's arc "
                      "length on curved rows")
    fig.suptitle("lateral error against distance (grey: every episode; colour: the first)",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _episode_rows(batch: EpisodeBatch) -> np.ndarray:
    """The row index of every curved-row episode (from its reset key, as the core draws it)."""
    return np.asarray(batch.row_index[:, 0], dtype=np.int64)


def trajectories(batches: Mapping[str, EpisodeBatch], path: Path) -> None:
    """Paths (lateral position against x) of the four mass centres and the header in the first
    episode of each policy (lateral axis exaggerated)."""
    n = len(batches)
    fig, axes = plt.subplots(n, 1, figsize=(11, 1.9 * n + 0.8), sharex=True, squeeze=False)
    for row, (name, batch) in enumerate(batches.items()):
        ax = axes[row, 0]
        n_0 = int(batch.length[0]) + 1
        for body in range(4):
            ax.plot(batch.centres[0, :n_0, body, 0], batch.centres[0, :n_0, body, 1],
                    lw=1.0, label=BODY_NAMES[body])
        ax.plot(batch.header[0, :n_0, 0], batch.header[0, :n_0, 1], lw=1.0, ls="--",
                color="k", label="header")
        if batch.on_rows:
            xy = np.asarray(batch.params.rows.xy)[_episode_rows(batch)[0]]
            ax.plot(xy[:, 0], xy[:, 1], color="olive", lw=0.6, ls=":", label="row")
        else:
            strip = -float(np.asarray(batch.params.aggregate.header_offset))
            ax.axhline(0.0, color="0.5", lw=0.6)
            ax.axhline(strip, color="olive", lw=0.6, ls=":")
        ax.set_ylabel("y (m)", fontsize=8)
        ax.set_title(f"{name} (seed {int(batch.seeds[0])})", fontsize=9, loc="left")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=5, loc="upper right")
    axes[-1, 0].set_xlabel("x (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


MAX_FRAMES = 400
"""Most frames of an episode's animation: a longer episode (a whole field) is shown every
ceil(steps / MAX_FRAMES)-th step."""


def episode_frames(batch: EpisodeBatch, episode: int, stride: int = 3, width: int = 480,
                   height: int = 300, title: str = "") -> list[np.ndarray]:
    """Top-down frames (H, W, 3) uint8 of one recorded episode, every `stride`-th step (at
    most `MAX_FRAMES`: a coarser stride for long episodes)."""
    from agents.common.watchdog import beat
    from hemp_env.wrappers.render import Renderer, RowRenderer, geometry

    p = batch.env_params.aggregate
    size = {"width": width, "height": height}
    if batch.on_rows:
        renderer = RowRenderer(batch.params.rows, float(np.asarray(p.header_offset)),
                               float(np.asarray(p.working_width)), **size)
        renderer.select(int(_episode_rows(batch)[episode]))
    else:
        renderer = Renderer(float(np.asarray(p.header_offset)),
                            float(np.asarray(p.working_width)), **size)
    n = int(batch.length[episode]) + 1
    stride = max(int(stride), math.ceil(n / MAX_FRAMES))
    traces = np.stack([batch.centres[episode, :n, 0], batch.header[episode, :n],
                       batch.trailer_axle[episode, :n]], axis=1)
    frames = []
    dt = float(batch.env_params.ctrl_dt)
    for t in list(range(0, n, stride)) + ([n - 1] if (n - 1) % stride else []):
        geo = geometry(p, batch.physics[episode, t], batch.steering_angle[episode, t])
        text = (f"{title}  t {t * dt:4.1f} s  header {batch.header_error[episode, t]:+.3f} m  "
                f"alpha {np.degrees(batch.steering_angle[episode, t]):+.2f} deg")
        frames.append(renderer.draw(geo, traces[:t + 1], text))
        beat()
    return frames


def episode_gif(batch: EpisodeBatch, episode: int, path: Path, title: str = "",
                stride: int = 3) -> None:
    """An animated GIF of one episode (every `stride`-th control step, at most `MAX_FRAMES`,
    10 frames/s)."""
    frames = episode_frames(batch, episode, stride=stride, title=title)
    images = [Image.fromarray(f).quantize(colors=64, method=Image.Quantize.MEDIANCUT)
              for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=100, loop=0,
                   optimize=True)


COVERAGE_TOLERANCE = 0.01
"""Share of a station's planned ground (1.9 cm of a 1.9 m strip) missed or double cut above
which the coverage map colours it."""


def coverage_cells(batch: EpisodeBatch, episode: int) -> tuple[np.ndarray, np.ndarray,
                                                                np.ndarray]:
    """(X, Y) (J + 1, K + 1) world corners (m) of the strips' station cells and their classes
    (J, K): NaN not counted, 0 cut once, 1 missed, 2 double cut, 3 both (above
    `COVERAGE_TOLERANCE` of the station's planned ground), 4 cut before the episode (the drawn
    previous passes) at the episode's end."""
    import jax

    from hemp_env.envs.field.core import station_accounts

    st = batch.params.field.stations
    state = jax.tree_util.tree_map(lambda leaf: leaf[episode], batch.final_state)
    account = np.asarray(station_accounts(batch.params, state))
    planned, missed, double = account[..., 0], account[..., 2], account[..., 3]
    width = float(np.asarray(batch.env_params.aggregate.working_width))
    origin, normal = np.asarray(st.origin), np.asarray(st.normal)
    # cell corners: half a spacing either side of each station, half a width either side
    mid = np.concatenate([origin[:1] - 0.5 * (origin[1] - origin[0]),
                          0.5 * (origin[1:] + origin[:-1]),
                          origin[-1:] + 0.5 * (origin[-1] - origin[-2])])
    mid_normal = np.concatenate([normal[:1], 0.5 * (normal[1:] + normal[:-1]), normal[-1:]])
    v = np.concatenate([np.asarray(st.strip_v) - 0.5 * width,
                        np.asarray(st.strip_v)[-1:] + 0.5 * width])
    corners = mid[None, :, :] + v[:, None, None] * mid_normal[None, :, :]
    share = np.maximum(planned, 1e-12)
    classes = ((missed / share > COVERAGE_TOLERANCE).astype(float)
               + 2.0 * (double / share > COVERAGE_TOLERANCE))
    classes = np.where(planned > 0.0, classes, np.nan)
    from hemp_env.envs.field.coverage import cut_rows

    lo, hi = cut_rows(state.cuts, np.arange(planned.shape[0]))
    before = (np.asarray(hi) > np.asarray(lo)) & (np.asarray(st.plan_hi) > np.asarray(st.plan_lo))
    classes = np.where(np.isnan(classes) & before, 4.0, classes)
    return corners[..., 0], corners[..., 1], classes


def coverage_map(batches: Mapping[str, EpisodeBatch], path: Path) -> None:
    """The field's ground at the end of each policy's first episode: its passes' stations cut
    once (green), missed (red), double cut (blue) or both (purple), the strips cut before it
    (grey), the boundary and the working area outlined."""
    from matplotlib.colors import ListedColormap

    n = len(batches)
    first = next(iter(batches.values()))
    f = first.params.field
    boundary, working = np.asarray(f.boundary), np.asarray(f.working_area)
    span = np.ptp(boundary, axis=0)
    size = 5.0 * span / max(span)
    fig, axes = plt.subplots(1, n, figsize=(size[0] * n + 0.5, size[1] + 0.9), squeeze=False)
    colours = ListedColormap(["#9ccf8f", "#d62728", "#1f77b4", "#9467bd", "#c7c7c7"])
    for ax, (name, batch) in zip(axes[0], batches.items(), strict=True):
        x, y, classes = coverage_cells(batch, 0)
        ax.pcolormesh(x, y, classes, cmap=colours, vmin=-0.5, vmax=4.5, shading="flat")
        for outline, style in ((boundary, "k-"), (working, "k:")):
            closed = np.vstack([outline, outline[:1]])
            ax.plot(closed[:, 0], closed[:, 1], style, lw=0.8)
        ax.set_aspect("equal")
        ax.set_title(f"{name} (seed {int(batch.seeds[0])})", fontsize=9, loc="left")
        ax.tick_params(labelsize=7)
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours(i)) for i in range(5)]
    fig.legend(handles, ["cut once", "missed", "double cut", "missed and double cut",
                         "cut before the episode"],
               loc="lower center", ncol=5, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)

"""Write the example rows of `hemp_env/envs/data/rows/`: `python scripts/make_example_rows.py`.

Each is a row as a guidance logger records it: fixes every `FIX_SPACING` m along a smooth
design curve (curvature ramps between straights and bends, |kappa| <= 1/40 1/m like the random
rows), 3 mm of RTK position noise, and a stop where the same fix repeats (dropped on load).
`field_row_3.csv`: local metres (x_m, y_m, time_s), a headland-parallel bend to the left.
`field_row_7.geojson`: WGS84 longitude/latitude, a contour row with a left and a right bend.
"""

from __future__ import annotations

import json

import numpy as np
from pyproj import CRS, Transformer

from hemp_env.envs.curved.geometry import SPACING, from_curvature
from hemp_env.envs.curved.row_files import ROWS_DIR

FIX_SPACING = 2.5
"""Distance (m) between logged fixes."""
SPEED = 1.5
"""Logging speed (m/s): the time column of the CSV."""
NOISE = 0.003
"""RTK position noise (m, standard deviation)."""


def design(segments: list[tuple[float, float]], ramp: float = 10.0) -> np.ndarray:
    """Positions (K, 2) every SPACING m of a row of (length m, curvature 1/m) segments, the
    curvature ramped linearly over `ramp` m at each change."""
    kappa = np.concatenate([np.full(int(round(length / SPACING)), k) for length, k in segments])
    window = int(round(ramp / SPACING))
    smooth = np.convolve(np.pad(kappa, window, mode="edge"), np.ones(window) / window, "same")
    return np.asarray(from_curvature(smooth[window:-window]).xy)


def fixes(xy: np.ndarray, stop_at: float, repeats: int, seed: int) -> np.ndarray:
    """Logged fixes of the design curve: every FIX_SPACING m with noise, the fix nearest
    `stop_at` m logged `repeats` extra times (the tractor standing still)."""
    rng = np.random.default_rng(seed)
    step = int(round(FIX_SPACING / SPACING))
    logged = xy[::step] + rng.normal(0.0, NOISE, size=xy[::step].shape)
    stop = int(round(stop_at / FIX_SPACING))
    return np.concatenate([logged[:stop + 1], np.repeat(logged[stop:stop + 1], repeats, 0),
                           logged[stop + 1:]])


def main() -> None:
    ROWS_DIR.mkdir(parents=True, exist_ok=True)
    row3 = fixes(design([(30.0, 0.0), (80.0, 1 / 50), (70.0, 0.0)]), 60.0, 3, seed=3)
    times = SPEED ** -1 * FIX_SPACING * np.arange(len(row3))
    lines = ["x_m,y_m,time_s"] + [f"{x:.3f},{y:.3f},{t:.1f}" for (x, y), t in zip(
        row3, times, strict=True)]
    (ROWS_DIR / "field_row_3.csv").write_text("\n".join(lines) + "\n")

    heading = np.radians(35.0)  # the row runs north-east
    row7 = fixes(design([(25.0, 0.0), (60.0, 1 / 60), (30.0, 0.0), (60.0, -1 / 80),
                         (45.0, 0.0)]), 80.0, 4, seed=7)
    rotation = np.array([[np.cos(heading), -np.sin(heading)], [np.sin(heading), np.cos(heading)]])
    local = row7 @ rotation.T
    lon0, lat0 = 24.0312, 49.8397
    frame = CRS.from_proj4(f"+proj=tmerc +lat_0={lat0} +lon_0={lon0} +k=1 +x_0=0 +y_0=0 "
                           "+ellps=WGS84 +units=m")
    lon, lat = Transformer.from_crs(frame, "EPSG:4326", always_xy=True).transform(local[:, 0],
                                                                                   local[:, 1])
    feature = {"type": "Feature",
               "properties": {"name": "field_row_7", "description": (
                   "example contour row: a left and a right bend, fixes every 2.5 m with 3 mm "
                   "noise and a stop (repeated fix); scripts/make_example_rows.py")},
               "geometry": {"type": "LineString", "coordinates": [
                   [round(float(a), 8), round(float(b), 8)] for a, b in zip(lon, lat,
                                                                            strict=True)]}}
    (ROWS_DIR / "field_row_7.geojson").write_text(json.dumps(
        {"type": "FeatureCollection", "features": [feature]}, indent=1) + "\n")


if __name__ == "__main__":
    main()

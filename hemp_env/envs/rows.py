"""Crop-row geometry: a row is a smooth plane curve by arc length, the centreline of the crop
strip the header must pull (SI units, radians, + left / counter-clockwise).

A `Row` holds the curve sampled every `spacing` metres of arc length: positions (K, 2),
headings (K,) and curvatures (K,). Built-ins: `straight`, `arc`, `s_curve`, `clothoid`
(straight into an arc through a linear-curvature transition) and `random_row` (smooth random
curvature, bounded curvature and curvature rate, reproducible from its seed); a user's row from
waypoints (`from_waypoints`, (K, 2) metres, a cubic spline through the points resampled by
arc length; repeated consecutive fixes, a tractor standing still, are dropped), a CSV file of
them (`read_csv`) or a GeoJSON LineString in WGS84 longitude/latitude (`read_geojson`,
projected to a local metric frame with pyproj); `read_row` reads either and counts the dropped
fixes. Example rows ship in `hemp_env/envs/data/rows/` (`SHIPPED_ROWS`, by name).
`check_followable` refuses a row whose curvature is tighter than the aggregate's minimum turning
radius and says where.

`project(row, point, s_guess, window)` is the Frenet projection used inside jit: a local
search of `window` samples either side of the previous arc length, refined on the nearest
segment: (arc length s, signed lateral distance (+ left), tangent heading, curvature).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

SPACING = 0.1
"""Arc-length step of the row tables (m)."""
REPEAT_TOLERANCE = 0.01
"""Distance (m) below which a waypoint repeats the previous one (a GNSS fix logged while the
tractor stands still, within RTK resolution); `from_waypoints` drops it."""
ROWS_DIR = Path(__file__).resolve().parent / "data" / "rows"
"""The example rows that ship with the package."""
SHIPPED_ROWS = {path.stem: path for path in sorted(ROWS_DIR.glob("*"))
                if path.suffix in (".csv", ".geojson")}
"""Name -> file of the shipped example rows (`row="field_row_7"`)."""


class Row(NamedTuple):
    """A row sampled by arc length: s (K,) from 0 in `spacing` steps, xy (K, 2), heading (K,)
    (rad, unwrapped), curvature (K,) (1/m)."""

    s: Any
    xy: Any
    heading: Any
    curvature: Any

    @property
    def length(self) -> float:
        return float(np.asarray(self.s)[-1])


def from_curvature(curvature: np.ndarray, spacing: float = SPACING, start: Any = (0.0, 0.0),
                   heading: float = 0.0) -> Row:
    """The row whose curvature at s_k = k spacing is `curvature[k]` (K,), integrated exactly
    for a piecewise-linear heading (midpoint heading per step, chord length)."""
    kappa = np.asarray(curvature, dtype=np.float64)
    if kappa.ndim != 1 or kappa.size < 2:
        raise ValueError("a row needs at least 2 curvature samples")
    if not np.all(np.isfinite(kappa)):
        raise ValueError("row curvature has non-finite values")
    dtheta = 0.5 * (kappa[1:] + kappa[:-1]) * spacing
    theta = heading + np.concatenate([[0.0], np.cumsum(dtheta)])
    mid = theta[:-1] + 0.5 * dtheta
    chord = spacing * np.sinc(dtheta / (2.0 * np.pi))  # chord of an arc of length `spacing`
    steps = chord[:, None] * np.stack([np.cos(mid), np.sin(mid)], axis=1)
    xy = np.asarray(start, dtype=np.float64) + np.concatenate([np.zeros((1, 2)),
                                                               np.cumsum(steps, axis=0)])
    s = spacing * np.arange(kappa.size)
    return Row(s, xy, theta, kappa)


def _samples(length: float, spacing: float) -> np.ndarray:
    if not (math.isfinite(length) and length > spacing):
        raise ValueError(f"row length must be finite and > {spacing} m, got {length}")
    return spacing * np.arange(int(round(length / spacing)) + 1)


def straight(length: float = 200.0, spacing: float = SPACING) -> Row:
    """A straight row along +x."""
    return from_curvature(np.zeros_like(_samples(length, spacing)), spacing)


def arc(radius: float, length: float = 150.0, spacing: float = SPACING) -> Row:
    """A circular arc of `radius` (m; > 0 turns left, < 0 right)."""
    if radius == 0 or not math.isfinite(radius):
        raise ValueError(f"arc radius must be finite and non-zero, got {radius}")
    return from_curvature(np.full_like(_samples(length, spacing), 1.0 / radius), spacing)


def clothoid(radius: float, straight_length: float = 30.0, transition: float = 30.0,
             length: float = 150.0, spacing: float = SPACING) -> Row:
    """Straight for `straight_length`, curvature rising linearly over `transition` metres,
    then the arc of `radius`."""
    if radius == 0 or transition <= 0:
        raise ValueError("clothoid needs a non-zero radius and a positive transition")
    s = _samples(length, spacing)
    ramp = np.clip((s - straight_length) / transition, 0.0, 1.0)
    return from_curvature(ramp / radius, spacing)


def s_curve(radius: float = 40.0, length: float = 200.0, lead: float = 20.0,
            spacing: float = SPACING) -> Row:
    """Straight lead-in, then one smooth left and one smooth right bend (curvature
    +-1/radius, a full sine period over the rest of the row)."""
    s = _samples(length, spacing)
    phase = np.clip((s - lead) / (length - lead), 0.0, 1.0)
    return from_curvature(np.sin(2.0 * np.pi * phase) / abs(radius), spacing)


def random_row(seed: int | tuple[int, ...], length: float = 200.0,
               max_curvature: float = 1.0 / 40.0, max_curvature_rate: float = 1.0 / 400.0,
               lead: float = 10.0, spacing: float = SPACING) -> Row:
    """A smooth random row: a sum of random sinusoids in curvature, scaled so that |kappa|
    <= max_curvature (1/m) and |dkappa/ds| <= max_curvature_rate (1/m^2), straight for the
    first `lead` metres (blended in smoothly). Reproducible from `seed` (an int or a tuple of
    ints, as numpy's `default_rng` takes it)."""
    rng = np.random.default_rng(seed)
    s = _samples(length, spacing)
    wavelengths = rng.uniform(40.0, 160.0, size=4)
    phases = rng.uniform(0.0, 2.0 * np.pi, size=4)
    weights = rng.normal(size=4)
    waves = np.sum(weights[:, None] * np.sin(2 * np.pi * s[None] / wavelengths[:, None]
                                             + phases[:, None]), axis=0)
    blend = 0.5 - 0.5 * np.cos(np.pi * np.clip(s / max(lead, spacing), 0.0, 1.0))
    kappa = blend * waves
    rate = np.max(np.abs(np.diff(kappa))) / spacing
    scale = min(max_curvature / max(np.max(np.abs(kappa)), 1e-12),
                max_curvature_rate / max(rate, 1e-12))
    return from_curvature(kappa * scale, spacing)


def drop_repeated(points: Any, tolerance: float = REPEAT_TOLERANCE, what: str = "row waypoints",
                  item: str = "row waypoint") -> tuple[np.ndarray, int]:
    """Waypoints (K, 2) without those within `tolerance` m of the previous kept one, and how
    many were dropped. `ValueError` for a wrong shape or non-finite values (with the index),
    naming the points `what` and one of them `item`."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"{what} must be an array of shape (K, 2) metres, got {pts.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
    if bad.size:
        raise ValueError(f"{item} {bad[0]} is not finite: {pts[bad[0]].tolist()}")
    keep = [0] if len(pts) else []
    for k in range(1, len(pts)):
        if np.linalg.norm(pts[k] - pts[keep[-1]]) >= tolerance:
            keep.append(k)
    return pts[keep], len(pts) - len(keep)


def from_waypoints(points: Any, spacing: float = SPACING) -> Row:
    """The row through waypoints (K, 2) in metres: a cubic spline through them by chord
    length, resampled every `spacing` metres of arc length. Repeated consecutive waypoints
    (closer than `REPEAT_TOLERANCE`) are dropped (`read_row` counts them). `ValueError` for
    fewer than 2 distinct points or non-finite values (with their index)."""
    from scipy.interpolate import CubicSpline

    pts, dropped = drop_repeated(points)
    if pts.shape[0] < 2:
        repeated = f" ({dropped} repeated fixes dropped)" if dropped else ""
        raise ValueError(f"a row needs at least 2 distinct waypoints, got {pts.shape[0]}"
                         f"{repeated}")
    chords = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    u = np.concatenate([[0.0], np.cumsum(chords)])
    spline = CubicSpline(u, pts, bc_type="not-a-knot")
    dense = np.linspace(0.0, u[-1], max(int(u[-1] / spacing) * 10, 20) + 1)
    d1 = spline(dense, 1)
    speed = np.linalg.norm(d1, axis=1)
    arclength = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1])
                                                 * np.diff(dense))])
    s = spacing * np.arange(int(arclength[-1] / spacing) + 1)
    u_at = np.interp(s, arclength, dense)
    xy, first, second = spline(u_at), spline(u_at, 1), spline(u_at, 2)
    heading = np.unwrap(np.arctan2(first[:, 1], first[:, 0]))
    cross = first[:, 0] * second[:, 1] - first[:, 1] * second[:, 0]
    curvature = cross / np.maximum(np.linalg.norm(first, axis=1), 1e-12) ** 3
    return Row(s, xy, heading, curvature)


def read_row(path: str | Path, spacing: float = SPACING) -> tuple[Row, int]:
    """The row of a .csv (`read_csv`) or .geojson/.json file (`read_geojson`) and the number
    of repeated consecutive fixes dropped from it."""
    path = Path(path)
    points = (csv_points(path) if path.suffix.lower() == ".csv" else geojson_points(path))
    _, dropped = drop_repeated(points)
    return from_waypoints(points, spacing), dropped


def read_csv(path: str | Path, spacing: float = SPACING) -> Row:
    """A row from a CSV file of x, y waypoints in metres (one header line allowed; further
    columns, e.g. time, are ignored)."""
    return from_waypoints(csv_points(path), spacing)


def csv_points(path: str | Path) -> np.ndarray:
    """The x, y waypoints (K, 2) of a CSV row file, in metres."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ValueError(f"cannot read row file {str(path)!r}: {err}") from err
    lines = [line for line in text.splitlines() if line.strip()]
    try:
        float(lines[0].split(",")[0])
    except (ValueError, IndexError):
        lines = lines[1:]  # a header line
    try:
        points = np.asarray([[float(v) for v in line.split(",")[:2]] for line in lines])
    except ValueError as err:
        raise ValueError(f"row file {str(path)!r} is not a CSV of x, y numbers: {err}") \
            from err
    return points.reshape(-1, 2)


def read_geojson(path: str | Path, spacing: float = SPACING) -> Row:
    """A row from a GeoJSON LineString (a geometry, a Feature or the first LineString of a
    FeatureCollection) in WGS84 longitude/latitude, as guidance software and GNSS loggers
    record a planted row. Projected with pyproj to a local transverse Mercator frame centred
    on the first point (x east, y north, metres; scale error below 1e-7 within 1 km)."""
    return from_waypoints(geojson_points(path), spacing)


def geojson_points(path: str | Path) -> np.ndarray:
    """The waypoints (K, 2) of a GeoJSON row file in the local metric frame of its first
    point (see `read_geojson`)."""
    path = Path(path)
    data = read_json(path, "row file")
    line = _first_line_string(data)
    if line is None:
        raise ValueError(f"row file {str(path)!r} holds no GeoJSON LineString")
    lonlat = lonlat_array(line.get("coordinates"), f"row file {str(path)!r}", "LineString")
    if lonlat.shape[0] < 2:
        raise ValueError(f"a row needs at least 2 waypoints, got {lonlat.shape[0]}")
    return to_local(lonlat)


def read_json(path: Path, what: str) -> Any:
    """The parsed JSON of `path`; `ValueError` naming `what` if it cannot be read."""
    import json

    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot read {what} {str(path)!r}: {err}") from err


def lonlat_array(coordinates: Any, where: str, kind: str) -> np.ndarray:
    """GeoJSON coordinates as (K, 2) WGS84 longitude/latitude in degrees; `ValueError` naming
    `where` unless they are finite [longitude, latitude] pairs within range."""
    try:
        lonlat = np.asarray(coordinates, dtype=np.float64)[:, :2]
    except (KeyError, TypeError, ValueError, IndexError) as err:
        raise ValueError(f"{where}: {kind} coordinates must be [longitude, latitude] "
                         f"pairs") from err
    if not np.all(np.isfinite(lonlat)) or np.any(np.abs(lonlat[:, 0]) > 180) or np.any(
            np.abs(lonlat[:, 1]) > 90):
        raise ValueError(f"{where}: coordinates are not finite WGS84 longitude/latitude in "
                         f"degrees")
    return lonlat


def _local_transformer(origin: Any, inverse: bool = False) -> Any:
    from pyproj import CRS, Transformer

    lon0, lat0 = (float(v) for v in origin)
    local = CRS.from_proj4(f"+proj=tmerc +lat_0={lat0} +lon_0={lon0} +k=1 +x_0=0 +y_0=0 "
                           f"+ellps=WGS84 +units=m")
    return (Transformer.from_crs(local, "EPSG:4326", always_xy=True) if inverse else
            Transformer.from_crs("EPSG:4326", local, always_xy=True))


def to_local(lonlat: Any, origin: Any = None) -> np.ndarray:
    """WGS84 longitude/latitude (K, 2) degrees -> (K, 2) metres (x east, y north) in the
    transverse Mercator frame centred on `origin` (lon, lat; default the first point)."""
    lonlat = np.asarray(lonlat, dtype=np.float64)
    x, y = _local_transformer(lonlat[0] if origin is None else origin).transform(
        lonlat[:, 0], lonlat[:, 1])
    return np.stack([x, y], axis=1)


def to_lonlat(xy: Any, origin: Any) -> np.ndarray:
    """The inverse of `to_local`: local metres (K, 2) -> WGS84 longitude/latitude degrees."""
    xy = np.asarray(xy, dtype=np.float64)
    lon, lat = _local_transformer(origin, inverse=True).transform(xy[:, 0], xy[:, 1])
    return np.stack([lon, lat], axis=1)


def _first_line_string(data: Any) -> dict | None:
    if not isinstance(data, dict):
        return None
    if data.get("type") == "LineString":
        return data
    if data.get("type") == "Feature":
        return _first_line_string(data.get("geometry"))
    if data.get("type") == "FeatureCollection":
        for feature in data.get("features", []):
            found = _first_line_string(feature)
            if found is not None:
                return found
    return None


def min_turning_radius(p: Any) -> float:
    """The tractor's kinematic minimum turning radius at full steering lock (m): rear-axle
    radius wheelbase / tan(max steering angle)."""
    return float(np.asarray(p.tractor_wheelbase)) / math.tan(float(np.asarray(
        p.max_steering_angle)))


def check_followable(row: Row, p: Any) -> None:
    """`ValueError` naming the first arc length where the row turns tighter than the
    aggregate can (`min_turning_radius`)."""
    limit = 1.0 / min_turning_radius(p)
    kappa = np.abs(np.asarray(row.curvature))
    too_tight = np.flatnonzero(kappa > limit)
    if too_tight.size:
        k = too_tight[0]
        raise ValueError(f"row curvature {kappa[k]:.4f} 1/m (radius {1 / kappa[k]:.2f} m) at "
                         f"arc length {float(np.asarray(row.s)[k]):.1f} m is tighter than the "
                         f"aggregate's minimum turning radius {1 / limit:.2f} m")


def as_arrays(row: Row, dtype: Any = None) -> Row:
    """The row's tables as JAX arrays (for use inside jit)."""
    return Row(*(jnp.asarray(x, dtype) for x in row))


class RowSet(NamedTuple):
    """R rows on one arc-length grid, for use inside jit: s (K,) m; xy (R, K, 2) m; heading
    (R, K) rad; curvature (R, K) 1/m; length (R,) m, each row's own length (a shorter row is
    continued straight beyond its end to fill the grid)."""

    s: Any
    xy: Any
    heading: Any
    curvature: Any
    length: Any

    @property
    def count(self) -> int:
        return int(np.shape(self.length)[0])

    def row(self, index: int) -> Row:
        """Row `index` on the host, cut to its own length."""
        k = int(round(float(np.asarray(self.length)[index]) / float(np.asarray(self.s)[1])))
        return Row(*(np.asarray(x)[..., :k + 1] if x is self.s else np.asarray(x)[index, :k + 1]
                     for x in (self.s, self.xy, self.heading, self.curvature)))


def row_set(rows: list[Row], dtype: Any = None) -> RowSet:
    """Stack rows with the same spacing into a `RowSet` of JAX arrays (`dtype`: JAX's default
    float unless given)."""
    if not rows:
        raise ValueError("a row set needs at least one row")
    spacings = {round(float(np.asarray(r.s)[1] - np.asarray(r.s)[0]), 12) for r in rows}
    if len(spacings) != 1:
        raise ValueError(f"rows of a set must share one spacing, got {sorted(spacings)}")
    spacing = spacings.pop()
    k_count = max(len(np.asarray(r.s)) for r in rows)
    xy, heading, curvature = [], [], []
    for r in rows:
        r_xy, r_heading = np.asarray(r.xy), np.asarray(r.heading)
        pad = k_count - r_xy.shape[0]
        extra = spacing * np.arange(1, pad + 1)
        tangent = np.array([np.cos(r_heading[-1]), np.sin(r_heading[-1])])
        xy.append(np.concatenate([r_xy, r_xy[-1] + extra[:, None] * tangent]))
        heading.append(np.concatenate([r_heading, np.full(pad, r_heading[-1])]))
        curvature.append(np.concatenate([np.asarray(r.curvature), np.zeros(pad)]))
    dtype = jnp.result_type(float) if dtype is None else dtype
    return RowSet(*(jnp.asarray(x, dtype) for x in (
        spacing * np.arange(k_count), np.stack(xy), np.stack(heading), np.stack(curvature),
        [r.length for r in rows])))


class Projection(NamedTuple):
    """Frenet coordinates of a point: s (m), lateral (m, + left), heading and curvature of the
    row there."""

    s: jax.Array
    lateral: jax.Array
    heading: jax.Array
    curvature: jax.Array


def _rows_of(row: Row | RowSet, index: Any) -> tuple[Any, Any, Any, jax.Array]:
    """(xy (R, K, 2), heading (R, K), curvature (R, K), the row index to use)."""
    if isinstance(row, RowSet):
        return row.xy, row.heading, row.curvature, jnp.asarray(index, jnp.int32)
    return row.xy[None], row.heading[None], row.curvature[None], jnp.zeros((), jnp.int32)


def project(row: Row | RowSet, point: jax.Array, s_guess: jax.Array, window: int = 50,
            index: Any = 0) -> Projection:
    """Project `point` (2,) onto the row (row `index` of a `RowSet`), searching the `window`
    segments either side of the sample nearest `s_guess` (jit-able; `window` static). Beyond
    the ends the nearest end segment is extended (s < 0 or s > length)."""
    xy, headings, curvatures, index = _rows_of(row, index)
    k_count = row.s.shape[0]
    spacing = row.s[1] - row.s[0]
    width = min(2 * window + 1, k_count - 1)
    centre = jnp.round(s_guess / spacing).astype(jnp.int32)
    first = jnp.clip(centre - window, 0, k_count - 1 - width)
    zero = jnp.zeros((), jnp.int32)
    points = jax.lax.dynamic_slice(xy, (index, first, zero), (1, width + 1, 2))[0]
    starts, ends = points[:-1], points[1:]
    seg = ends - starts
    t = jnp.sum((point - starts) * seg, axis=1) / jnp.sum(seg * seg, axis=1)
    segment = jnp.arange(width) + first
    # segments at the row's ends extend beyond it; inner ones are clamped to themselves
    low = jnp.where(segment == 0, -jnp.inf, 0.0)
    high = jnp.where(segment == k_count - 2, jnp.inf, 1.0)
    t = jnp.clip(t, low, high)
    foot = starts + t[:, None] * seg
    distance = jnp.sum((point - foot) ** 2, axis=1)
    j = jnp.argmin(distance)
    k = first + j.astype(jnp.int32)
    tj = t[j]
    tangent = seg[j] / jnp.linalg.norm(seg[j])
    offset = point - foot[j]
    lateral = tangent[0] * offset[1] - tangent[1] * offset[0]
    w = jnp.clip(tj, 0.0, 1.0)
    heading_pair = jax.lax.dynamic_slice(headings, (index, k), (1, 2))[0]
    curvature_pair = jax.lax.dynamic_slice(curvatures, (index, k), (1, 2))[0]
    heading = (1 - w) * heading_pair[0] + w * heading_pair[1]
    curvature = (1 - w) * curvature_pair[0] + w * curvature_pair[1]
    return Projection(row.s[k] + tj * spacing, lateral, heading, curvature)


def curvature_at(rows: RowSet, index: Any, s: jax.Array) -> jax.Array:
    """Curvature (1/m) of row `index` at arc lengths `s` (n,), linearly interpolated; held at
    the first sample before the row and zero past the grid's end (rows continue straight)."""
    spacing = rows.s[1] - rows.s[0]
    k_count = rows.s.shape[0]
    position = jnp.clip(s / spacing, 0.0, k_count - 1.0)
    k = jnp.minimum(jnp.floor(position).astype(jnp.int32), k_count - 2)
    w = position - k
    return (1 - w) * rows.curvature[index, k] + w * rows.curvature[index, k + 1]

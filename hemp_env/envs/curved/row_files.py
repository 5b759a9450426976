"""Row files: a row's waypoints from a CSV file of x, y metres (`read_csv`) or a GeoJSON
LineString in WGS84 longitude/latitude (`read_geojson`, projected to a local metric frame with
pyproj); `read_row` reads either and counts the dropped repeated fixes. Example rows ship in
`hemp_env/envs/data/rows/` (`SHIPPED_ROWS`, by name). The GeoJSON and projection helpers
(`read_json`, `lonlat_array`, `to_local`, `to_lonlat`) also read field boundaries
(`hemp_env.envs.field.planning.boundary`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hemp_env.envs.curved.geometry import SPACING, Row, drop_repeated, from_waypoints

ROWS_DIR = Path(__file__).resolve().parents[1] / "data" / "rows"
"""The example rows that ship with the package."""
SHIPPED_ROWS = {path.stem: path for path in sorted(ROWS_DIR.glob("*"))
                if path.suffix in (".csv", ".geojson")}
"""Name -> file of the shipped example rows (`row="field_row_7"`)."""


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

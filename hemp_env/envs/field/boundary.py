"""A field's boundary: read from a local polygon in metres (an array or a CSV of x, y) or a
GeoJSON Polygon in WGS84, validated, stored counter-clockwise in local metres.

GeoJSON is projected with the rows' transverse Mercator frame (`rows.to_local`) centred on the
Feature's `local_origin` property ([longitude, latitude], as `write_geojson` stores it) or else
on the ring's first vertex; `write_geojson` projects back about the field's origin, so a field
read, written and read again keeps its local coordinates. Example fields ship
in `hemp_env/envs/data/fields/` (`SHIPPED_FIELDS`, by name).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from hemp_env.envs import rows
from hemp_env.envs.field.polygon import as_polygon, signed_area

FIELDS_DIR = Path(__file__).resolve().parents[1] / "data" / "fields"
"""The example fields that ship with the package."""
SHIPPED_FIELDS = {path.stem: path for path in sorted(FIELDS_DIR.glob("*.geojson"))}
"""Name -> file of the shipped example fields."""


@dataclasses.dataclass(frozen=True)
class Field:
    """A field: boundary (M, 2) local metres, counter-clockwise (x east, y north for GeoJSON);
    origin: (longitude, latitude) degrees of the local frame's origin (None for a local polygon);
    name: a label."""

    boundary: np.ndarray
    origin: tuple[float, float] | None = None
    name: str = "field"

    @property
    def area(self) -> float:
        """Area inside the boundary (m^2)."""
        return signed_area(self.boundary)


def field_from_points(points: Any, name: str = "field",
                      origin: tuple[float, float] | None = None) -> Field:
    """A field from its boundary vertices (K, 2) in metres, either winding (validated by
    `polygon.as_polygon`)."""
    return Field(as_polygon(points, f"field boundary of {name!r}"), origin, name)


def read_field(source: str | Path) -> Field:
    """The field of a shipped name (`SHIPPED_FIELDS`), a .csv file of x, y vertices in metres or
    a .geojson/.json file holding a Polygon (a geometry, a Feature or the first Polygon of a
    FeatureCollection; holes are refused)."""
    if str(source) in SHIPPED_FIELDS:
        source = SHIPPED_FIELDS[str(source)]
    path = Path(source)
    if path.suffix.lower() == ".csv":
        return field_from_points(rows.csv_points(path), path.stem)
    data = rows.read_json(path, "field file")
    polygon, properties = _first_polygon(data)
    if polygon is None:
        raise ValueError(f"field file {str(path)!r} holds no GeoJSON Polygon")
    rings = polygon.get("coordinates")
    if not isinstance(rings, list) or not rings:
        raise ValueError(f"field file {str(path)!r}: Polygon coordinates must be a list of rings")
    if len(rings) > 1:
        raise ValueError(f"field file {str(path)!r}: the Polygon has {len(rings) - 1} hole(s); "
                         f"fields with obstacles are not supported")
    lonlat = rows.lonlat_array(rings[0], f"field file {str(path)!r}", "Polygon")
    if lonlat.shape[0] < 3:
        raise ValueError(f"field file {str(path)!r}: a field boundary needs at least 3 "
                         f"vertices, got {lonlat.shape[0]}")
    origin = (float(lonlat[0, 0]), float(lonlat[0, 1]))
    if "local_origin" in properties:
        origin = tuple(float(v) for v in rows.lonlat_array(
            [properties["local_origin"]], f"field file {str(path)!r}", "local_origin")[0])
    return field_from_points(rows.to_local(lonlat, origin), path.stem, origin)


def _first_polygon(data: Any, properties: Any = None) -> tuple[dict | None, dict]:
    """(the first Polygon geometry, the properties of its Feature) of GeoJSON `data`."""
    properties = properties if isinstance(properties, dict) else {}
    if not isinstance(data, dict):
        return None, properties
    kind = data.get("type")
    if kind == "Polygon":
        return data, properties
    if kind == "Feature":
        return _first_polygon(data.get("geometry"), data.get("properties"))
    if kind == "FeatureCollection":
        for feature in data.get("features", []):
            found = _first_polygon(feature)
            if found[0] is not None:
                return found
    return None, properties


def geojson_of(field: Field, origin: tuple[float, float] | None = None) -> dict:
    """The field as a GeoJSON Feature with a Polygon in WGS84 (closed counter-clockwise ring,
    RFC 7946), projected about `origin` (lon, lat; default the field's own)."""
    origin = field.origin if origin is None else origin
    if origin is None:
        raise ValueError(f"field {field.name!r} is a local polygon: give the WGS84 origin "
                         f"(longitude, latitude) of its frame to write GeoJSON")
    ring = rows.to_lonlat(np.concatenate([field.boundary, field.boundary[:1]]), origin)
    return {"type": "Feature",
            "properties": {"name": field.name, "local_origin": [float(v) for v in origin]},
            "geometry": {"type": "Polygon", "coordinates": [np.round(ring, 9).tolist()]}}


def write_geojson(field: Field, path: str | Path,
                  origin: tuple[float, float] | None = None) -> Path:
    """Write `geojson_of(field, origin)` to `path`; returns the path."""
    path = Path(path)
    path.write_text(json.dumps(geojson_of(field, origin), indent=1) + "\n")
    return path

"""A field's boundary: read from a local polygon in metres (an array or a CSV of x, y) or a
GeoJSON Polygon in WGS84, validated, stored counter-clockwise in local metres.

GeoJSON is projected with the rows' transverse Mercator frame (`row_files.to_local`) centred on the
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

from hemp_env.envs.curved import row_files
from hemp_env.envs.field.planning.polygon import as_polygon, signed_area

FIELDS_DIR = Path(__file__).resolve().parents[2] / "data" / "fields"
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


RANDOM_FIELD_WIDTH = (90.0, 130.0)
"""Range (m) of a random field's width across its passes (uniform)."""
RANDOM_FIELD_LENGTH = (140.0, 200.0)
"""Range (m) of a random field's length along its passes (uniform)."""
RANDOM_FIELD_SKEW = 10.0
"""Largest shift (m) of each corner of a random field along and across (uniform either way):
slanted ends and unequal sides, as the shipped trapezoid has."""
RANDOM_FIELD_BEND = 8.0
"""Largest inward bend (m) of a random field's south edge at a point along it (half of the
fields, uniform): one reflex vertex, as the shipped concave_edge has."""
RANDOM_PREFIX = "random:"
"""`read_field("random:SEED")`: the random field of `random_field(SEED)`."""


def random_field(seed: int) -> Field:
    """A random field from `seed` (an integer >= 0), a local polygon: a rectangle of a width
    and length drawn from `RANDOM_FIELD_WIDTH` and `RANDOM_FIELD_LENGTH`, each corner shifted by
    up to `RANDOM_FIELD_SKEW` either way, and on half of the seeds the south edge bent up to
    `RANDOM_FIELD_BEND` inwards at a point drawn along it. The shapes of the shipped examples,
    drawn anew: fields for held-out evaluation. Named `random:SEED`."""
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f"a random field's seed must be an integer >= 0, got {seed!r}")
    rng = np.random.default_rng((7219, int(seed)))
    width, length = rng.uniform(*RANDOM_FIELD_WIDTH), rng.uniform(*RANDOM_FIELD_LENGTH)
    corners = np.array([(0.0, 0.0), (width, 0.0), (width, length), (0.0, length)])
    corners = corners + rng.uniform(-RANDOM_FIELD_SKEW, RANDOM_FIELD_SKEW, size=(4, 2))
    points = [corners[0]]
    if rng.uniform() < 0.5:
        share = rng.uniform(0.3, 0.7)
        bend = corners[0] + share * (corners[1] - corners[0])
        edge = corners[1] - corners[0]
        inward = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)  # left of the edge
        points.append(bend + rng.uniform(0.0, RANDOM_FIELD_BEND) * inward)
    points.extend(corners[1:])
    return field_from_points(np.array(points), f"{RANDOM_PREFIX}{int(seed)}")


def read_field(source: str | Path) -> Field:
    """The field of a shipped name (`SHIPPED_FIELDS`), of `random:SEED` (`random_field`), a
    .csv file of x, y vertices in metres or a .geojson/.json file holding a Polygon (a
    geometry, a Feature or the first Polygon of a FeatureCollection; holes are refused)."""
    if isinstance(source, str) and source.startswith(RANDOM_PREFIX):
        seed = source[len(RANDOM_PREFIX):]
        if not seed.isdigit():
            raise ValueError(f"field {source!r}: {RANDOM_PREFIX} takes an integer seed >= 0, "
                             f"e.g. {RANDOM_PREFIX}3")
        return random_field(int(seed))
    if str(source) in SHIPPED_FIELDS:
        source = SHIPPED_FIELDS[str(source)]
    path = Path(source)
    if path.suffix.lower() == ".csv":
        return field_from_points(row_files.csv_points(path), path.stem)
    data = row_files.read_json(path, "field file")
    polygon, properties = _first_polygon(data)
    if polygon is None:
        raise ValueError(f"field file {str(path)!r} holds no GeoJSON Polygon")
    rings = polygon.get("coordinates")
    if not isinstance(rings, list) or not rings:
        raise ValueError(f"field file {str(path)!r}: Polygon coordinates must be a list of rings")
    if len(rings) > 1:
        raise ValueError(f"field file {str(path)!r}: the Polygon has {len(rings) - 1} hole(s); "
                         f"fields with obstacles are not supported")
    lonlat = row_files.lonlat_array(rings[0], f"field file {str(path)!r}", "Polygon")
    if lonlat.shape[0] < 3:
        raise ValueError(f"field file {str(path)!r}: a field boundary needs at least 3 "
                         f"vertices, got {lonlat.shape[0]}")
    origin = (float(lonlat[0, 0]), float(lonlat[0, 1]))
    if "local_origin" in properties:
        origin = tuple(float(v) for v in row_files.lonlat_array(
            [properties["local_origin"]], f"field file {str(path)!r}", "local_origin")[0])
    return field_from_points(row_files.to_local(lonlat, origin), path.stem, origin)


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
    ring = row_files.to_lonlat(np.concatenate([field.boundary, field.boundary[:1]]), origin)
    return {"type": "Feature",
            "properties": {"name": field.name, "local_origin": [float(v) for v in origin]},
            "geometry": {"type": "Polygon", "coordinates": [np.round(ring, 9).tolist()]}}


def write_geojson(field: Field, path: str | Path,
                  origin: tuple[float, float] | None = None) -> Path:
    """Write `geojson_of(field, origin)` to `path`; returns the path."""
    path = Path(path)
    path.write_text(json.dumps(geojson_of(field, origin), indent=1) + "\n")
    return path

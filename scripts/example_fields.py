"""Write the example fields shipped in hemp_env/envs/data/fields/ (GeoJSON, WGS84).

Local polygons in metres (x east, y north) about an origin near Hlukhiv, Ukraine (51.68 N,
33.91 E, a hemp-growing district), each with its first vertex at the origin:

- rectangle: 100 m x 160 m (1.6 ha);
- trapezoid: an irregular convex field, 110 m along its south edge, slanted east and west ends;
- concave_edge: 110 m x 170 m whose south edge bends 8 m into the field at its middle (a
  mildly concave edge: one reflex vertex).

    python scripts/example_fields.py
"""

from __future__ import annotations

from hemp_env.envs.field.planning.boundary import FIELDS_DIR, field_from_points, write_geojson

ORIGIN = (33.91, 51.68)
"""(longitude, latitude) degrees of the fields' local frames."""
FIELDS = {
    "rectangle": [(0.0, 0.0), (100.0, 0.0), (100.0, 160.0), (0.0, 160.0)],
    "trapezoid": [(0.0, 0.0), (110.0, 0.0), (96.0, 165.0), (8.0, 172.0)],
    "concave_edge": [(0.0, 0.0), (55.0, 8.0), (110.0, 0.0), (110.0, 170.0), (0.0, 170.0)],
}


def main() -> None:
    FIELDS_DIR.mkdir(parents=True, exist_ok=True)
    for name, points in FIELDS.items():
        field = field_from_points(points, name, ORIGIN)
        print(write_geojson(field, FIELDS_DIR / f"{name}.geojson").name)


if __name__ == "__main__":
    main()

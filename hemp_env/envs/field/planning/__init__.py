"""Field geometry for a trailed aggregate with a right-offset header (host-side numpy).

Modules, each importing only those above it in this list: `polygon` (validation, inward offset,
point tests), `boundary` (`Field`: local polygon or GeoJSON in WGS84, the shipped fields),
`curves` (clothoid pieces), `turns` (limits from steering, CC turns, CSC and CCC turns),
`chain` (the kinematic trailed chain and the bodies' outlines), `passes` (strips and the
clockwise pattern round the land), `plan` (`plan_field`: headland, passes, turns, the path of C1
as a rows `Row` with segments and phases, the check of the whole aggregate). docs/field_planning.md.
"""

from hemp_env.envs.field.planning.boundary import (
           SHIPPED_FIELDS,
           Field,
           field_from_points,
           read_field,
           write_geojson,
)
from hemp_env.envs.field.planning.plan import (
           HEADLAND,
           PASS,
           FieldPlan,
           PlanOptions,
           headland_needed,
           plan_field,
           require_inside,
)

__all__ = ["HEADLAND", "PASS", "SHIPPED_FIELDS", "Field", "FieldPlan", "PlanOptions",
           "field_from_points", "headland_needed", "plan_field", "read_field",
           "require_inside", "write_geojson"]

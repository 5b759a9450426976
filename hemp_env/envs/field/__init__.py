"""HempHarvesterField-v2, a whole field: `planning` (host-side geometry: headland, passes,
headland turns, the path of C1; docs/field_planning.md), `params` (`FieldEnvParams`: the
planned route as one curved row, the pass tables), `outlines` (the bodies' outlines against
the field's polygons inside jit) and `core` (`FieldState`, `FIELD_CORE`)."""

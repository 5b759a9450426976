"""HempHarvesterCurved-v2, curved crop rows: `geometry` (rows sampled by arc length, the
built-ins, waypoint rows, `RowSet`), `row_files` (CSV and GeoJSON rows, the shipped examples),
`projection` (the Frenet projection and curvature preview inside jit), `params`
(`RowEnvParams`) and `core` (`RowState`, `CURVED_CORE`)."""

"""The field task's metrics (HempHarvesterField-v2 episodes of `agents.evaluation.rollout`).

Per pass the header worked (from its drop at the working edge to its lift):

- missed and double-cut area (m^2, and % of the pass's planned ground): measured on the ground
  (`hemp_env.envs.field.coverage`: the header bar swept while it is down, against the planned
  working area and the neighbours' real cut edges; a neighbour cut later counts with its
  planned strip), read when the header lifts;
- row-entry settling distance (m): from the header's drop to the first point from which the
  header stays within `SETTLE_TOLERANCE` (5 cm) of the pass line for `SETTLE_HOLD` m (the
  pass length where it never does; such passes are counted as `unsettled_passes`).

Per turn (between two passes of an episode): the turn time (s, header lifted to header down).
Per episode: the share (%) of its passes' planned ground missed and double cut at its end
(each pass against its neighbours' real cuts of the whole episode; for a whole-field run, the
field's), the on-plan floor (the missed + double-cut share of the same ground had each of its
passes been cut exactly on its plan, beside the same neighbours cut before the episode: what
no controller steering to the plan avoids, `on_plan_accounts`), its time (min), its turns, the
headland width used (the farthest any body reaches outside the working area, m), the smallest
clearance of any body to the boundary (m), and whether it completed (not terminated, its last
pass worked to the end). Terminations and their causes are the common metrics' (`terminated`,
`termination_causes`: corridor, jackknife, non_finite, boundary).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from agents.evaluation.rollout import EpisodeBatch

SETTLE_TOLERANCE = 0.05
"""Header error (m) within which the header counts as on the pass line."""
SETTLE_HOLD = 5.0
"""Distance (m) the header must stay within `SETTLE_TOLERANCE` to count as settled."""
FIELD_COLUMNS = (
    ("passes_worked", "passes", "{}"),
    ("missed_m2_per_pass", "missed (m^2/pass)", "{:.2f}"),
    ("missed_pct", "missed (%)", "{:.2f}"),
    ("double_cut_m2_per_pass", "double cut (m^2/pass)", "{:.2f}"),
    ("double_cut_pct", "double cut (%)", "{:.2f}"),
    ("episode_missed_pct", "episode missed (%)", "{:.2f}"),
    ("episode_double_cut_pct", "episode double cut (%)", "{:.2f}"),
    ("plan_floor_pct", "on-plan floor (%)", "{:.2f}"),
    ("episode_time_min", "time (min)", "{:.1f}"),
    ("turns", "turns", "{:.1f}"),
    ("settling_m", "settling (m)", "{:.1f}"),
    ("settling_p95_m", "settling p95 (m)", "{:.1f}"),
    ("unsettled_passes", "unsettled", "{}"),
    ("turn_time_s", "turn time (s)", "{:.1f}"),
    ("headland_used_m", "headland used (m)", "{:.1f}"),
    ("clearance_min_m", "min clearance (m)", "{:.2f}"),
    ("completed", "completed", "{}"),
    ("terminated", "terminated", "{}"),
)
"""(key, title, format) of the field metrics' table."""


def settling_distance(s: np.ndarray, error: np.ndarray, start: float) -> float:
    """Distance (m) from `start` to the first sample of a pass (arc lengths s (n,), header
    errors (n,)) from which |error| <= SETTLE_TOLERANCE for SETTLE_HOLD m; NaN if none."""
    ok = np.abs(error) <= SETTLE_TOLERANCE
    bad = np.flatnonzero(~ok)
    for j in np.flatnonzero(ok):
        later_bad = bad[bad > j]
        if s[-1] - s[j] < SETTLE_HOLD:
            return float("nan")
        if later_bad.size == 0 or s[later_bad[0]] - s[j] >= SETTLE_HOLD:
            return max(float(s[j] - start), 0.0)
    return float("nan")


def _accounts(params: Any, states: Any) -> np.ndarray:
    """(N, 5) `hemp_env.envs.field.core.episode_account` of each of the batched states."""
    import jax

    from hemp_env.envs.field.core import episode_account

    return np.asarray(jax.vmap(episode_account, in_axes=(None, 0))(params, states), np.float64)


def episode_accounts(batch: EpisodeBatch) -> np.ndarray:
    """(N, 5) each episode's ground account at its end (m^2: planned, covered, missed, double
    cut, headland cut; `hemp_env.envs.field.core.episode_account` of its last state)."""
    return _accounts(batch.params, batch.final_state)


def _own_rows(params: Any, final: Any) -> tuple[np.ndarray, np.ndarray]:
    """(own (N, S, 1) bool: the kept rows of the strips the episode's passes worked, safe
    (N, S) their strip indices, 0 for the empty rows) of the batched final states."""
    import jax

    from hemp_env.envs.field.core import phase_at, strip_orders

    order = np.asarray(strip_orders(params))
    strips = np.asarray(final.cuts.strip)
    safe = np.maximum(strips, 0)
    last = np.asarray(jax.vmap(lambda s, first: phase_at(params, s, first)[0])(
        final.s_header, final.start_pass))
    own = ((strips >= 0) & (order[safe] >= np.asarray(final.start_pass)[:, None])
           & (order[safe] <= last[:, None]))[..., None]
    return own, safe


def _with_own_cuts(params: Any, final: Any, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """`_accounts` of the final states with their cut sections set to lo, hi (N, S, K)."""
    import jax.numpy as jnp

    dtype = final.cuts.lo.dtype
    cuts = dataclasses.replace(final.cuts, lo=jnp.asarray(lo, dtype), hi=jnp.asarray(hi, dtype))
    return _accounts(params, dataclasses.replace(final, cuts=cuts))


def on_plan_accounts(batch: EpisodeBatch) -> np.ndarray:
    """(N, 5) each episode's ground account at its end (as `episode_accounts`) had every pass
    it worked been cut exactly on its planned ground, beside the same neighbours cut before
    the episode (their drawn edges): the account of a controller with no error of its own."""
    params, final = batch.params, batch.final_state
    stations = params.field.stations
    own, safe = _own_rows(params, final)
    return _with_own_cuts(
        params, final, np.where(own, np.asarray(stations.plan_lo)[safe], final.cuts.lo),
        np.where(own, np.asarray(stations.plan_hi)[safe], final.cuts.hi))


def _own_sections(batch: EpisodeBatch) -> tuple[np.ndarray, ...]:
    """(both (N, S, K) bool: the own passes' stations where the cut and the plan are non-empty,
    lo, hi, plan_lo, plan_hi (N, S, K) m) of the episodes' final cut sections."""
    from hemp_env.envs.field.coverage import EMPTY

    params, final = batch.params, batch.final_state
    stations = params.field.stations
    own, safe = _own_rows(params, final)
    lo, hi = np.asarray(final.cuts.lo, np.float64), np.asarray(final.cuts.hi, np.float64)
    p_lo = np.asarray(stations.plan_lo, np.float64)[safe]
    p_hi = np.asarray(stations.plan_hi, np.float64)[safe]
    both = own & (lo < 0.5 * EMPTY) & (hi > -0.5 * EMPTY) & (p_hi > p_lo)
    return both, lo, hi, p_lo, p_hi


def scaled_error_accounts(batch: EpisodeBatch, scale: float) -> np.ndarray:
    """(N, 5) each episode's ground account at its end (as `episode_accounts`) had each of its
    passes' cut edges deviated from the plan by `scale` (>= 0) times its own deviation, station
    by station (cut = plan + scale (cut - plan) where both the cut and the plan are non-empty;
    the other stations as cut), beside the same neighbours cut before the episode: 1 is the
    episode itself; 0 is the on-plan floor but for the stations where a pass cut nothing or
    nothing was planned. How the account grows with a controller's own error of the same
    shape."""
    if not scale >= 0.0:
        raise ValueError(f"scale must be >= 0, got {scale}")
    both, lo, hi, p_lo, p_hi = _own_sections(batch)
    return _with_own_cuts(batch.params, batch.final_state,
                          np.where(both, p_lo + scale * (lo - p_lo), lo),
                          np.where(both, p_hi + scale * (hi - p_hi), hi))


def edge_deviations(batch: EpisodeBatch) -> np.ndarray:
    """(M,) m: the deviations from the plan (cut minus plan, + right) of both cut edges of the
    episodes' passes at the stations where the planned ground is the strip's full width and
    the pass cut at least half of it: a pass's own edge error along its body, without the
    slanted ends."""
    both, lo, hi, p_lo, p_hi = _own_sections(batch)
    stations = batch.params.field.stations
    width = float(np.max(np.asarray(stations.plan_hi) - np.asarray(stations.plan_lo)))
    body = both & (p_hi - p_lo > 0.99 * width) & (hi - lo > 0.5 * width)
    return np.concatenate([(lo - p_lo)[body], (hi - p_hi)[body]])


def field_episode_metrics(batch: EpisodeBatch) -> dict[str, list[Any]]:
    """Per episode: lists of the passes' values (pass index, missed, double cut (m^2 and %),
    settling (m)), the turn times (s), the episode's missed and double-cut share (%), its
    on-plan floor (%), time (min), headland used (m), min clearance (m), completed."""
    f = batch.params.field
    start = np.asarray(f.header_start)
    dt = float(batch.env_params.ctrl_dt)
    x = batch.extra
    ground, floor = episode_accounts(batch), on_plan_accounts(batch)
    out: dict[str, list[Any]] = {k: [] for k in (
        "passes", "missed_m2", "missed_pct", "double_cut_m2", "double_cut_pct", "settling_m",
        "turn_time_s", "episode_missed_pct", "episode_double_cut_pct", "plan_floor_pct",
        "episode_time_min",
        "headland_used_m", "clearance_min_m", "completed")}
    for i in range(batch.n_episodes):
        n = int(batch.length[i])
        phase, index = x["phase"][i, :n + 1], x["pass_index"][i, :n + 1].astype(int)
        passes, values, spans = [], {k: [] for k in ("m", "mp", "d", "dp", "s")}, []
        for k in sorted(set(index[phase == 0.0].tolist())):
            on = np.flatnonzero((index == k) & (phase == 0.0))
            t0, t1 = int(on[0]), int(on[-1])
            if t1 >= n:  # the episode ended on this pass: not worked to its end
                continue
            area = float(x["pass_area"][i, t1 + 1])
            missed, double = float(x["missed"][i, t1 + 1]), float(x["overlap"][i, t1 + 1])
            settle = settling_distance(batch.x1[i, t0:t1 + 1], batch.header_error[i, t0:t1 + 1],
                                       float(start[k]))
            passes.append(k)
            spans.append((t0, t1))
            values["m"].append(missed)
            values["mp"].append(100.0 * missed / area)
            values["d"].append(double)
            values["dp"].append(100.0 * double / area)
            values["s"].append(settle)
        out["passes"].append(passes)
        out["missed_m2"].append(values["m"])
        out["missed_pct"].append(values["mp"])
        out["double_cut_m2"].append(values["d"])
        out["double_cut_pct"].append(values["dp"])
        out["settling_m"].append(values["s"])
        out["turn_time_s"].append([(b[0] - a[1]) * dt for a, b in zip(spans[:-1], spans[1:],
                                                                        strict=True)])
        total = max(float(ground[i, 0]), 1e-12)
        out["episode_missed_pct"].append(100.0 * float(ground[i, 2]) / total)
        out["episode_double_cut_pct"].append(100.0 * float(ground[i, 3]) / total)
        out["plan_floor_pct"].append(100.0 * float(floor[i, 2] + floor[i, 3])
                                     / max(float(floor[i, 0]), 1e-12))
        out["episode_time_min"].append(n * dt / 60.0)
        out["headland_used_m"].append(float(np.max(x["excursion"][i, :n + 1])))
        out["clearance_min_m"].append(float(np.min(x["clearance"][i, :n + 1])))
        last = index[0] + f.passes - 1 if f.passes else f.pass_count - 1
        out["completed"].append(bool(not batch.terminated[i] and passes
                                     and passes[-1] == last))
    return out


def _flat(lists: list[list[float]]) -> np.ndarray:
    return np.asarray([v for values in lists for v in values], np.float64)


def field_policy_metrics(batch: EpisodeBatch) -> dict[str, Any]:
    """The `FIELD_COLUMNS` of one policy's field episodes (means over the passes worked;
    settling counts an unsettled pass as its length)."""
    per = field_episode_metrics(batch)
    f = batch.params.field
    lengths = np.asarray(f.header_end) - np.asarray(f.header_start)
    settle = _flat(per["settling_m"])
    worked = np.asarray([k for ks in per["passes"] for k in ks], np.int64)
    unsettled = np.isnan(settle)
    settle = np.where(unsettled, lengths[worked] if worked.size else settle, settle)
    turns = _flat(per["turn_time_s"])

    def mean(values: np.ndarray) -> float:
        return float(np.mean(values)) if values.size else float("nan")

    return {
        "passes_worked": int(worked.size),
        "missed_m2_per_pass": mean(_flat(per["missed_m2"])),
        "missed_pct": mean(_flat(per["missed_pct"])),
        "double_cut_m2_per_pass": mean(_flat(per["double_cut_m2"])),
        "double_cut_pct": mean(_flat(per["double_cut_pct"])),
        "settling_m": mean(settle),
        "settling_p95_m": float(np.percentile(settle, 95)) if settle.size else float("nan"),
        "unsettled_passes": int(np.sum(unsettled)),
        "turn_time_s": mean(turns),
        "episode_missed_pct": mean(np.asarray(per["episode_missed_pct"])),
        "episode_double_cut_pct": mean(np.asarray(per["episode_double_cut_pct"])),
        "plan_floor_pct": mean(np.asarray(per["plan_floor_pct"])),
        "episode_time_min": mean(np.asarray(per["episode_time_min"])),
        "turns": mean(np.asarray([len(t) for t in per["turn_time_s"]], np.float64)),
        "terminated": int(np.sum(batch.terminated)),
        "headland_used_m": float(np.max(per["headland_used_m"])),
        "clearance_min_m": float(np.min(per["clearance_min_m"])),
        "completed": int(np.sum(per["completed"])),
        "field_episodes": per,
    }


def field_task_table(metrics: dict[str, dict[str, Any]]) -> str:
    """The field metrics of every policy as a Markdown table."""
    rows = ["| policy | " + " | ".join(title for _, title, _ in FIELD_COLUMNS) + " |",
            "|---|" + "---|" * len(FIELD_COLUMNS)]
    for name, m in metrics.items():
        rows.append(f"| {name} | " + " | ".join(fmt.format(m[key])
                                               for key, _, fmt in FIELD_COLUMNS) + " |")
    return "\n".join(rows)

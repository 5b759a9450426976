"""Coverage measured on the ground: the header bar swept while it is down, per station of each
strip, against the planned working area and the neighbours' real edges.

The field's strips are parallel to the first pass's header line F (a `Row`; the strip frame):
a ground point is (u, v), u the arc length along F of the normal through it, v its distance
to the right of F along that normal; strip j's centre (its pass's header line) lies at
v = j B. Every strip is sampled at the same stations u_k = u0 + k `spacing` (k < K); per
station the env keeps the interval [lo, hi] of v its strip's pass has cut (the hull of what
the bar swept across that station line; empty: lo = +`EMPTY`, hi = -`EMPTY`).

Each step while the header is down (its centre's route arc length within the pass's work span,
the step clipped to the span's ends) the bar (the header's width B across the harvester's axis,
centred on the header point) sweeps the quadrilateral from its last position to its new one;
`sweep` adds that quadrilateral's section to the stations it crosses. A bar end's (u, v) comes
from its offset to the route at the header (`strip_coordinates`: first order in the route's
curvature, exact on straight passes).

The account of a strip j over the stations counted (`strip_account`), all areas m^2:

- planned ground P_j: strip j's width B intersected with the working area (per station);
- covered: P_j cut by its own pass;
- missed: P_j cut by neither its own pass nor a neighbour, each neighbour (strips j - 1, j + 1)
  counted with its real cut where it has been cut (before the episode: `previous_pass_cuts`;
  in the episode: what its pass cut) and with its planned strip where it is cut later;
- double cut: what its own pass cut of working ground cut before it: a neighbour's real cut
  made earlier in the work order (each piece of ground cut twice is counted once, by the later
  pass);
- headland cut: what its own pass cut outside the working area (the headland, cut before the
  passes: where a strip meets the headland at a slant, the plan's drop and lift of the header
  re-cut it whatever the steering).

A station's section is the hull of what crossed it: a station cut twice with a gap between
counts the gap as cut (the passes of a plan cross each station once).
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env._pytree import pytree_dataclass
from hemp_env.envs.curved import geometry

STATION_SPACING = 0.25
"""Spacing (m) of the coverage stations along the strips."""
EMPTY = 1.0e6
"""Sentinel (m) of an empty section: lo = +EMPTY, hi = -EMPTY."""
CUT_DTYPE = jnp.float32
"""dtype of the cut sections kept per env (float32 resolves 8 um at 64 m: the state stays
small)."""
STATION_MARGIN = 3.0
"""Stations (m) kept beyond the working area's ends along the strips."""
PREVIOUS_PASS_ERROR = 0.03
"""Standard deviation (m) of a previous pass's header error along its strip (estimate: a
GNSS-guided pass, the order of the project's classical controllers' header error)."""
PREVIOUS_PASS_CORRELATION = 10.0
"""Distance (m) between the independent draws of a previous pass's header error, linearly
interpolated between (its correlation falls to 0 at twice this; estimate: the header's
settling distance after a disturbance)."""
PREVIOUS_DRAW = 0x70726576
"""`fold_in` tag of the reset key that draws the previous passes' cuts."""


@pytree_dataclass(meta=("spacing", "window"))
class StationTables:
    """The strip frame of a planned field (module docstring): u0 (m, station 0's u), for each
    pass i (P,): pass_strip (its strip j), pass_sign (+1 along F, -1 against it),
    pass_route_s (P, K) the route arc length (m) of its strip's station points; for each
    strip j (J,): strip_v (m, its centre's v), strip_pass (the pass that cuts it, -1 none),
    plan_lo, plan_hi (J, K) its planned ground's section (m of v, empty as `EMPTY`); origin,
    normal (K, 2): each station's point on F and F's right normal there (m, world: the station
    line is origin + v normal); spacing (m); window (stations one step's sweep may reach).
    Integer tables are stored as floats (the field tables' dtype)."""

    u0: Any
    pass_strip: Any
    pass_sign: Any
    pass_route_s: Any
    strip_v: Any
    strip_pass: Any
    plan_lo: Any
    plan_hi: Any
    origin: Any = None
    normal: Any = None
    spacing: float = STATION_SPACING
    window: int = 16

    @property
    def shape(self) -> tuple[int, int]:
        """(J strips, K stations)."""
        return tuple(np.shape(self.plan_lo))


# ---------------------------------------------------------------------------- host: the tables
def _frame(line: geometry.Row, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (K, 2), unit tangents (K, 2), right normals (K, 2)) of `line` at arc lengths u."""
    s = np.asarray(line.s)
    xy = np.stack([np.interp(u, s, np.asarray(line.xy)[:, i]) for i in range(2)], axis=1)
    heading = np.interp(u, s, np.asarray(line.heading))
    tangent = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    return xy, tangent, np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)


def _project_on(line: geometry.Row, points: np.ndarray) -> np.ndarray:
    """Arc lengths (n,) on `line` of the feet of `points` (n, 2) (nearest sample, refined along
    its tangent)."""
    xy, heading, s = np.asarray(line.xy), np.asarray(line.heading), np.asarray(line.s)
    out = np.empty(len(points))
    for start in range(0, len(points), 256):
        chunk = points[start:start + 256]
        d2 = np.sum((chunk[:, None, :] - xy[None, :, :]) ** 2, axis=2)
        n = np.argmin(d2, axis=1)
        t = np.stack([np.cos(heading[n]), np.sin(heading[n])], axis=1)
        out[start:start + 256] = s[n] + np.sum((chunk - xy[n]) * t, axis=1)
    return out


def _sections(polygon: np.ndarray, origin: np.ndarray, tangent: np.ndarray,
              normal: np.ndarray, low: float, high: float) -> tuple[float, float]:
    """Hull (lo, hi) of the polygon's section with the line origin + v normal, within
    [low, high] (m of v); (EMPTY, -EMPTY) if none."""
    along = (polygon - origin) @ tangent
    across = (polygon - origin) @ normal
    nxt_a, nxt_c = np.roll(along, -1), np.roll(across, -1)
    crossing = (along > 0) != (nxt_a > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = across + (0 - along) / (nxt_a - along) * (nxt_c - across)
    v = np.sort(v[crossing])
    pieces = [(max(a, low), min(b, high)) for a, b in zip(v[0::2], v[1::2], strict=False)]
    pieces = [(a, b) for a, b in pieces if b > a]
    if not pieces:
        return EMPTY, -EMPTY
    return min(a for a, _ in pieces), max(b for _, b in pieces)


def station_tables(passes: list[Any], working_area: np.ndarray, header_start: np.ndarray,
                   width: float, spacing: float = STATION_SPACING,
                   max_step: float = 1.0) -> StationTables:
    """The `StationTables` of planned `passes` (`planning.Pass`, in work order) over the
    working area (M, 2) with the route's `header_start` (P,) (m), the working width (m) and
    the largest header travel of one step `max_step` (m, sets the window)."""
    first = next(p for p in passes if p.strip == 0)
    line = first.header
    ends = [first.header.xy[0]]
    reach = []
    for p in passes:
        s = np.asarray(p.header.s)
        for w in p.work:
            ends.append(np.array([np.interp(w, s, np.asarray(p.header.xy)[:, i])
                                  for i in range(2)]))
    reach = _project_on(line, np.asarray(ends[1:]))
    u0 = float(np.min(reach)) - STATION_MARGIN
    count = int(math.ceil((float(np.max(reach)) + STATION_MARGIN - u0) / spacing)) + 1
    u = u0 + spacing * np.arange(count)
    origin, tangent, normal = _frame(line, u)
    strips = 1 + max(p.strip for p in passes)
    strip_v = width * np.arange(strips, dtype=np.float64)
    plan_lo = np.full((strips, count), EMPTY)
    plan_hi = np.full((strips, count), -EMPTY)
    for j in range(strips):
        for k in range(count):
            plan_lo[j, k], plan_hi[j, k] = _sections(
                np.asarray(working_area), origin[k], tangent[k], normal[k],
                strip_v[j] - 0.5 * width, strip_v[j] + 0.5 * width)
    strip_pass = np.full(strips, -1.0)
    route_s = np.empty((len(passes), count))
    for i, p in enumerate(passes):
        strip_pass[p.strip] = i
        points = origin + strip_v[p.strip] * normal
        h = _project_on(p.header, points)
        route_s[i] = header_start[i] + (h - p.work[0])
    window = int(math.ceil((width * math.sin(0.6) + max_step) / spacing)) + 3
    return StationTables(np.asarray(u0), np.array([p.strip for p in passes], np.float64),
                         np.array([p.direction for p in passes], np.float64), route_s,
                         strip_v, strip_pass, plan_lo, plan_hi, origin, normal, float(spacing),
                         window)


# ---------------------------------------------------------------------------- jit: the sweep
def route_frame(rows: Any, s: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(point (2,), heading (rad)) of the route (row 0 of `rows`) at arc length s (m)."""
    spacing = rows.s[1] - rows.s[0]
    k = jnp.clip(jnp.floor(s / spacing).astype(jnp.int32), 0, rows.s.shape[0] - 2)
    w = s / spacing - k
    point = (1 - w) * rows.xy[0, k] + w * rows.xy[0, k + 1]
    heading = (1 - w) * rows.heading[0, k] + w * rows.heading[0, k + 1]
    return point, heading


def strip_coordinates(st: StationTables, i: jax.Array, rows: Any, s: jax.Array,
                      points: jax.Array) -> jax.Array:
    """(u, v) (n, 2) in the strip frame of world `points` (n, 2) near pass i's line, from their
    offsets to the route at arc length s (m)."""
    origin, heading = route_frame(rows, s)
    t = jnp.stack([jnp.cos(heading), jnp.sin(heading)])
    n = jnp.stack([-t[1], t[0]])
    along = s + (points - origin) @ t
    left = (points - origin) @ n
    sign = st.pass_sign[i]
    table = sign * st.pass_route_s[i]
    k = jnp.arange(table.shape[0], dtype=table.dtype)
    index = jnp.interp(sign * along, table, k, left=None, right=None)
    # beyond the table: continue at the spacing (interp holds the end values)
    lo_gap = jnp.minimum(sign * along - table[0], 0.0) / st.spacing
    hi_gap = jnp.maximum(sign * along - table[-1], 0.0) / st.spacing
    u = st.u0 + st.spacing * (index + lo_gap + hi_gap)
    v = st.strip_v[st.pass_strip[i].astype(jnp.int32)] - sign * left
    return jnp.stack([u, v], axis=1)


def bar_ends(width: jax.Array, header: jax.Array, axis_heading: jax.Array) -> jax.Array:
    """World (2, 2) of the header bar's left and right ends: `width` m across the harvester's
    axis (heading rad), centred on the header point (2,)."""
    left = jnp.stack([-jnp.sin(axis_heading), jnp.cos(axis_heading)])
    return jnp.stack([header + 0.5 * width * left, header - 0.5 * width * left])


def quad_sections(st: StationTables, quad: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(first station index k0, lo, hi (window,)) of the quadrilateral `quad` (4, 2) of (u, v)
    corners in order: its hull's section with each station line of the window from k0."""
    count = st.plan_lo.shape[1]
    k0 = jnp.floor((jnp.min(quad[:, 0]) - st.u0) / st.spacing).astype(jnp.int32)
    k0 = jnp.clip(k0, 0, count - st.window)
    u = st.u0 + st.spacing * (k0 + jnp.arange(st.window, dtype=quad.dtype))
    p, q = quad, jnp.roll(quad, -1, axis=0)
    du = q[:, 0] - p[:, 0]
    safe = jnp.where(du == 0.0, 1.0, du)
    t = (u[:, None] - p[None, :, 0]) / safe[None, :]
    hit = (t >= 0.0) & (t <= 1.0) & (du != 0.0)[None, :]
    v = p[None, :, 1] + t * (q[:, 1] - p[:, 1])[None, :]
    lo = jnp.min(jnp.where(hit, v, EMPTY), axis=1)
    hi = jnp.max(jnp.where(hit, v, -EMPTY), axis=1)
    return k0, lo, hi


def sweep(st: StationTables, cut_lo: jax.Array, cut_hi: jax.Array, strip: jax.Array,
          old: jax.Array, new: jax.Array, active: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(cut_lo, cut_hi) (S, K) with the bar's sweep from `old` to `new` ((2, 2) (u, v) of its
    left and right ends) added to row `strip`'s stations where `active`."""
    quad = jnp.stack([old[0], old[1], new[1], new[0]])
    strip = jnp.asarray(strip, jnp.int32)
    k0, lo, hi = quad_sections(st, quad)
    row_lo = jax.lax.dynamic_slice(cut_lo[strip], (k0,), (st.window,))
    row_hi = jax.lax.dynamic_slice(cut_hi[strip], (k0,), (st.window,))
    row_lo = jnp.where(active, jnp.minimum(row_lo, lo.astype(row_lo.dtype)), row_lo)
    row_hi = jnp.where(active, jnp.maximum(row_hi, hi.astype(row_hi.dtype)), row_hi)
    return (jax.lax.dynamic_update_slice(cut_lo, row_lo[None], (strip, k0)),
            jax.lax.dynamic_update_slice(cut_hi, row_hi[None], (strip, k0)))


# ---------------------------------------------------------------------------- jit: the account
def _length(lo: jax.Array, hi: jax.Array) -> jax.Array:
    return jnp.maximum(hi - lo, 0.0)


def _common(a_lo, a_hi, b_lo, b_hi) -> jax.Array:
    return jnp.maximum(jnp.minimum(a_hi, b_hi) - jnp.maximum(a_lo, b_lo), 0.0)


def strip_account(st: StationTables, j: jax.Array, cut_lo: jax.Array, cut_hi: jax.Array,
                  counted: jax.Array, real: jax.Array, earlier: jax.Array
                  ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
    """(planned, covered, missed, double cut, headland cut) area (m^2) of strip j over the
    stations `counted` (K,) bool: the sums of `station_account`."""
    return tuple(jnp.sum(a) for a in station_account(st, j, cut_lo, cut_hi, counted, real,
                                                     earlier))


def station_account(st: StationTables, j: jax.Array, cut_lo: jax.Array, cut_hi: jax.Array,
                    counted: jax.Array, real: jax.Array, earlier: jax.Array
                    ) -> tuple[jax.Array, ...]:
    """(planned, covered, missed, double cut, headland cut) (K,) area (m^2) of each station of
    strip j (its section's length times the spacing; 0 where not `counted` (K,) bool), the
    module docstring's account. cut_lo, cut_hi (3, K): the cut sections of strips j - 1, j,
    j + 1 (empty where a strip has none); real (2, K) bool: the left (j - 1) and right (j + 1)
    neighbour's station holds its real cut (else its plan); earlier (2, K) bool: that real
    cut was made before strip j's."""
    strips = st.plan_lo.shape[0]
    jl, jr = jnp.maximum(j - 1, 0), jnp.minimum(j + 1, strips - 1)
    has_l, has_r = j > 0, j < strips - 1
    c_lo, c_hi = cut_lo[1], cut_hi[1]
    p_lo, p_hi = st.plan_lo[j], st.plan_hi[j]
    pl_lo = jnp.where(has_l, st.plan_lo[jl], EMPTY)
    pl_hi = jnp.where(has_l, st.plan_hi[jl], -EMPTY)
    pr_lo = jnp.where(has_r, st.plan_lo[jr], EMPTY)
    pr_hi = jnp.where(has_r, st.plan_hi[jr], -EMPTY)
    l_hi = jnp.where(has_l, cut_hi[0], -EMPTY)
    r_lo = jnp.where(has_r, cut_lo[2], EMPTY)
    planned = _length(p_lo, p_hi)
    covered = _common(c_lo, c_hi, p_lo, p_hi)
    # missed: the part of P_j no neighbour covers, less what the own pass cut of it
    left_edge = jnp.where(real[0], l_hi, pl_hi)
    right_edge = jnp.where(real[1], r_lo, pr_lo)
    g_lo, g_hi = jnp.maximum(p_lo, left_edge), jnp.minimum(p_hi, right_edge)
    missed = _length(g_lo, g_hi) - _common(g_lo, g_hi, c_lo, c_hi)
    # double cut: the own cut on working ground cut before it (earlier neighbours' real cuts);
    # the own cut outside the working area (the headland, cut before the passes) apart
    hull_lo = jnp.minimum(jnp.minimum(pl_lo, p_lo), pr_lo)
    hull_hi = jnp.maximum(jnp.maximum(pl_hi, p_hi), pr_hi)
    before_l = jnp.where(real[0] & earlier[0], jnp.minimum(l_hi, p_hi), -EMPTY)
    before_r = jnp.where(real[1] & earlier[1], jnp.maximum(r_lo, p_lo), EMPTY)
    double = (_common(c_lo, c_hi, hull_lo, before_l) + _common(c_lo, c_hi, before_r, hull_hi))
    inside = _common(c_lo, c_hi, hull_lo, hull_hi)
    double = jnp.minimum(double, inside)
    headland = _length(c_lo, c_hi) - inside
    w = counted * st.spacing
    return w * planned, w * covered, w * missed, w * double, w * headland


def previous_pass_cuts(key: jax.Array, st: StationTables, strips: jax.Array,
                       before: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(cut_lo, cut_hi) (n, K) of the strips (n,) int: for those `before` (n,) bool (cut before
    the episode) the drawn model of a previous pass, its planned ground shifted by a header
    error e(u) (independent normal draws every `PREVIOUS_PASS_CORRELATION` m along the strip,
    from a drawn offset, linearly interpolated between, of standard deviation
    `PREVIOUS_PASS_ERROR` averaged along the strip: sqrt(3/2) that at the draws), each strip
    its own draw of `key` (whatever the strips asked with it); empty for the others."""
    count = st.plan_lo.shape[1]
    dtype = st.plan_lo.dtype
    span = PREVIOUS_PASS_CORRELATION
    knots = int(math.ceil(count * st.spacing / span)) + 2
    position = st.spacing * jnp.arange(count, dtype=dtype) / span

    def one(strip, filled):
        k_value, k_offset = jax.random.split(jax.random.fold_in(key, strip))
        values = PREVIOUS_PASS_ERROR * math.sqrt(1.5) * jax.random.normal(k_value, (knots,),
                                                                          dtype)
        at = position + jax.random.uniform(k_offset, (), dtype)
        k = jnp.floor(at).astype(jnp.int32)
        t = at - k
        error = (1 - t) * values[k] + t * values[k + 1]
        j = jnp.clip(strip, 0, st.plan_lo.shape[0] - 1)
        fill = filled & (strip >= 0) & (st.plan_hi[j] > st.plan_lo[j])
        return (jnp.where(fill, st.plan_lo[j] + error, EMPTY).astype(CUT_DTYPE),
                jnp.where(fill, st.plan_hi[j] + error, -EMPTY).astype(CUT_DTYPE))

    return jax.vmap(one)(strips, before)


@pytree_dataclass()
class Cuts:
    """The cut ground an env keeps: strip (S,) int32, the strip each row holds (-1: none),
    lo, hi (S, K) `CUT_DTYPE` m, the rows' cut sections (empty as `EMPTY`). An episode of
    n passes keeps its passes' strips and their neighbours (S = 3 n), a whole-field run
    every strip."""

    strip: jax.Array
    lo: jax.Array
    hi: jax.Array


def episode_strips(st: StationTables, first: jax.Array, span: int | None) -> jax.Array:
    """(S,) int32 the strips an episode keeps: for `span` passes from pass `first` their
    strips and the strips either side, each once (-1 for the repeats and the strips beyond
    the field; S = 3 span); for span None (the whole field) every strip."""
    strips = st.plan_lo.shape[0]
    if span is None:
        return jnp.arange(strips, dtype=jnp.int32)
    own = st.pass_strip[first + jnp.arange(span)].astype(jnp.int32)
    wanted = jnp.sort(jnp.concatenate([own - 1, own, own + 1]))
    repeat = jnp.concatenate([jnp.zeros(1, bool), wanted[1:] == wanted[:-1]])
    return jnp.where(repeat | (wanted < 0) | (wanted >= strips), -1, wanted)


def row_of(cuts: Cuts, strips: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(row (n,) int32, kept (n,) bool) of the strips (n,) in `cuts` (row 0 where not kept)."""
    match = cuts.strip[None, :] == strips[:, None]
    return jnp.argmax(match, axis=1).astype(jnp.int32), jnp.any(match, axis=1) & (strips >= 0)


def cut_rows(cuts: Cuts, strips: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(lo, hi) (n, K) the cut sections of the strips (n,) (empty where not kept)."""
    row, kept = row_of(cuts, strips)
    return (jnp.where(kept[:, None], cuts.lo[row], EMPTY),
            jnp.where(kept[:, None], cuts.hi[row], -EMPTY))

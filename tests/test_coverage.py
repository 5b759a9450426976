"""Coverage measured on the ground (hemp_env.envs.field.coverage): the account on hand cases,
the sweep of a bar, the drawn previous passes, the edge sensor, and the env's account of whole
episodes against an exact polygon computation (shapely: the union of the swept header bar,
intersected with each pass's planned strip) on random fields, in both guidance modes."""

from __future__ import annotations

import dataclasses
import functools
from types import SimpleNamespace

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from shapely.geometry import Polygon
from shapely.ops import unary_union

import hemp_env  # noqa: F401 - registers the ids
from agents.evaluation.field_metrics import (
    edge_deviations,
    episode_accounts,
    on_plan_accounts,
    scaled_error_accounts,
)
from agents.evaluation.policies import make_baseline
from agents.evaluation.rollout import run_episodes
from hemp_env.envs.field import core as field_core
from hemp_env.envs.field import coverage
from hemp_env.envs.field.params import field_plan, make_field_env_params

B = 1.9
"""Working width (m) of the hand cases (the default aggregate's)."""


def hand_tables(strips: int = 3, count: int = 41, spacing: float = 0.25
                ) -> coverage.StationTables:
    """Straight strips of width B, planned over every station, passes in strip order along F."""
    v = B * np.arange(strips, dtype=np.float64)
    lo = np.repeat((v - B / 2)[:, None], count, axis=1)
    s = np.arange(count) * spacing
    return coverage.StationTables(
        jnp.asarray(0.0), jnp.arange(strips, dtype=jnp.float64), jnp.ones(strips),
        jnp.asarray(np.repeat(s[None], strips, axis=0)), jnp.asarray(v),
        jnp.arange(strips, dtype=jnp.float64), jnp.asarray(lo), jnp.asarray(lo + B),
        spacing, 16)


@pytest.mark.parametrize("shift, expected", [
    (-0.1, (18.0, 1.0, 1.0, 0.0)),  # 10 cm to the pass's left: into the cut strip, a gap right
    (0.2, (17.0, 2.0, 0.0, 0.0)),   # 20 cm right: a gap to the cut strip, the right one later
    (0.0, (19.0, 0.0, 0.0, 0.0)),
    (-3.0, (0.0, 19.0, 8.0, 11.0)),  # off the strip: 0.8 m recut of strip 0, 1.1 m beyond it
])
def test_account_of_a_shifted_cut_on_hand_cases(shift, expected):
    """Strip 1 between strip 0 (cut before, exactly on its plan) and strip 2 (cut later): its
    pass's cut shifted `shift` m in v over 10 m of stations (40 spacings + the last station,
    10.25 m counted): covered, missed and double cut are B - |e|, |e| and the overlap with
    strip 0, times the length; what it cuts beyond the working area is headland cut."""
    st = hand_tables()
    cut_lo = st.plan_lo.at[2].set(coverage.EMPTY).at[1].add(shift)
    cut_hi = st.plan_hi.at[2].set(-coverage.EMPTY).at[1].add(shift)
    count = st.plan_lo.shape[1]
    cuts = coverage.Cuts(jnp.arange(3, dtype=jnp.int32), cut_lo, cut_hi)
    rows = coverage.cut_rows(cuts, jnp.array([0, 1, 2]))
    counted = jnp.ones(count, bool)
    real = jnp.stack([jnp.ones(count, bool), jnp.zeros(count, bool)])
    earlier = jnp.stack([jnp.ones(count, bool), jnp.zeros(count, bool)])
    planned, covered, missed, double, headland = coverage.strip_account(
        st, jnp.asarray(1), *rows, counted, real, earlier)
    length = count * st.spacing
    np.testing.assert_allclose([float(v) for v in (planned, covered, missed, double, headland)],
                               [19.0 * length / 10.0] + [e * length / 10.0 for e in expected],
                               atol=1e-9)


def test_sweep_of_a_straight_bar_is_its_rectangle():
    """A bar across the strips from u = 1.0 m to u = 3.0 m cuts [-B/2, B/2] at the 9 stations
    between (both ends included) and nothing elsewhere; a second sweep widens the hull."""
    st = hand_tables()
    empty = jnp.full(st.plan_lo.shape, coverage.EMPTY)
    old = jnp.array([[1.0, -B / 2], [1.0, B / 2]])
    new = jnp.array([[3.0, -B / 2], [3.0, B / 2]])
    lo, hi = coverage.sweep(st, empty, -empty, jnp.asarray(0), old, new, jnp.asarray(True))
    u = st.spacing * np.arange(st.plan_lo.shape[1])
    inside = (u >= 1.0 - 1e-12) & (u <= 3.0 + 1e-12)
    assert inside.sum() == 9
    np.testing.assert_allclose(np.asarray(lo[0])[inside], -B / 2)
    np.testing.assert_allclose(np.asarray(hi[0])[inside], B / 2)
    assert np.all(np.asarray(lo[0])[~inside] == coverage.EMPTY)
    assert np.all(np.asarray(lo[1:]) == coverage.EMPTY)
    lo2, hi2 = coverage.sweep(st, lo, hi, jnp.asarray(0), old + jnp.array([0.0, 0.5]),
                              new + jnp.array([0.0, 0.5]), jnp.asarray(True))
    np.testing.assert_allclose(np.asarray(hi2[0])[inside], B / 2 + 0.5)
    np.testing.assert_allclose(np.asarray(lo2[0])[inside], -B / 2)
    unchanged = coverage.sweep(st, lo, hi, jnp.asarray(0), old, new, jnp.asarray(False))
    assert np.array_equal(np.asarray(unchanged[0]), np.asarray(lo))


def test_previous_passes_are_drawn_with_the_documented_statistics():
    """The drawn previous pass shifts its planned strip rigidly by e(u): mean 0, standard
    deviation `PREVIOUS_PASS_ERROR`, correlated over a quarter of `PREVIOUS_PASS_CORRELATION`
    and not at twice it (over 400 strips, within sampling error); only the strips cut before
    are filled; the same key draws the same cuts for a strip."""
    st = hand_tables(strips=400, count=801)
    before = jnp.arange(400) < 399
    key = jax.random.key(5)
    strips = jnp.arange(400, dtype=jnp.int32)
    lo, hi = coverage.previous_pass_cuts(key, st, strips, before)
    error = np.asarray(lo - st.plan_lo)[:399]
    np.testing.assert_allclose(np.asarray(hi - lo)[:399], B, atol=1e-4)  # float32 at 760 m
    assert np.all(np.asarray(lo[399]) == coverage.EMPTY)
    assert abs(error.mean()) < 0.1 * coverage.PREVIOUS_PASS_ERROR
    np.testing.assert_allclose(error.std(), coverage.PREVIOUS_PASS_ERROR, rtol=0.1)
    # correlated within the draws' spacing, independent beyond twice it
    lag = int(round(coverage.PREVIOUS_PASS_CORRELATION / st.spacing))
    rho = [np.mean(error[:, :-k] * error[:, k:]) / error.var() for k in (lag // 4, 2 * lag)]
    assert rho[0] > 0.7 and abs(rho[1]) < 0.1, rho
    # a strip's draw does not depend on which strips are asked with it
    again = coverage.previous_pass_cuts(key, st, strips[::-1], before[::-1])
    assert np.array_equal(np.asarray(again[0])[::-1], np.asarray(lo))


def test_edge_error_follows_the_neighbours_real_edge():
    """The edge sensor's error equals the header error where the cut edge on the pass's left
    is where it was planned, moves with the edge where it is not, and falls back to the
    plan where that strip has no cut (a gap)."""
    params = make_field_env_params("rectangle", passes=2, start_pass=2)
    st = params.field.stations
    index = jnp.asarray(2)  # strip 1, along F: its left neighbour is strip 0 (pass 0)
    j = int(st.pass_strip[2])
    assert j == 1 and int(st.pass_sign[2]) == 1
    u = float(st.u0) + 40.0
    strips = jnp.arange(st.plan_lo.shape[0], dtype=jnp.int32)
    lo, hi = st.plan_lo, st.plan_hi
    header_error = jnp.asarray(0.02)

    def edge(lo, hi):
        cuts = coverage.Cuts(strips, lo, hi)
        return float(field_core.edge_error(params, cuts, index, jnp.asarray(u), header_error))

    np.testing.assert_allclose(edge(lo, hi), 0.02, atol=1e-9)
    # the edge 5 cm further right (into this strip): the header is 5 cm more to its left
    np.testing.assert_allclose(edge(lo, hi.at[0].add(0.05)), 0.02 + 0.05, atol=1e-9)
    np.testing.assert_allclose(edge(lo, hi.at[0].set(-coverage.EMPTY)), 0.02, atol=1e-9)


def test_edge_guidance_through_gymnasium_and_bad_modes():
    env = gym.make("hemp_env:HempHarvesterField-v2", field="rectangle", guidance="edge",
                   start_pass=0, passes=1)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, _, terminated, truncated, info = env.step(np.zeros(1, np.float32))
    assert np.all(np.isfinite(obs)) and "pass_headland_cut" in info
    with pytest.raises(ValueError, match="guidance must be one of"):
        make_field_env_params("rectangle", guidance="lidar")
    with pytest.raises(ValueError, match="edge_noise must be >= 0"):
        make_field_env_params("rectangle", edge_noise=-1.0)


# ---------------------------------------------------------------------------- exact reference
def swept_union(bar_left: np.ndarray, bar_right: np.ndarray, s: np.ndarray, start: float,
                end: float):
    """The union (shapely) of the bar's quadrilaterals from step to step (ends (n, 2) world,
    the header's arc length s (n,)), each step clipped to the header's span [start, end]."""
    quads = []
    for t in range(len(s) - 1):
        s0, s1 = s[t], s[t + 1]
        if s1 <= s0:
            continue
        f0, f1 = np.clip(((start - s0) / (s1 - s0), (end - s0) / (s1 - s0)), 0.0, 1.0)
        if f1 <= f0:
            continue
        at = [(ends[t] + f * (ends[t + 1] - ends[t])) for f in (f0, f1)
              for ends in (bar_left, bar_right)]
        quads.append(Polygon([at[0], at[1], at[3], at[2]]).buffer(0))
    return unary_union(quads)


def strip_polygon(plan, j: int, working: Polygon) -> Polygon:
    """Strip j's planned ground: B wide, centred j B right of the first pass's header line,
    within the working area."""
    first = next(p for p in plan.passes if p.strip == 0)
    xy, heading = np.asarray(first.header.xy), np.asarray(first.header.heading)
    right = np.stack([np.sin(heading), -np.cos(heading)], axis=1)
    band = np.concatenate([xy + (j - 0.5) * B * right, (xy + (j + 0.5) * B * right)[::-1]])
    return Polygon(band).intersection(working)


def exact_accounts(params, batch, episode: int) -> dict[int, dict[str, float]]:
    """Per pass of an episode that started at pass 0 and worked its passes to their ends: the
    exact planned, covered, missed, double-cut and headland-cut area (m^2): missed against the
    neighbours' swept cuts where their pass came before the lift, their planned strips where
    it comes later; double cut against the earlier neighbours' swept cuts."""
    plan = field_plan(params)
    f = params.field
    working = Polygon(plan.working_area)
    n = int(batch.length[episode])
    q, header = batch.physics[episode, :n + 1, :6], batch.header[episode, :n + 1]
    s = batch.x1[episode, :n + 1]
    left = np.stack([-np.sin(q[:, 3]), np.cos(q[:, 3])], axis=1)
    bar_left, bar_right = header + 0.5 * B * left, header - 0.5 * B * left
    index = batch.extra["pass_index"][episode, :n + 1].astype(int)
    phase = batch.extra["phase"][episode, :n + 1]
    worked = sorted(set(index[phase == 0.0].tolist()))
    cuts = {k: swept_union(bar_left, bar_right, s, float(f.header_start[k]),
                           float(f.header_end[k])) for k in worked}
    strip_of = {k: p.strip for k, p in enumerate(plan.passes)}
    pass_of = {j: k for k, j in strip_of.items()}
    out = {}
    for k in worked:
        j = strip_of[k]
        planned = strip_polygon(plan, j, working)
        cover, before = [cuts[k]], []
        for neighbour in (j - 1, j + 1):
            if neighbour not in pass_of:
                continue
            other = pass_of[neighbour]
            if other < k:
                cover.append(cuts[other])
                before.append(cuts[other])
            else:
                cover.append(strip_polygon(plan, neighbour, working))
        hull = unary_union([strip_polygon(plan, m, working) for m in (j - 1, j, j + 1)
                            if m in pass_of])
        out[k] = {"area": planned.area, "covered": cuts[k].intersection(planned).area,
                  "missed": planned.difference(unary_union(cover)).area,
                  "double": (cuts[k].intersection(unary_union(before)).intersection(hull).area
                             if before else 0.0),
                  "headland": cuts[k].difference(hull).area}
    return out


def env_accounts(batch, episode: int) -> dict[int, dict[str, float]]:
    """The env's account of each pass of an episode, read on the step after its lift."""
    x, n = batch.extra, int(batch.length[episode])
    index, phase = x["pass_index"][episode, :n + 1].astype(int), x["phase"][episode, :n + 1]
    out = {}
    for k in sorted(set(index[phase == 0.0].tolist())):
        t = int(np.flatnonzero((index == k) & (phase == 0.0))[-1]) + 1
        out[k] = {"area": x["pass_area"][episode, t], "covered": x["covered"][episode, t],
                  "missed": x["missed"][episode, t], "double": x["overlap"][episode, t],
                  "headland": x["headland_cut"][episode, t]}
    return out


@functools.cache
def three_passes(field: str, guidance: str, policy: str):
    """(params, the batch of one episode of 3 passes from pass 0 played by `policy`)."""
    params = make_field_env_params(field, passes=3, start_pass=0, guidance=guidance)
    return params, run_episodes(make_baseline(policy, params), params, [0])


def compare_with_exact(field: str, guidance: str, policy: str = "lqi") -> float:
    """Run 3 passes from pass 0 (the third beside the first) and return the largest
    difference between the env's and the exact covered, missed and double-cut area over the
    passes, as a share of the pass's area (B x its work length); asserts the planned and the
    headland-cut area within 3 % (their station sampling at slanted pass ends) and that the
    episode's totals add up."""
    params, batch = three_passes(field, guidance, policy)
    assert not batch.terminated[0]
    exact, env = exact_accounts(params, batch, 0), env_accounts(batch, 0)
    assert sorted(exact) == sorted(env) == [0, 1, 2]
    worst = 0.0
    f = params.field
    for k in exact:
        area = B * float(f.header_end[k] - f.header_start[k])
        for name in ("covered", "missed", "double"):
            worst = max(worst, abs(env[k][name] - exact[k][name]) / area)
        for name in ("area", "headland"):
            assert abs(env[k][name] - exact[k][name]) < 0.03 * area, (k, name)
    # the episode's planned and double-cut totals at its end are the passes' sums (its
    # missed total counts each pass against the neighbours' real cuts of the whole episode)
    totals = episode_accounts(batch)[0]
    for total, name in ((0, "area"), (3, "double")):
        np.testing.assert_allclose(totals[total], sum(e[name] for e in env.values()),
                                   rtol=1e-6, atol=1e-6)
    # from pass 0 no neighbour was cut before the episode: on the plan nothing is missed or
    # double cut
    floor = on_plan_accounts(batch)[0]
    np.testing.assert_allclose(floor[0], totals[0], rtol=1e-6)
    np.testing.assert_allclose(floor[2:4], 0.0, atol=1e-4)  # m^2: float32 sections
    return worst


def test_the_on_plan_floor_is_the_overlap_of_the_neighbours_cut_before():
    """Episodes of two passes from drawn passes, their passes taken as cut exactly on the plan:
    nothing is missed, and the double cut is, station by station, the overlap of the drawn
    neighbours cut before the episode with the passes' planned ground."""
    params = make_field_env_params("random:3", passes=2)
    st = params.field.stations
    states = [field_core.reset(jax.random.key(k), params)[1] for k in range(6)]
    final = jax.tree.map(lambda *x: jnp.stack(x), *states)
    end = params.field.header_end[final.start_pass + 1] + 1.0  # past the second pass's end
    final = dataclasses.replace(final, s_header=end)
    floor = on_plan_accounts(SimpleNamespace(params=params, final_state=final))
    order = np.asarray(field_core.strip_orders(params))
    lo, hi = np.asarray(st.plan_lo), np.asarray(st.plan_hi)
    for i, state in enumerate(states):
        first = int(state.start_pass)
        strips = {int(j): row for row, j in enumerate(np.asarray(state.cuts.strip)) if j >= 0}
        double = 0.0
        for j in (j for j in strips if first <= order[j] <= first + 1):
            planned = hi[j] > lo[j]
            for n, edge in ((j - 1, "left"), (j + 1, "right")):
                if n not in strips or order[n] >= first:
                    continue
                c_lo = np.asarray(state.cuts.lo)[strips[n]]
                c_hi = np.asarray(state.cuts.hi)[strips[n]]
                overlap = (np.minimum(c_hi, hi[j]) - lo[j] if edge == "left"
                           else hi[j] - np.maximum(c_lo, lo[j]))
                double += st.spacing * float(np.sum(np.where(planned, np.clip(
                    overlap, 0.0, hi[j] - lo[j]), 0.0)))
        assert floor[i, 2] == pytest.approx(0.0, abs=1e-4)  # m^2: float32 sections
        assert floor[i, 3] == pytest.approx(double, rel=1e-4, abs=1e-4)
    assert np.any(floor[:, 3] > 0.1)


def test_the_env_account_matches_the_exact_swept_area():
    """On a random field, GNSS guidance: within 0.5 % of each pass's area (the issue's
    target is 2 %)."""
    assert compare_with_exact("random:3", "gnss") < 0.005


def test_the_own_error_scaled_account_runs_from_the_plan_to_the_episode():
    """Scale 1 is the episode's own account; scale 0 the on-plan account (from pass 0: nothing
    missed or double cut); in between, the cut edges sit at that share of their deviation."""
    _, batch = three_passes("random:3", "gnss", "lqi")
    np.testing.assert_allclose(scaled_error_accounts(batch, 1.0), episode_accounts(batch),
                               rtol=1e-6, atol=1e-6)
    none = scaled_error_accounts(batch, 0.0)[0]
    np.testing.assert_allclose(none[0], episode_accounts(batch)[0, 0], rtol=1e-6)
    np.testing.assert_allclose(none[2:4], 0.0, atol=1e-3)  # m^2: float32 sections
    half = scaled_error_accounts(batch, 0.5)[0]
    assert 0.0 < half[2] + half[3] < episode_accounts(batch)[0, 2] + episode_accounts(batch)[0, 3]
    deviations = edge_deviations(batch)
    assert deviations.size > 1000 and 0.002 < np.sqrt(np.mean(deviations**2)) < 0.05
    with pytest.raises(ValueError, match="scale must be >= 0"):
        scaled_error_accounts(batch, -0.5)


@pytest.mark.slow
@pytest.mark.parametrize("field, guidance", [("random:11", "gnss"), ("random:12", "edge"),
                                             ("trapezoid", "edge"), ("random:13", "gnss")])
def test_the_env_account_matches_the_exact_swept_area_on_more_fields(field, guidance):
    assert compare_with_exact(field, guidance, "stanley_header") < 0.005

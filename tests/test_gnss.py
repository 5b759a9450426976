"""GNSS fix faults (`hemp_env.envs.common.gnss`): the process's statistics against its parameters,
held fixes, missing fixes and latency steps on both tasks, the fix-quality flag, the channels a
fault leaves alone, off = the observation without faults, batched = single with autoreset."""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hemp_env.envs.common import batching, gnss
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.common.observation import OBS_INDEX, observation_size
from hemp_env.envs.curved import core as row_core
from hemp_env.envs.curved.params import make_row_env_params
from hemp_env.envs.straight import core

DT = 0.1
STEPS = 240
"""Control steps of every env rollout (one compile per task)."""
KINDS = {"straight": core.STRAIGHT_CORE, "curved": row_core.CURVED_CORE}
POSITION = (OBS_INDEX["y1"], OBS_INDEX["header_error"], OBS_INDEX["x1"])
"""The GNSS-derived observation channels (x1: the header's arc length on curved rows)."""
ONLY = {name: {**dict.fromkeys(gnss.RATE_FIELDS, 0.0), name: 0.5}
        for name in gnss.RATE_FIELDS}
"""Fault processes with one kind of fault, frequent."""


def _runs(mask: np.ndarray) -> list[tuple[int, int, int]]:
    """(env, first step, length) of the runs of True along axis 0 of (T, N) that start and end
    inside the window."""
    runs = []
    for n in range(mask.shape[1]):
        padded = np.concatenate([[False], mask[:, n], [False]]).astype(np.int8)
        edges = np.flatnonzero(np.diff(padded))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            if start > 0 and stop < mask.shape[0]:
                runs.append((n, int(start), int(stop - start)))
    return runs


# ------------------------------------------------------------------ the process on its own
@partial(jax.jit, static_argnames=("steps",))
def _process(keys: jax.Array, g: gnss.GnssParams, steps: int):
    """The process of N envs from zero readings: per step (T, N) mode, delay, level, float
    std and the position output (T, N, 3)."""
    def one(key):
        state = gnss.start(key, jnp.zeros(3))

        def body(state, k):
            state, out = gnss.advance(k, state, g, DT, jnp.zeros(3))
            return state, (state.mode, state.delay, state.level, state.float_std, out)

        return jax.lax.scan(body, state, jax.random.split(key, steps))[1]

    return jax.vmap(one, out_axes=1)(keys)


def test_process_statistics_match_the_parameters():
    g = gnss.GnssParams.preset(True)
    mode, delay, level, std, out = map(np.asarray, _process(
        jax.random.split(jax.random.key(0), 256), g, 4000))
    shares = gnss.expected_shares(g, DT)
    assert shares["fixed"] == pytest.approx(0.62, abs=0.01)  # the documented figures
    for i, name in enumerate(gnss.MODES):
        assert np.mean(mode == i) == pytest.approx(shares[name], abs=0.02), name
    ranges = {gnss.FLOAT: "float_duration", gnss.HOLD: "outage_duration",
              gnss.MISSING: "outage_duration", gnss.LATENCY: "latency_duration"}
    for m, stem in ranges.items():
        low, high = (float(getattr(g, f"{stem}_{end}")) for end in ("min", "max"))
        lengths = np.array([n for _, _, n in _runs(mode == m)])
        assert lengths.size > 200
        assert lengths.min() >= round(low / DT) and lengths.max() <= round(high / DT)
        assert lengths.mean() * DT == pytest.approx(0.5 * (low + high), rel=0.08)
        # each fault ends in a fixed step
        for n, start, length in _runs(mode == m)[:50]:
            assert mode[start + length, n] == gnss.FIXED
    holds = np.sum(mode == gnss.HOLD) / np.sum((mode == gnss.HOLD) | (mode == gnss.MISSING))
    assert holds == pytest.approx(float(g.hold_share), abs=0.05)
    delays = delay[mode == gnss.LATENCY]
    assert set(np.unique(delays)) == {1, 2, 3, 4, 5}
    # the float error's std rises first-order to the drawn level within [0.2, 0.5] m ...
    rise = float(g.float_rise_time)
    for n, start, length in _runs(mode == gnss.FLOAT)[:100]:
        drawn = level[start, n]
        assert 0.2 <= drawn <= 0.5
        k = np.arange(length)
        before = std[start - 1, n]  # what is left of an earlier period's error
        np.testing.assert_allclose(std[start:start + length, n],
                                   drawn + (before - drawn) * np.exp(-(k + 1) * DT / rise),
                                   rtol=1e-9, atol=1e-12)
        # ... and recovers with the recovery time once the fix is back
        after = std[start + length, n] / std[start + length - 1, n]
        assert after == pytest.approx(math.exp(-DT / float(g.float_recovery_time)), rel=1e-9)
    # where it has settled, the error has that std (unit OU times the std), the same across
    # the row on y1 and the header error
    settled = (mode == gnss.FLOAT) & (std > 0.99 * level)
    ratio = out[..., 0][settled] / std[settled]
    assert ratio.size > 5000 and np.std(ratio) == pytest.approx(1.0, abs=0.1)
    np.testing.assert_array_equal(out[..., 0], out[..., 1])
    assert np.all(out[mode == gnss.FIXED][:, 0][np.asarray(std[mode == gnss.FIXED]) == 0] == 0)


def test_options_and_their_errors():
    off = make_env_params("typical")
    assert not off.gnss.active and not off.observe_fix_quality
    on = make_env_params("typical", gnss_faults={"hold_share": 1.0}, observe_fix_quality=True)
    assert on.gnss.active and float(on.gnss.hold_share) == 1.0
    assert float(on.gnss.outage_rate) == gnss.GNSS_FAULTS["outage_rate"]
    for bad, match in (({"latency_steps_max": 6}, "latency_steps_max"),
                       ({"float_std_min": 0.6}, "float_std_min"),
                       ({"hold_share": 1.5}, "hold_share"),
                       ({"outage_rat": 0.1}, "did you mean 'outage_rate'")):
        with pytest.raises(ValueError, match=match):
            make_env_params("typical", gnss_faults=bad)
    with pytest.raises(ValueError, match="observe_fix_quality must be a bool"):
        make_env_params("typical", observe_fix_quality=1)
    assert observation_size(True, True) == 19
    assert row_core.observation_size(make_row_env_params(
        "arc", "nominal", observe_fix_quality=True)) == 25


# ------------------------------------------------------------------ in the environments
def _control(kind, obs_true, t):
    """A smooth command from the true row-frame errors (header error, heading): the
    trajectory does not depend on what the sensors show."""
    header, heading = obs_true
    wiggle = 0.15 * jnp.sin(0.2 * t)
    return jnp.clip(-(1.5 * header + 3.0 * heading) + wiggle, -1.0, 1.0)


def _truth(kind, state, info):
    env_state = state.env if kind is row_core.CURVED_CORE else state
    heading = info["heading_error"] if kind is row_core.CURVED_CORE else env_state.physics[2]
    along = info["row_s"] if kind is row_core.CURVED_CORE else info["x1"]
    return jnp.stack([info["header_error"], heading]), jnp.stack(
        [info["lateral_offset"], info["header_error"], along]), env_state.gnss


def _record(kind, step_out):
    obs, state, _, terminated, truncated, info = step_out
    control, position, fix = _truth(kind, state, info)
    return control, dict(obs=obs, position=position, mode=fix.mode, delay=fix.delay,
                         quality=info["fix_quality"], done=terminated | truncated)


@partial(jax.jit, static_argnames=("kind",))
def _rollout(key, params, kind):
    """One env for STEPS steps under `_control`, with autoreset by the front ends' key
    protocol (`core` module docstring); per step the records of `_record`."""
    key, _, reset_key = batching.split_keys(key)
    _, state = kind.reset_env(reset_key, params)

    def body(carry, t):
        key, state, control = carry
        key, step_key, reset_key = batching.split_keys(key)
        out = kind.step_env(step_key, state, _control(kind, control, t), params)
        control, rec = _record(kind, out)
        _, fresh = kind.reset_env(reset_key, params)
        state = jax.tree_util.tree_map(lambda a, b: jnp.where(rec["done"], a, b), fresh,
                                       out[1])
        control = jnp.where(rec["done"], 0.0, control)
        return (key, state, control), rec

    return jax.lax.scan(body, (key, state, jnp.zeros(2)), jnp.arange(STEPS))[1]


@partial(jax.jit, static_argnames=("kind",))
def _batched_rollout(keys, params, kind):
    """`_rollout` of N envs through the batched front ends' `batched_autoreset` (records (T,
    N, ...); mode and delay of the state after the autoreset: a fresh episode's where one
    ended)."""
    keys, _, state = batching.batched_reset_with(kind.reset_env, keys, params, None)

    def body(carry, t):
        keys, state, control = carry
        action = jax.vmap(lambda c: _control(kind, c, t))(control)
        out = batching.batched_autoreset(kind.step_env, kind.reset_env, keys, state, action,
                                     params, None)
        fake = (out.final_obs, out.state, out.reward, out.terminated, out.truncated, out.info)
        control, rec = jax.vmap(lambda *a: _record(kind, a))(*fake)
        control = jnp.where(rec["done"][:, None], 0.0, control)
        return (out.keys, out.state, control), rec

    return jax.lax.scan(body, (keys, state, jnp.zeros((keys.shape[0], 2))),
                        jnp.arange(STEPS))[1]


def _params(kind_name, scenario="nominal", **options):
    options.setdefault("observe_fix_quality", True)
    options.setdefault("include_x1", True)
    if kind_name == "curved":
        return make_row_env_params("s_curve", scenario, **options)
    return make_env_params(scenario, **options)


def _run(kind_name, seed=1, **options):
    rec = _rollout(jax.random.key(seed), _params(kind_name, **options), KINDS[kind_name])
    return {k: np.asarray(v) for k, v in rec.items()}


@pytest.mark.parametrize("kind_name", list(KINDS))
def test_held_missing_and_delayed_fixes(kind_name):
    """Nominal scenario (no sensor noise): fixed steps read the true values exactly, a held fix
    is the last output unchanged, a missing one reads 0, a latency step the true values of
    exactly `delay` steps before; the flag is the mode's GGA code in info and the obs."""
    idx = list(POSITION)
    hold = _run(kind_name, gnss_faults={**ONLY["outage_rate"], "hold_share": 1.0})
    miss = _run(kind_name, gnss_faults={**ONLY["outage_rate"], "hold_share": 0.0})
    late = _run(kind_name, gnss_faults=ONLY["latency_rate"])
    for rec in (hold, miss, late):
        assert not rec["done"].any()
        truth = rec["position"].astype(np.float32)
        fixed = rec["mode"] == gnss.FIXED
        np.testing.assert_array_equal(rec["obs"][fixed][:, idx], truth[fixed])
        np.testing.assert_array_equal(rec["quality"], np.asarray(gnss.FIX_QUALITY)[rec["mode"]])
        np.testing.assert_array_equal(rec["obs"][:, -1], rec["quality"])
    runs = _runs(hold["mode"][:, None] == gnss.HOLD)
    assert len(runs) >= 3 and set(np.unique(hold["mode"])) == {gnss.FIXED, gnss.HOLD}
    for _, start, length in runs:
        held = hold["obs"][start - 1, idx]
        np.testing.assert_array_equal(hold["obs"][start:start + length, idx],
                                      np.broadcast_to(held, (length, 3)))
        assert np.all(hold["quality"][start:start + length] == 0)
        assert np.ptp(hold["position"][start:start + length, 2]) > 0.1  # it moved meanwhile
        if kind_name == "curved":  # the preview stays at the held arc length
            preview = hold["obs"][start - 1:start + length, 17 + 1:-1]
            np.testing.assert_allclose(preview, np.broadcast_to(preview[0], preview.shape),
                                       atol=1e-6)
    missing = miss["mode"] == gnss.MISSING
    assert missing.sum() >= 20 and set(np.unique(miss["mode"])) == {gnss.FIXED, gnss.MISSING}
    assert np.all(miss["obs"][missing][:, idx] == 0) and np.all(miss["quality"][missing] == 0)
    delayed = np.flatnonzero(late["mode"] == gnss.LATENCY)
    assert delayed.size >= 20 and len(set(late["delay"][delayed])) >= 2
    truth = late["position"].astype(np.float32)
    np.testing.assert_array_equal(late["obs"][delayed][:, idx],
                                  truth[delayed - late["delay"][delayed]])
    assert np.all(late["quality"][delayed] == 4)
    assert np.any(late["obs"][delayed][:, idx] != truth[delayed])  # not the current values


@pytest.mark.parametrize("kind_name", list(KINDS))
def test_faults_touch_the_position_channels_only(kind_name):
    """Field scenario (sensor noise on), same episodes with and without faults: every other
    channel is identical bit for bit, the position channels too until the first fault; with
    them off the observation is the one without the flag plus the flag 4 (checked on the
    straight row; the curved row appends the flag by the same function)."""
    off = _run(kind_name, scenario="typical", seed=3)
    on = _run(kind_name, scenario="typical", seed=3,
              gnss_faults=dict.fromkeys(gnss.RATE_FIELDS, 0.1))
    if kind_name == "straight":
        plain = _run(kind_name, scenario="typical", seed=3, observe_fix_quality=False)
        np.testing.assert_array_equal(off["obs"][:, :-1], plain["obs"])
    assert np.all(off["quality"] == 4) and np.all(off["obs"][:, -1] == 4)
    others = [i for i in range(on["obs"].shape[1] - 1) if i not in POSITION]
    if kind_name == "curved":
        others = [i for i in others if i < 18]  # the preview follows the known arc length
    np.testing.assert_array_equal(on["obs"][:, others], off["obs"][:, others])
    first = int(np.argmax(on["mode"] != gnss.FIXED))
    assert first > 0 and len(set(on["mode"])) >= 3
    np.testing.assert_array_equal(on["obs"][:first], off["obs"][:first])
    assert np.any(on["obs"][first:, POSITION[0]] != off["obs"][first:, POSITION[0]])


@pytest.mark.parametrize("kind_name", ["straight",
                                       pytest.param("curved", marks=pytest.mark.slow)])
def test_batched_equals_single_with_autoreset(kind_name):
    """The batched front ends' autoreset step of 3 envs gives each env's single-env episodes
    (the key protocol), through episode ends that restart the process fixed."""
    kind = KINDS[kind_name]
    params = _params(kind_name, "field", gnss_faults={r: 0.3 for r in gnss.RATE_FIELDS})
    params = kind.assemble(kind.per_env(params).replace(max_steps=90), kind.shared(params))
    keys = jax.random.split(jax.random.key(7), 3)
    batched = {k: np.asarray(v) for k, v in _batched_rollout(keys, params, kind).items()}
    done = batched["done"]
    for n in range(keys.shape[0]):
        single = {k: np.asarray(v) for k, v in _rollout(keys[n], params, kind).items()}
        for name in ("obs", "quality", "done"):
            np.testing.assert_array_equal(batched[name][:, n], single[name], name)
        np.testing.assert_allclose(batched["position"][:, n], single["position"], rtol=1e-12,
                                   atol=1e-12)  # float64 truth: vmapped to the last bits
        for name in ("mode", "delay"):  # the same before an episode's end
            np.testing.assert_array_equal(batched[name][~done[:, n], n],
                                          single[name][~done[:, n]], name)
    assert done.sum() >= 6  # episodes ended and restarted with the process reset
    assert np.all(batched["mode"][done] == gnss.FIXED)
    assert len(np.unique(batched["mode"])) == len(gnss.MODES)


def test_run_configs_keep_the_faults_and_the_layout_names_the_flag():
    from agents.common import runs
    from agents.training.settings import TrainArgs, make_params

    params = make_params(TrainArgs(gnss_faults=True, observe_fix_quality=True))
    stored = runs.env_params_to_dict(params)
    again = runs.env_params_from_dict(stored)
    assert again.observe_fix_quality and again.gnss.active
    for name in gnss.GNSS_FAULTS:
        assert float(getattr(again.gnss, name)) == float(getattr(params.gnss, name))
    layout = runs.observation_layout(again)
    assert layout[-1] == "fix_quality" and len(layout) == observation_size(False, True)
    rows = make_row_env_params("arc", "typical", observe_fix_quality=True)
    assert runs.observation_layout(rows)[-1] == "fix_quality"
    assert len(runs.observation_layout(rows)) == row_core.observation_size(rows)
    # a run stored before the faults existed loads without them
    old = {k: v for k, v in stored.items() if k not in ("gnss", "observe_fix_quality")}
    plain = runs.env_params_from_dict(old)
    assert not plain.gnss.active and not plain.observe_fix_quality
    assert runs.observation_layout(plain)[-1] == "header_error"

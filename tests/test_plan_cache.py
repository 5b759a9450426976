"""Field plans kept on disk (`hemp_env.envs.field.plan_cache`): a plan read back is the plan,
a broken or foreign file is planned anew, and the cache can be turned off."""

from __future__ import annotations

import os

import jax
import numpy as np
import pytest

from hemp_env.envs.field import params as field_params
from hemp_env.envs.field import plan_cache
from hemp_env.envs.field.params import make_field_env_params

SMALL_FIELD = np.array([[0.0, 0.0], [90.0, 0.0], [90.0, 120.0], [0.0, 120.0]])  # m
KEY = ("field", "boundary digest", "machine digest", "PlanOptions()")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty plan cache folder and an empty in-process cache."""
    monkeypatch.setenv(plan_cache.PLAN_CACHE_VARIABLE, str(tmp_path / "plans"))
    monkeypatch.setattr(field_params, "_PLANS", {})
    return tmp_path / "plans"


def test_a_plan_read_back_gives_the_same_env_params(cache, monkeypatch):
    planned = make_field_env_params(SMALL_FIELD, passes=2)
    assert len(list(cache.glob("*.pkl"))) == 1
    monkeypatch.setattr(field_params, "_PLANS", {})

    def no_planning(*args, **kwargs):
        raise AssertionError("the stored plan was not used")

    monkeypatch.setattr(field_params, "plan_field", no_planning)
    loaded = make_field_env_params(SMALL_FIELD, passes=2)
    for a, b in zip(jax.tree.leaves(planned), jax.tree.leaves(loaded), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert field_params.field_plan(loaded) is not None


def test_a_broken_or_foreign_file_is_planned_anew(cache):
    assert plan_cache.load_plan(KEY) is None
    path = plan_cache.store_plan(KEY, {"plan": 1})
    assert path.parent == cache and plan_cache.load_plan(KEY) == {"plan": 1}
    path.write_bytes(b"not a pickle")
    assert plan_cache.load_plan(KEY) is None
    other = plan_cache.store_plan(("other field", *KEY[1:]), {"plan": 2})
    path.write_bytes(other.read_bytes())
    assert plan_cache.load_plan(KEY) is None  # a file holding another key's plan
    assert plan_cache.store_plan(KEY, {"plan": 3}) == path and plan_cache.load_plan(KEY) == {
        "plan": 3}
    assert not list(cache.glob("*.tmp"))


@pytest.mark.parametrize("word", ["off", "0", "False", " none "])
def test_the_cache_turned_off_writes_nothing(word, tmp_path, monkeypatch):
    monkeypatch.setenv(plan_cache.PLAN_CACHE_VARIABLE, word)
    assert plan_cache.plan_cache_dir() is None
    assert plan_cache.store_plan(KEY, {"plan": 1}) is None and plan_cache.load_plan(KEY) is None


def test_the_default_folder_is_the_user_cache(monkeypatch, tmp_path):
    monkeypatch.delenv(plan_cache.PLAN_CACHE_VARIABLE, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert plan_cache.plan_cache_dir() == tmp_path / "hemp_env" / "plans"


def test_an_unwritable_folder_keeps_the_plan_in_the_process(tmp_path, monkeypatch):
    blocker = tmp_path / "a file"
    blocker.write_text("")
    monkeypatch.setenv(plan_cache.PLAN_CACHE_VARIABLE, str(blocker / "plans"))
    assert plan_cache.store_plan(KEY, {"plan": 1}) is None


def test_the_key_holds_the_package_sources(cache, tmp_path, monkeypatch):
    """A changed source file gives another file name, so the old plan is not read."""
    assert (plan_cache.PACKAGE_ROOT / "envs" / "field" / "planning" / "plan.py").is_file()
    sources = tmp_path / "package"
    sources.mkdir()
    (sources / "planner.py").write_text("TURN = 1\n")
    monkeypatch.setattr(plan_cache, "PACKAGE_ROOT", sources)
    try:
        plan_cache.code_digest.cache_clear()
        before = plan_cache.plan_path(KEY)
        plan_cache.store_plan(KEY, {"plan": 1})
        (sources / "planner.py").write_text("TURN = 2\n")
        plan_cache.code_digest.cache_clear()
        assert plan_cache.plan_path(KEY) != before and plan_cache.load_plan(KEY) is None
    finally:
        plan_cache.code_digest.cache_clear()


def test_the_folder_is_held_under_its_size_by_removing_the_oldest(cache):
    keys = [(f"field {i}", *KEY[1:]) for i in range(3)]
    paths = [plan_cache.store_plan(key, {"plan": "x" * 1000}) for key in keys]
    for age, path in enumerate(paths):
        os.utime(path, (1000.0 + age, 1000.0 + age))
    plan_cache.load_plan(keys[0])  # read now: the newest
    plan_cache.evict(cache, max_bytes=2 * paths[0].stat().st_size)
    assert [path.is_file() for path in paths] == [True, False, True]

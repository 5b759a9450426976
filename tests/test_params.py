"""AggregateParams: defaults, replace, validation errors naming the field, parameter files."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hemp_env import AggregateParams
from hemp_env.physics.statics import static_axle_loads


@pytest.fixture(scope="module")
def p():
    return AggregateParams.default()


def test_default_shapes_and_paper_notation(p):
    assert p.m.shape == (4,) and p.I.shape == (4,) and p.a.shape == (4,) and p.l.shape == (3,)
    np.testing.assert_allclose(p.m, [3435, 2200, 350, 3000])
    np.testing.assert_allclose(p.l[0] - p.tractor_wheelbase, 0.9, atol=1e-12)  # hitch behind axle
    assert float(p.max_steering_angle) == pytest.approx(np.deg2rad(30.0))


def test_every_field_documented(p):
    for f in dataclasses.fields(AggregateParams):
        assert f.metadata["unit"] and f.metadata["doc"] and f.metadata["source"], f.name
    table = AggregateParams.describe()
    for name in AggregateParams.field_names():
        assert f"`{name}`" in table


def test_static_loads_balance_weight(p):
    loads = np.asarray(static_axle_loads(p))
    assert loads.shape == (5,) and np.all(loads > 0)
    np.testing.assert_allclose(loads.sum(), float(np.sum(p.m) * p.gravity), rtol=1e-12)
    # MTZ-80 alone has about 39 % of its weight on the front axle; the hitch load unloads it.
    front_share_alone = (p.tractor_wheelbase - p.a[0]) / p.tractor_wheelbase
    assert 0.37 < float(front_share_alone) < 0.41
    assert loads[0] < float(front_share_alone * p.m[0] * p.gravity)


def test_replace_returns_new_object(p):
    heavier = p.replace(m=p.m * 1.1)
    np.testing.assert_allclose(heavier.m, np.asarray(p.m) * 1.1)
    np.testing.assert_allclose(p.m, [3435, 2200, 350, 3000])  # original untouched
    assert heavier is not p


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("m", [3700.0, 0.0, 350.0, 3000.0], "'m'.*> 0"),
        ("m", [3700.0, -1.0, 350.0, 3000.0], "'m'.*> 0"),
        ("I", [4500.0, 3500.0, 0.0, 5000.0], "'I'.*> 0"),
        ("a", [1.45, -2.6, 1.3, 1.6], "'a'.*>= 0"),
        ("l", [3.27, 4.2, -0.1], "'l'.*>= 0"),
        ("tractor_wheelbase", -2.0, "'tractor_wheelbase'"),
        ("working_width", float("nan"), "'working_width'.*finite"),
        ("I", [1.0, 2.0, 3.0], "'I'.*shape"),
        ("gravity", [9.81, 9.81], "'gravity'.*shape"),
        ("cornering_coeff", [5.0, 5.0, np.inf, 5.0, 5.0], "'cornering_coeff'.*finite"),
        ("rolling_resistance", -0.1, "'rolling_resistance'"),
        ("max_steering_angle", 2.0, "'max_steering_angle'"),
        ("a", [1.45, 2.6, 1.3, 5.0], "non-positive static load"),
        ("stalk_p0", "heavy", "'stalk_p0'.*numeric"),
    ],
)
def test_invalid_values_raise_naming_the_field(p, field, value, message):
    with pytest.raises(ValueError, match=message):
        p.replace(**{field: value})


def test_unknown_name_raises(p):
    with pytest.raises(ValueError, match="unknown parameter.*'mass'"):
        p.replace(mass=1.0)
    with pytest.raises(ValueError, match="unknown parameter"):
        AggregateParams.from_dict({"wheelbase": 2.0})


def test_pytree_batching_and_jit(p):
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), p, p.replace(m=p.m * 2))
    assert stacked.m.shape == (2, 4)  # leading batch dims are valid
    total = jax.jit(jax.vmap(lambda q: jnp.sum(q.m)))(stacked)
    np.testing.assert_allclose(total, [8985.0, 17970.0])


@pytest.mark.parametrize("suffix", [".toml", ".yaml", ".yml"])
def test_file_round_trip(p, tmp_path, suffix):
    changed = p.replace(m=[4000.0, 2100.0, 300.0, 3500.0], header_offset=-0.8)
    path = changed.save(tmp_path / f"machine{suffix}")
    loaded = AggregateParams.load(path)
    for name in AggregateParams.field_names():
        np.testing.assert_allclose(getattr(loaded, name), getattr(changed, name), rtol=1e-7)


def test_partial_file_keeps_defaults(p, tmp_path):
    path = tmp_path / "own_tractor.toml"
    path.write_text("m = [4200.0, 2200.0, 350.0, 3000.0]\ntractor_wheelbase = 2.45\n")
    loaded = AggregateParams.load(path)
    assert float(loaded.m[0]) == 4200.0 and float(loaded.tractor_wheelbase) == 2.45
    np.testing.assert_allclose(loaded.I, p.I)


def test_bad_files_raise(tmp_path):
    unknown = tmp_path / "bad.toml"
    unknown.write_text("wheel_base = 2.0\n")
    with pytest.raises(ValueError, match="unknown parameter"):
        AggregateParams.load(unknown)
    invalid = tmp_path / "neg.yaml"
    invalid.write_text("m: [3700, -5, 350, 3000]\n")
    with pytest.raises(ValueError, match="'m'"):
        AggregateParams.load(invalid)
    broken = tmp_path / "broken.toml"
    broken.write_text("m = [1, 2\n")
    with pytest.raises(ValueError, match="cannot parse"):
        AggregateParams.load(broken)
    with pytest.raises(ValueError, match="must end in"):
        AggregateParams.load(tmp_path / "params.json")
    with pytest.raises(FileNotFoundError):
        AggregateParams.load(tmp_path / "missing.toml")


def test_validation_runs_where_users_build_params_not_when_jax_rebuilds_them(p):
    from hemp_env.envs.common.env_params import make_env_params
    from hemp_env.physics.operating_point import OperatingPoint

    unchecked = jax.tree.map(lambda x: -x, p)  # a tree JAX could build: no error
    with pytest.raises(ValueError, match="'m'.*> 0"):
        unchecked.validate()
    with pytest.raises(ValueError, match="'m'.*> 0"):
        p.replace(m=-p.m)
    env = make_env_params("typical")
    assert jax.tree.map(lambda _: 0, env).max_steps == 0
    with pytest.raises(ValueError, match="corridor_half_width"):
        env.replace(corridor_half_width=0.0)
    with pytest.raises(ValueError, match="'m'"):
        env.replace(aggregate=unchecked)
    assert jax.tree.map(lambda _: 0, OperatingPoint()).speed == 0
    with pytest.raises(ValueError, match="speed"):
        OperatingPoint.checked(speed=0.0)
    with pytest.raises(ValueError, match="unknown operating condition"):
        OperatingPoint().replace(sped=1.0)

"""Laying PPO runs out over devices: a mesh of (seed, env) axes, and the compiled programs.

Every `TrainState` leaf has a leading seed axis; the env-batched leaves (env keys, env
states, observations, returns, episode tallies) have the env axis next. The update runs
under `shard_map`: the mesh axis "seed" splits the seeds (no communication: each device
trains its own runs), the axis "env" splits each run's envs (each device steps its block;
the normalisers reduce over the axis and the rollout is gathered, so that the learning step
is the one-device computation). Moving from one CPU to 8 GPUs, seeds or envs split, is a
different `make_mesh(...)`, nothing else:

    mesh = make_mesh(n_seeds=8, n_envs=32)                 # all devices on the seed axis
    mesh = make_mesh(n_seeds=1, n_envs=32, env_devices=4)  # 4 devices share one run's envs
    program = CompiledPPO(config, env_params, mesh, n_seeds=8)
    state = program.init(seed_keys(range(8))); state, metrics = program.update(state)
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from agents.jaxrl.config import PPOConfig
from agents.jaxrl.ppo import PPOTrainer, TrainState
from hemp_env.envs.common.env_params import EnvParams

SEED_AXIS, ENV_AXIS = "seed", "env"
ENV_BATCHED = ("env_keys", "env_state", "obs", "returns", "tally")
"""`TrainState` fields with an env axis after the seed axis."""


def make_mesh(n_seeds: int, n_envs: int, seed_devices: int | None = None,
              env_devices: int = 1, devices: Sequence[Any] | None = None) -> Mesh:
    """A (seed, env) mesh over `seed_devices` x `env_devices` devices (default: as many of
    the devices as divide `n_seeds`, on the seed axis). `ValueError` if an axis does not
    divide its count or more devices are asked for than exist."""
    devices = list(jax.devices() if devices is None else devices)
    if seed_devices is None:
        available = len(devices) // env_devices
        seed_devices = max(d for d in range(1, max(available, 1) + 1) if n_seeds % d == 0)
    if seed_devices < 1 or env_devices < 1:
        raise ValueError("device counts must be >= 1")
    if n_seeds % seed_devices:
        raise ValueError(f"{seed_devices} seed devices do not divide {n_seeds} seeds")
    if n_envs % env_devices:
        raise ValueError(f"{env_devices} env devices do not divide n_envs = {n_envs}")
    needed = seed_devices * env_devices
    if needed > len(devices):
        raise ValueError(f"mesh {seed_devices}x{env_devices} needs {needed} devices, "
                         f"{len(devices)} available ({devices[0].platform})")
    grid = np.asarray(devices[:needed], dtype=object).reshape(seed_devices, env_devices)
    return Mesh(grid, (SEED_AXIS, ENV_AXIS))


def state_specs(state: TrainState) -> TrainState:
    """A `TrainState` of `PartitionSpec`s for `state` (arrays or shape structs)."""
    def specs_of(name: str) -> Any:
        spec = P(SEED_AXIS, ENV_AXIS) if name in ENV_BATCHED else P(SEED_AXIS)
        return jax.tree_util.tree_map(lambda _: spec, getattr(state, name))

    return TrainState(**{name: specs_of(name) for name in TrainState._fields})


class CompiledPPO:
    """The PPO program of `n_seeds` runs on a (seed, env) mesh: `init` jitted, `update` a
    jitted `shard_map` (state buffers donated). `trainer` is the `PPOTrainer` it runs."""

    def __init__(self, config: PPOConfig, env_params: EnvParams, mesh: Mesh,
                 n_seeds: int = 1, kind: Any = None) -> None:
        self.mesh = mesh
        self.trainer = PPOTrainer(config, env_params, n_seeds, env_axis=ENV_AXIS, kind=kind)
        plain = PPOTrainer(config, env_params, n_seeds, kind=kind)
        keys = jax.ShapeDtypeStruct((n_seeds, 2), jnp.uint32)
        self.state_shapes = jax.eval_shape(plain.init, keys)
        specs = state_specs(self.state_shapes)
        self.shardings = jax.tree_util.tree_map(lambda spec: NamedSharding(mesh, spec), specs,
                                                is_leaf=lambda x: isinstance(x, P))
        def local_init(keys: jax.Array) -> TrainState:
            """This device's seeds, all their envs reset, then its block of the envs kept
            (XLA's own partitioning of the resets over an env axis compiles for minutes)."""
            state = plain.init(keys)
            return state._replace(**{name: jax.tree_util.tree_map(
                lambda x: self.trainer.local_envs(x, axis=1), getattr(state, name))
                for name in ENV_BATCHED})

        self._init = jax.jit(jax.shard_map(local_init, mesh=mesh, in_specs=P(SEED_AXIS),
                                           out_specs=specs, check_vma=False))
        # the env core's own scans start from unsharded constants, which the varying-axis
        # checker rejects; the replication of the outputs is by construction (see above)
        sharded = jax.shard_map(self.trainer.update, mesh=mesh, in_specs=(specs,),
                                out_specs=(specs, P(SEED_AXIS)), check_vma=False)
        self._update = jax.jit(sharded, donate_argnums=0)
        self._compiled: Any = None

    def init(self, keys: jax.Array) -> TrainState:
        """Fresh runs from keys (S, 2), laid out on the mesh."""
        return self._init(jax.device_put(keys, NamedSharding(self.mesh, P(SEED_AXIS))))

    def compile(self, state: TrainState) -> float:
        """Compile `update` for `state` ahead of the first call; the seconds it took."""
        started = time.perf_counter()
        self._compiled = self._update.lower(state).compile()
        return time.perf_counter() - started

    def update(self, state: TrainState) -> tuple[TrainState, dict[str, jax.Array]]:
        """One update of every run (the input state's buffers are donated)."""
        return (self._compiled or self._update)(state)

    def place(self, state: TrainState) -> TrainState:
        """A host-side (e.g. restored) state on the mesh."""
        return jax.device_put(state, self.shardings)


def seed_keys(seeds: Sequence[int]) -> jax.Array:
    """The PRNG keys (S, 2) of the runs with these seeds."""
    return jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])


def parse_mesh(text: str, n_seeds: int, n_envs: int) -> Mesh:
    """The mesh of a `--mesh` value: `auto`, or `SEEDSxENVS` device counts such as `2x1`."""
    if text == "auto":
        return make_mesh(n_seeds, n_envs)
    try:
        seed_devices, env_devices = (int(part) for part in text.lower().split("x"))
    except ValueError as err:
        raise ValueError(f"--mesh {text!r}: auto or SEEDSxENVS device counts, e.g. 2x1") \
            from err
    return make_mesh(n_seeds, n_envs, seed_devices, env_devices)


__all__ = ["CompiledPPO", "ENV_AXIS", "SEED_AXIS", "make_mesh", "parse_mesh", "seed_keys",
           "state_specs"]

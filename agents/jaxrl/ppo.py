"""PPO compiled end to end: rollout of the batched JAX env, GAE and minibatch epochs in one
jitted program per update (`lax.scan` over steps, epochs and minibatches).

It follows SB3's PPO step for step, so that one hyperparameter file means the same thing on
both backends: Gaussian policy with state-independent log-std, actions clipped to [-1, 1] for
the env but stored unclipped, `VecNormalize`-style running observation and reward
normalisation (`agents.jaxrl.normalization`), the value of the final observation added to the
reward of time-limit truncations, GAE(lambda), per-minibatch advantage normalisation, clipped
surrogate, unclipped value MSE, entropy bonus, gradient-norm clipping, Adam (eps 1e-5) and the
learning rate set once per rollout from the progress (rl-zoo `lin_X`).

    trainer = PPOTrainer(config, env_params, n_seeds=len(seeds))
    state = jax.jit(trainer.init)(jnp.stack([jax.random.PRNGKey(s) for s in seeds]))
    state, metrics = jax.jit(trainer.update)(state)   # one rollout + update of every seed

`agents.jaxrl.parallel` compiles both once, with the seeds (and envs) laid out over devices.
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from agents.jaxrl import normalization as norm
from agents.jaxrl.config import PPOConfig
from agents.jaxrl.distributions import gaussian_entropy, gaussian_log_prob
from agents.jaxrl.networks import Params, actor_critic, init_params
from agents.jaxrl.shuffle import permutation
from hemp_env.envs.common import batching
from hemp_env.envs.common.env_params import EnvParams
from hemp_env.envs.straight import core
from hemp_env.wrappers.vector import core_of

ADAM_EPSILON = 1e-5
"""SB3's PPO optimizer epsilon."""
METRIC_NAMES = ("episodes", "episode_return", "episode_length", "episode_header_rms",
                "episodes_terminated", "policy_loss", "value_loss", "entropy_loss", "approx_kl",
                "clip_fraction", "explained_variance", "learning_rate", "std")
"""Entries of the metrics dict that `PPOTrainer.update` returns (scalars per update; the
episode ones average the episodes that ended during the update's rollout, NaN if none)."""


class EpisodeTally(NamedTuple):
    """Running sums of the unfinished episode of each env (N,): raw return, steps, squared
    header error (m^2)."""

    ret: jax.Array
    length: jax.Array
    header_sq: jax.Array


class TrainState(NamedTuple):
    """Everything a PPO run carries from one update to the next (one seed).

    params / opt_state: actor-critic and Adam; env_keys (N, 2) env key streams, env_state (the
    core's batched `EnvState`), obs (N, D) raw observations; rng: policy sampling and
    shuffling key; obs_moments / return_moments / returns (N,): the normaliser; tally: the
    episodes in progress; update (): updates done.
    """

    params: Params
    opt_state: Any
    env_keys: jax.Array
    env_state: core.EnvState
    obs: jax.Array
    rng: jax.Array
    obs_moments: norm.RunningMoments
    return_moments: norm.RunningMoments
    returns: jax.Array
    tally: EpisodeTally
    update: jax.Array


class Rollout(NamedTuple):
    """One rollout, (T, N, ...): normalised obs, unclipped actions, their log-probs, values,
    (normalised) rewards, episode ends after each step, time-limit ends among them and the
    normalised last observation of each step (before an autoreset)."""

    obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array
    done: jax.Array
    time_limit: jax.Array
    final_obs: jax.Array


def gae(reward: jax.Array, value: jax.Array, done: jax.Array, last_value: jax.Array,
        gamma: float, lam: float) -> tuple[jax.Array, jax.Array]:
    """Generalised advantage estimates and returns (T, N) from rewards, values and episode
    ends `done[t]` after step t (T, N), and the value of the observation after the last step
    (N,); as SB3's `RolloutBuffer.compute_returns_and_advantage`."""
    next_values = jnp.concatenate([value[1:], last_value[None]], axis=0)
    not_done = 1.0 - done.astype(value.dtype)
    delta = reward + gamma * next_values * not_done - value

    def backward(carry, inputs):
        d, nd = inputs
        adv = d + gamma * lam * nd * carry
        return adv, adv

    _, advantages = jax.lax.scan(backward, jnp.zeros_like(last_value), (delta, not_done),
                                 reverse=True)
    return advantages, advantages + value


def clipped_surrogate(log_prob: jax.Array, old_log_prob: jax.Array, advantage: jax.Array,
                      clip_range: float) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(policy loss, approximate KL, clip fraction) of PPO's clipped objective on a minibatch."""
    log_ratio = log_prob - old_log_prob
    ratio = jnp.exp(log_ratio)
    unclipped = advantage * ratio
    clipped = advantage * jnp.clip(ratio, 1.0 - clip_range, 1.0 + clip_range)
    loss = -jnp.mean(jnp.minimum(unclipped, clipped))
    approx_kl = jnp.mean((ratio - 1.0) - log_ratio)
    clip_fraction = jnp.mean((jnp.abs(ratio - 1.0) > clip_range).astype(jnp.float32))
    return loss, approx_kl, clip_fraction


def explained_variance(prediction: jax.Array, target: jax.Array) -> jax.Array:
    """1 - Var(target - prediction) / Var(target) (NaN when the target is constant)."""
    var = jnp.var(target)
    return jnp.where(var == 0, jnp.nan, 1.0 - jnp.var(target - prediction) / var)


def learning_rate_at(config: PPOConfig, update: jax.Array) -> jax.Array:
    """The step size of update `update` (0-based): SB3 sets it after the rollout, from the
    progress remaining 1 - steps_done / total_timesteps."""
    if config.lr_schedule == "constant":
        return jnp.asarray(config.learning_rate, jnp.float32)
    done = (update + 1).astype(jnp.float32) * config.rollout_size
    return config.learning_rate * jnp.maximum(1.0 - done / config.total_timesteps, 0.0)


class PPOTrainer:
    """The jitted `init` and `update` of `n_seeds` independent PPO runs trained together.

    Every `TrainState` leaf has a leading seed axis (S,). The policy, the normalisers and the
    learning are vmapped over it; the env step folds seeds and envs into one batch of S x N
    envs, so that the core's autoreset decides once per step for all of them (under vmap its
    `lax.cond` would evaluate both branches). Seed s depends only on its key: the same key
    gives the same run alone or beside others.

    With `env_axis`, `update` runs inside `shard_map` on a block of the envs (the mesh axis of
    that name splits them): normalisers and the action noise see the whole batch, each device
    steps its envs, and the rollouts are gathered so that every device of the axis takes the
    same minibatch steps as one device would (`agents.jaxrl.parallel`).
    """

    def __init__(self, config: PPOConfig, env_params: EnvParams, n_seeds: int = 1,
                 env_axis: str | None = None, kind: batching.CoreFunctions | None = None) -> None:
        if n_seeds < 1:
            raise ValueError(f"n_seeds must be >= 1, got {n_seeds}")
        self.config = config
        self.env_params = env_params
        self.n_seeds = n_seeds
        self.env_axis = env_axis
        self.kind = core_of(env_params) if kind is None else kind
        self.obs_size = int(self.kind.bounds(env_params)[0].shape[0])
        self.action_size = 1
        steps_per_update = config.n_epochs * config.n_minibatches

        def schedule(count: jax.Array) -> jax.Array:
            return learning_rate_at(config, count // steps_per_update)

        self.optimizer = optax.chain(optax.clip_by_global_norm(config.max_grad_norm),
                                     optax.adam(schedule, eps=ADAM_EPSILON))

    # ---------------------------------------------------------------- state
    def init(self, keys: jax.Array) -> TrainState:
        """Fresh runs from PRNG keys (S, 2): networks, optimizer, envs and normalisers.

        One seed after another (`lax.map`), not vmapped: vmapped, the orthogonal
        initialisation's QR factorisations become batched LAPACK calls, and jaxlib 0.10's
        CPU kernel for those shares a batch out over XLA's intra-op thread pool and waits for
        it from inside that pool; two such calls running at once (the policy's and the
        value's layers) can take every worker of a 2-thread pool and wait forever."""
        return jax.lax.map(self._init_one, keys)

    def _init_one(self, key: jax.Array) -> TrainState:
        c = self.config
        net_key, env_key, rng = jax.random.split(key, 3)
        params = init_params(net_key, c, self.obs_size, self.action_size)
        env_keys = jax.random.split(env_key, c.n_envs)
        env_keys, obs, env_state = self.kind.batched_reset(env_keys, self.env_params)
        obs_moments = norm.init_moments((self.obs_size,))
        if c.norm_obs:  # VecNormalize updates its statistics with the reset observations
            obs_moments = norm.update_moments(obs_moments, obs)
        zeros = jnp.zeros(c.n_envs, jnp.float32)
        return TrainState(params=params, opt_state=self.optimizer.init(params),
                          env_keys=env_keys, env_state=env_state, obs=obs, rng=rng,
                          obs_moments=obs_moments, return_moments=norm.init_moments(),
                          returns=zeros, tally=EpisodeTally(zeros, zeros, zeros),
                          update=jnp.zeros((), jnp.int32))

    def normalized(self, moments: norm.RunningMoments, obs: jax.Array) -> jax.Array:
        if not self.config.norm_obs:
            return obs
        return norm.normalize_obs(moments, obs, self.config.clip_obs)

    # ---------------------------------------------------------------- rollout
    def _act(self, state: TrainState, noise: jax.Array
             ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        """One seed's (normalised obs, action, log-prob, value) for its N envs; `noise`
        (N, A): standard normal draws of the actions."""
        obs_in = self.normalized(state.obs_moments, state.obs)
        mean, log_std, value = actor_critic(state.params, obs_in, self.config.activation)
        action = mean + jnp.exp(log_std) * noise
        return obs_in, action, gaussian_log_prob(mean, log_std, action), value

    def _observe(self, state: TrainState, step: batching.BatchedStep
                 ) -> tuple[TrainState, jax.Array, jax.Array, jax.Array, dict]:
        """One seed's state after its envs' `step`: normalisers, tally; (state, reward,
        time-limit ends, normalised final obs, ended-episode values)."""
        c = self.config
        done = step.terminated | step.truncated
        raw_reward = step.reward.astype(jnp.float32)
        obs_moments = (norm.update_moments(state.obs_moments, step.obs, self.env_axis)
                       if c.norm_obs else state.obs_moments)
        returns, return_moments, reward = state.returns, state.return_moments, raw_reward
        if c.norm_reward:
            returns = norm.update_returns(returns, raw_reward, c.gamma)
            return_moments = norm.update_moments(return_moments, returns, self.env_axis)
            reward = norm.scale_reward(return_moments, raw_reward, c.clip_reward)
        returns = jnp.where(done, 0.0, returns)
        time_limit = step.truncated & ~step.terminated
        final_obs = self.normalized(obs_moments, step.final_obs)

        error = step.info["header_error"].astype(jnp.float32)
        tally = EpisodeTally(state.tally.ret + raw_reward, state.tally.length + 1.0,
                             state.tally.header_sq + error * error)
        ended = {"done": done, "terminated": step.terminated, "ret": tally.ret,
                 "length": tally.length,
                 "header_rms": jnp.sqrt(tally.header_sq / jnp.maximum(tally.length, 1.0))}
        tally = EpisodeTally(*(jnp.where(done, 0.0, x) for x in tally))
        new_state = state._replace(env_keys=step.keys, env_state=step.state, obs=step.obs,
                                   obs_moments=obs_moments, return_moments=return_moments,
                                   returns=returns, tally=tally)
        return new_state, reward, time_limit, final_obs, ended

    def _env_step(self, state: TrainState, noise: jax.Array
                  ) -> tuple[TrainState, tuple[Rollout, dict]]:
        """One control step of all S x N envs; `noise` (S, N, A)."""
        obs_in, action, log_prob, value = jax.vmap(self._act)(state, noise)
        s, n = state.obs.shape[:2]  # this device's seeds and envs

        def fold(x: jax.Array) -> jax.Array:
            return x.reshape((s * n,) + x.shape[2:])

        def unfold(x: jax.Array) -> jax.Array:
            return x.reshape((s, n) + x.shape[1:])

        step = self.kind.autoreset_step(fold(state.env_keys),
                                        jax.tree_util.tree_map(fold, state.env_state),
                                        jnp.clip(fold(action)[:, 0], -1.0, 1.0),
                                        self.env_params)
        step = jax.tree_util.tree_map(unfold, step)
        state, reward, time_limit, final_obs, ended = jax.vmap(self._observe)(state, step)
        done = ended["done"]
        return state, (Rollout(obs_in, action, log_prob, value, reward, done, time_limit,
                               final_obs), ended)

    def update(self, state: TrainState) -> tuple[TrainState, dict[str, jax.Array]]:
        """One update of every seed: a rollout of n_steps x n_envs, then n_epochs of
        minibatch steps; metrics (S,) each (`METRIC_NAMES`). Pure: jit it (see
        `agents.jaxrl.parallel`)."""
        c = self.config
        keys = jax.vmap(lambda k: jax.random.split(k, 3))(state.rng)
        noise = jax.vmap(lambda k: jax.random.normal(
            k, (c.n_steps, c.n_envs, self.action_size)))(keys[:, 1])
        noise = self.local_envs(noise, axis=2)
        state, (rollout, ended) = jax.lax.scan(self._env_step, state,
                                               jnp.swapaxes(noise, 0, 1))
        # seed-major (S, T, N, ...), the whole env batch
        rollout, ended = jax.tree_util.tree_map(
            lambda x: self._all_envs(jnp.swapaxes(x, 0, 1), axis=2), (rollout, ended))
        last_obs = self._all_envs(state.obs, axis=1)
        state = state._replace(rng=keys[:, 0])
        if state.obs.shape[0] == 1:
            # the same computation without vmap's batching of the minibatch gathers
            one = jax.tree_util.tree_map(lambda x: x[0],
                                         (state, rollout, ended, last_obs, keys[:, 2]))
            return jax.tree_util.tree_map(lambda x: x[None], self._learn(*one))
        return jax.vmap(self._learn)(state, rollout, ended, last_obs, keys[:, 2])

    def local_envs(self, x: jax.Array, axis: int) -> jax.Array:
        """This device's block of the env axis `axis` of a whole-batch array."""
        if self.env_axis is None:
            return x
        n = self.config.n_envs // jax.lax.psum(1, self.env_axis)
        start = jax.lax.axis_index(self.env_axis) * n
        return jax.lax.dynamic_slice_in_dim(x, start, n, axis=axis)

    def _all_envs(self, x: jax.Array, axis: int) -> jax.Array:
        """The whole env axis `axis` from each device's block."""
        if self.env_axis is None:
            return x
        return jax.lax.all_gather(x, self.env_axis, axis=axis, tiled=True)

    # ---------------------------------------------------------------- update
    def _loss(self, params: Params, batch: dict[str, jax.Array]
              ) -> tuple[jax.Array, dict[str, jax.Array]]:
        c = self.config
        mean, log_std, value = actor_critic(params, batch["obs"], c.activation)
        log_prob = gaussian_log_prob(mean, log_std, batch["action"])
        advantage = batch["advantage"]
        if c.normalize_advantage:
            advantage = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
        policy_loss, approx_kl, clip_fraction = clipped_surrogate(
            log_prob, batch["log_prob"], advantage, c.clip_range)
        value_loss = jnp.mean((batch["returns"] - value) ** 2)
        entropy_loss = -gaussian_entropy(log_std)
        loss = policy_loss + c.ent_coef * entropy_loss + c.vf_coef * value_loss
        return loss, {"policy_loss": policy_loss, "value_loss": value_loss,
                      "entropy_loss": entropy_loss, "approx_kl": approx_kl,
                      "clip_fraction": clip_fraction}

    def _minibatch_step(self, carry: tuple[Params, Any], batch: dict[str, jax.Array]
                        ) -> tuple[tuple[Params, Any], dict[str, jax.Array]]:
        params, opt_state = carry
        grads, info = jax.grad(self._loss, has_aux=True)(params, batch)
        updates, opt_state = self.optimizer.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), info

    def _epoch(self, data: dict[str, jax.Array], carry: tuple[Params, Any, jax.Array], _: Any
               ) -> tuple[tuple[Params, Any, jax.Array], dict[str, jax.Array]]:
        """One pass over the rollout `data` in shuffled minibatches."""
        params, opt_state, rng = carry
        c = self.config
        rng, perm_key = jax.random.split(rng)
        order = permutation(perm_key, c.rollout_size)
        minibatches = jax.tree_util.tree_map(
            lambda x: x[order].reshape((c.n_minibatches, c.batch_size) + x.shape[1:]), data)
        (params, opt_state), info = jax.lax.scan(self._minibatch_step, (params, opt_state),
                                                 minibatches)
        return (params, opt_state, rng), info

    def _learn(self, state: TrainState, rollout: Rollout, ended: dict[str, jax.Array],
               last_obs: jax.Array, key: jax.Array) -> tuple[TrainState, dict[str, jax.Array]]:
        """One seed's GAE and n_epochs of minibatch updates on its rollout (T, N, ...) and
        the raw observations (N, D) after it."""
        c = self.config
        _, _, last_value = actor_critic(state.params,
                                        self.normalized(state.obs_moments, last_obs),
                                        c.activation)
        # a time-limit end is not a terminal state: bootstrap from its last observation (the
        # params are those of the rollout, so one batched pass gives every step's value)
        _, _, final_value = actor_critic(state.params, rollout.final_obs, c.activation)
        reward = rollout.reward + c.gamma * jnp.where(rollout.time_limit, final_value, 0.0)
        advantages, returns = gae(reward, rollout.value, rollout.done, last_value,
                                  c.gamma, c.gae_lambda)

        def flat(x: jax.Array) -> jax.Array:
            return x.reshape((c.rollout_size,) + x.shape[2:])

        data = {"obs": flat(rollout.obs), "action": flat(rollout.action),
                "log_prob": flat(rollout.log_prob), "advantage": flat(advantages),
                "returns": flat(returns)}
        (params, opt_state, _), info = jax.lax.scan(
            partial(self._epoch, data), (state.params, state.opt_state, key), None, c.n_epochs)
        state = state._replace(params=params, opt_state=opt_state, update=state.update + 1)
        metrics = {k: jnp.mean(v) for k, v in info.items()}
        metrics.update(episode_metrics(ended))
        metrics["explained_variance"] = explained_variance(rollout.value.ravel(),
                                                           returns.ravel())
        metrics["learning_rate"] = learning_rate_at(c, state.update - 1)
        metrics["std"] = jnp.mean(jnp.exp(params["log_std"]))
        return state, metrics


def episode_metrics(ended: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """Means over the episodes that ended in a rollout ((T, N) arrays of `_env_step`)."""
    done = ended["done"].astype(jnp.float32)
    count = jnp.sum(done)

    def mean(x: jax.Array) -> jax.Array:
        return jnp.where(count > 0, jnp.sum(x * done) / jnp.maximum(count, 1.0), jnp.nan)

    return {"episodes": count, "episode_return": mean(ended["ret"]),
            "episode_length": mean(ended["length"]),
            "episode_header_rms": mean(ended["header_rms"]),
            "episodes_terminated": jnp.sum(ended["terminated"].astype(jnp.float32))}

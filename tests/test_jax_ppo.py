"""The pieces of the JAX PPO (agents.jaxrl) against independent references: GAE against a
NumPy loop of SB3's recursion, the clipped loss against a hand computation, normalisation
against SB3's own RunningMeanStd and VecNormalize reward scaling, the Gaussian against SciPy,
the O(n) shuffle's statistics, the hyperparameter file reading and the file formats."""

from __future__ import annotations

import math
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from agents.common.hyperparams import load_hyperparams
from agents.jaxrl import normalization as norm
from agents.jaxrl.checkpoint import latest_state, load_tree, save_tree
from agents.jaxrl.config import PPOConfig
from agents.jaxrl.distributions import gaussian_entropy, gaussian_log_prob
from agents.jaxrl.networks import action_mean, actor_critic, init_params
from agents.jaxrl.policy import load_policy_arrays, save_policy
from agents.jaxrl.ppo import clipped_surrogate, explained_variance, gae, learning_rate_at
from agents.jaxrl.shuffle import permutation


def numpy_gae(reward, value, done, last_value, gamma, lam):
    """SB3's RolloutBuffer.compute_returns_and_advantage, written with episode_starts."""
    steps = reward.shape[0]
    episode_starts = np.concatenate([np.zeros((1,) + done.shape[1:]), done[:-1]], axis=0)
    advantages = np.zeros_like(reward)
    last = np.zeros_like(last_value)
    for t in reversed(range(steps)):
        if t == steps - 1:
            non_terminal, next_value = 1.0 - done[-1], last_value
        else:
            non_terminal, next_value = 1.0 - episode_starts[t + 1], value[t + 1]
        delta = reward[t] + gamma * next_value * non_terminal - value[t]
        last = delta + gamma * lam * non_terminal * last
        advantages[t] = last
    return advantages, advantages + value


def test_gae_equals_sb3_recursion():
    rng = np.random.default_rng(0)
    reward, value = rng.normal(size=(40, 5)), rng.normal(size=(40, 5))
    done = rng.random((40, 5)) < 0.1
    last_value = rng.normal(size=5)
    adv, ret = gae(jnp.asarray(reward), jnp.asarray(value), jnp.asarray(done),
                   jnp.asarray(last_value), 0.99, 0.95)
    ref_adv, ref_ret = numpy_gae(reward, value, done.astype(float), last_value, 0.99, 0.95)
    np.testing.assert_allclose(adv, ref_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, ref_ret, rtol=1e-5, atol=1e-5)
    # lambda 0 is the one-step TD error; at an episode end nothing is bootstrapped
    adv0, _ = gae(jnp.asarray(reward), jnp.asarray(value), jnp.asarray(done),
                  jnp.asarray(last_value), 0.9, 0.0)
    t, n = np.argwhere(done[:-1])[0]
    assert float(adv0[t, n]) == pytest.approx(reward[t, n] - value[t, n], abs=1e-5)


def test_clipped_surrogate_by_hand():
    old = jnp.zeros(4)
    new = jnp.log(jnp.asarray([1.5, 0.5, 1.1, 0.9]))  # ratios
    advantage = jnp.asarray([1.0, 1.0, -2.0, -2.0])
    loss, kl, clip_fraction = clipped_surrogate(new, old, advantage, 0.2)
    # min(r A, clip(r) A): 1.2, 0.5, -2.2, -1.8 -> loss = -mean
    assert float(loss) == pytest.approx(-(1.2 + 0.5 - 2.2 - 1.8) / 4, rel=1e-6)
    expected_kl = np.mean([r - 1 - math.log(r) for r in (1.5, 0.5, 1.1, 0.9)])
    assert float(kl) == pytest.approx(expected_kl, rel=1e-5)
    assert float(clip_fraction) == 0.5


def test_explained_variance():
    target = jnp.asarray([1.0, 2.0, 3.0, 4.0])
    assert float(explained_variance(target, target)) == 1.0
    assert float(explained_variance(jnp.full(4, 2.5), target)) == pytest.approx(0.0)
    assert np.isnan(float(explained_variance(target, jnp.ones(4))))


def test_observation_moments_equal_sb3_running_mean_std():
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    rng = np.random.default_rng(1)
    reference = RunningMeanStd(shape=(3,))
    moments = norm.init_moments((3,))
    for _ in range(20):
        batch = rng.normal(2.0, 3.0, size=(16, 3))
        reference.update(batch)
        moments = norm.update_moments(moments, jnp.asarray(batch, jnp.float32))
    np.testing.assert_allclose(moments.mean, reference.mean, rtol=1e-5)
    np.testing.assert_allclose(moments.var, reference.var, rtol=1e-4)
    assert float(moments.count) == pytest.approx(reference.count, rel=1e-6)
    obs = rng.normal(size=(5, 3)) * 50
    expected = np.clip((obs - reference.mean) / np.sqrt(reference.var + 1e-8), -10, 10)
    np.testing.assert_allclose(norm.normalize_obs(moments, jnp.asarray(obs, jnp.float32), 10.0),
                               expected, rtol=1e-4, atol=1e-4)


def test_reward_scaling_equals_vecnormalize():
    """The discounted-return statistics and the reward scale of VecNormalize's
    `_update_reward` / `normalize_reward`, episode ends included."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    rng = np.random.default_rng(2)
    gamma, n = 0.99, 6
    ret_rms, returns_ref = RunningMeanStd(shape=()), np.zeros(n)
    moments, returns = norm.init_moments(), jnp.zeros(n)
    for _ in range(50):
        reward = rng.random(n)
        done = rng.random(n) < 0.1
        returns_ref = returns_ref * gamma + reward
        ret_rms.update(returns_ref)
        expected = np.clip(reward / np.sqrt(ret_rms.var + 1e-8), -10, 10)
        returns_ref[done] = 0
        returns = norm.update_returns(returns, jnp.asarray(reward, jnp.float32), gamma)
        moments = norm.update_moments(moments, returns)
        scaled = norm.scale_reward(moments, jnp.asarray(reward, jnp.float32), 10.0)
        returns = jnp.where(jnp.asarray(done), 0.0, returns)
        np.testing.assert_allclose(scaled, expected, rtol=1e-4)


def test_gaussian_against_scipy():
    mean = jnp.asarray([[0.3, -1.0]])
    log_std = jnp.asarray([-1.0, 0.5])
    action = jnp.asarray([[0.1, 0.7]])
    expected = stats.norm.logpdf([0.1, 0.7], [0.3, -1.0], np.exp([-1.0, 0.5])).sum()
    assert float(gaussian_log_prob(mean, log_std, action)[0]) == pytest.approx(expected,
                                                                              rel=1e-5)
    entropy = stats.norm.entropy(scale=np.exp([-1.0, 0.5])).sum()
    assert float(gaussian_entropy(log_std)) == pytest.approx(entropy, rel=1e-5)


@pytest.mark.parametrize("n", [1, 2, 7, 64, 1000, 8192])
def test_permutation_is_a_bijection(n):
    perm = np.asarray(permutation(jax.random.PRNGKey(n), n))
    assert perm.dtype == np.int32 and np.array_equal(np.sort(perm), np.arange(n))


def test_permutation_statistics():
    """Over 4000 keys: every element's position is uniform (chi-square per element, mean
    over elements near its expectation), two given elements share a minibatch of 8 out of 64
    with probability 7/63, and keys give different orders."""
    n, draws = 64, 4000
    perms = np.asarray(jax.vmap(lambda k: permutation(k, n))(
        jax.random.split(jax.random.PRNGKey(7), draws)))
    positions = np.argsort(perms, axis=1)  # position of element e in draw d
    chi2 = [((np.bincount(positions[:, e], minlength=n) - draws / n) ** 2
             / (draws / n)).sum() for e in range(n)]
    assert abs(np.mean(chi2) - (n - 1)) < 4 * math.sqrt(2 * (n - 1) / n) + 3
    assert np.max(chi2) < stats.chi2.ppf(1 - 1e-4, n - 1)
    same = np.mean(positions[:, 0] // 8 == positions[:, 1] // 8)
    assert abs(same - 7 / 63) < 4 * math.sqrt((7 / 63) * (56 / 63) / draws)
    assert len({tuple(p) for p in perms[:100]}) == 100


def test_config_from_the_shipped_file():
    hp = load_hyperparams("ppo", "HempHarvesterStraight-v2")
    c = PPOConfig.from_hyperparams(hp)
    assert (c.total_timesteps, c.n_envs, c.n_steps, c.batch_size, c.n_epochs) == (
        1_500_000, 32, 256, 1024, 10)
    assert (c.learning_rate, c.lr_schedule, c.log_std_init) == (3e-4, "linear", -1.0)
    assert (c.pi_layers, c.vf_layers, c.activation) == ((64, 64), (64, 64), "Tanh")
    assert c.norm_obs and c.norm_reward and c.n_minibatches == 8 and c.n_updates == 184
    other = PPOConfig.from_hyperparams({
        "learning_rate": 1e-3, "normalize": False,
        "policy_kwargs": "dict(net_arch=[32], activation_fn=nn.ReLU, ortho_init=False)"})
    assert other.lr_schedule == "constant" and not other.norm_obs
    assert other.pi_layers == other.vf_layers == (32,) and other.activation == "ReLU"


@pytest.mark.parametrize("hp, message", [
    ({"use_sde": True}, "['use_sde'] not implemented"),
    ({"policy": "CnnPolicy"}, "MlpPolicy only"),
    ({"learning_rate": "lin_x"}, "lin_X needs a number"),
    ({"n_envs": 3, "n_steps": 10, "batch_size": 7}, "must divide n_envs x n_steps = 30"),
    ({"policy_kwargs": {"activation_fn": "nn.Softmax"}}, "unknown activation_fn"),
    ({"policy_kwargs": {"share_features_extractor": False}}, "not implemented"),
    ({"normalize": {"norm_obs": True, "epsilon": 1}}, "unknown key(s) ['epsilon']"),
])
def test_config_refuses_what_it_does_not_implement(hp, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")
                       .replace("(", r"\(").replace(")", r"\)")):
        PPOConfig.from_hyperparams(hp)


def test_learning_rate_follows_sb3_progress():
    """SB3 sets lr = lin_X(progress remaining) after each rollout: 1 - steps / total."""
    c = PPOConfig(total_timesteps=1000, n_envs=2, n_steps=100, batch_size=50,
                  learning_rate=3e-4, lr_schedule="linear")
    for update in range(5):
        expected = 3e-4 * (1 - (update + 1) * 200 / 1000)
        assert float(learning_rate_at(c, jnp.asarray(update))) == pytest.approx(expected)
    assert float(learning_rate_at(c, jnp.asarray(9))) == 0.0


def test_policy_file_round_trip(tmp_path):
    c = PPOConfig(n_envs=2, n_steps=4, batch_size=8, pi_layers=(8, 8), vf_layers=(4,))
    params = init_params(jax.random.PRNGKey(0), c, 17, 1)
    moments = norm.update_moments(norm.init_moments((17,)), jax.random.normal(
        jax.random.PRNGKey(1), (10, 17)))
    path = save_policy(tmp_path / "model.npz", params, moments)
    loaded, loaded_moments = load_policy_arrays(path)
    obs = jax.random.normal(jax.random.PRNGKey(2), (3, 17))
    mean, _, _ = actor_critic(params, obs, "Tanh")
    np.testing.assert_array_equal(action_mean(loaded, obs, "Tanh"), mean)
    np.testing.assert_array_equal(loaded_moments.var, moments.var)
    np.savez(tmp_path / "other.npz", a=np.zeros(2))
    with pytest.raises(ValueError, match="not a JAX policy file"):
        load_policy_arrays(tmp_path / "other.npz")


def test_checkpoint_round_trip_and_mismatch(tmp_path):
    tree = {"a": jnp.arange(3.0), "b": (jnp.ones((2, 2), jnp.int32), jnp.zeros(()))}
    save_tree(tmp_path / "ck" / "state_10_steps.npz", tree, num_timesteps=10)
    save_tree(tmp_path / "ck" / "state_30_steps.npz", tree, num_timesteps=30)
    path, steps = latest_state(tmp_path / "ck")
    assert steps == 30 and path.name == "state_30_steps.npz"
    restored, extra = load_tree(path, tree)
    assert extra == {"num_timesteps": 30}
    for x, y in zip(jax.tree_util.tree_leaves(restored), jax.tree_util.tree_leaves(tree),
                    strict=True):
        np.testing.assert_array_equal(x, y)
    wrong = {"a": jnp.arange(4.0), "b": (jnp.ones((2, 2), jnp.int32), jnp.zeros(()))}
    with pytest.raises(ValueError, match=r"tree:a is float(32|64)\[3\], the run.s state needs"):
        load_tree(path, wrong)
    with pytest.raises(ValueError, match="holds 3 arrays"):
        load_tree(path, {"a": jnp.zeros(1)})
    assert latest_state(tmp_path / "none") is None


def test_checkpoint_leaves_load_by_path_not_position(tmp_path):
    """Two same-shaped leaves that trade places in the tree (a renamed or reordered field) load
    into their own leaves, or are refused by name; files of positional leaves still load."""
    saved = {"critic": jnp.zeros(3), "actor": jnp.ones(3)}
    save_tree(tmp_path / "s.npz", saved)
    restored, _ = load_tree(tmp_path / "s.npz", {"actor": jnp.zeros(3), "critic": jnp.zeros(3)})
    np.testing.assert_array_equal(restored["actor"], np.ones(3))
    np.testing.assert_array_equal(restored["critic"], np.zeros(3))
    with pytest.raises(ValueError, match=r"not in the file: \['tree:policy'\]"):
        load_tree(tmp_path / "s.npz", {"policy": jnp.zeros(3), "critic": jnp.zeros(3)})
    np.savez(tmp_path / "old.npz", leaf_00000=np.ones(3), leaf_00001=np.zeros(3),
             meta_num_timesteps=np.asarray(7))
    restored, extra = load_tree(tmp_path / "old.npz", saved)  # tree order: actor, critic
    np.testing.assert_array_equal(restored["actor"], np.ones(3))
    assert extra == {"num_timesteps": 7}


def test_several_seeds_initialise_without_batched_lapack_calls():
    """The multi-seed init lowers its QR factorisations (the orthogonal initialisation) one
    matrix at a time: jaxlib 0.10's batched CPU LAPACK kernels wait on XLA's own thread pool
    from inside it, and two of them at once deadlocked `train.py --seeds 3-4` on 2 CPUs."""
    from agents.jaxrl.ppo import PPOTrainer
    from hemp_env.envs.common.env_params import make_env_params

    config = PPOConfig.from_hyperparams({"n_envs": 2, "n_steps": 8, "batch_size": 16})
    trainer = PPOTrainer(config, make_env_params(), n_seeds=2)
    keys = jax.random.split(jax.random.key(0), 2)
    text = jax.jit(trainer.init).lower(jax.random.key_data(keys)).as_text()
    calls = re.findall(r'custom_call @(lapack_\w+)\(.*?num_batch_dims = "(\d+)"', text)
    assert any("geqrf" in name for name, _ in calls), "no QR factorisation found"
    assert all(batch_dims == "0" for _, batch_dims in calls), calls

"""The JAX learners: PPO compiled end to end with the functional env, and the analytic policy
gradient through the differentiable simulator.

Modules (brax-like, one algorithm per file): `config` (PPOConfig from the hyperparameter files),
`networks`, `distributions`, `normalization`, `shuffle`, `ppo` (the PPO update), `parallel` (seeds
and envs on a device mesh), `evaluation` (held-out episodes inside jit), `apg` (APG's config,
episodes and update), `recurrent` (the GRU), `checkpoint` (training-state files), `policy` (a
trained network as an evaluation policy). Their runs are `agents.training.jax_ppo_experiment` and
`agents.training.apg_experiment`; the residual-on-LQI task they learn on is
`agents.control.lqi_residual`. Needs the `jax` extra (optax).
"""

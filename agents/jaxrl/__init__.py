"""The JAX backend of `train.py`: PPO compiled end to end with the functional env.

Modules: `config` (PPOConfig from the hyperparameter files), `networks`, `distributions`,
`normalization`, `shuffle`, `ppo` (the trainer), `parallel` (seeds and envs on a device mesh),
`evaluation` (held-out episodes inside jit), `checkpoint`, `policy` (a trained JAX run as an
evaluation policy), `experiment` (run folders). Needs the `jax` extra (optax).
"""

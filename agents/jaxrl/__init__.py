"""The JAX backend of `train.py`: PPO compiled end to end on the functional env.

Modules: `config` (PPOConfig from the hyperparameter files), `networks`, `distributions`,
`normalization`, `ppo` (the trainer), `parallel` (seeds vmapped, sharding over devices),
`checkpoint`, `experiment` (run folders), `policy` (a trained JAX run as an evaluation policy).
"""

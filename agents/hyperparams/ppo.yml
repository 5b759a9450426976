# PPO hyperparameters per env id (rl-zoo style). Override any entry from the command line:
#   python train.py --hyperparams learning_rate=1e-4 policy_kwargs.net_arch=[128,128]
HempHarvesterStraight-v2: &default
  n_timesteps: !!float 1.5e6
  n_envs: 32
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true}
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_3e-4  # linear decay to 0 over training
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: {pi: [64, 64], vf: [64, 64]}
    activation_fn: tanh
    log_std_init: -1.0
# HempHarvesterCurved-v2 (curved rows): the same settings
HempHarvesterCurved-v2: *default

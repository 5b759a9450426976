HempHarvesterStraight-v2:
  n_timesteps: 2000000
  n_envs: 32
  policy: MlpPolicy
  normalize:
    norm_obs: true
    norm_reward: false
  n_steps: 512
  batch_size: 1024
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: lin_2e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch:
      pi:
      - 64
      - 64
      vf:
      - 64
      - 64
    activation_fn: tanh
    log_std_init: -2.5
  use_sde: true
  sde_sample_freq: 16
  residual_scale: 0.1

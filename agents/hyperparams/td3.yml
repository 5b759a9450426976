# TD3 hyperparameters per env id (rl-zoo style); see ppo.yml for overrides.
HempHarvesterStraight-v2:
  n_timesteps: !!float 3e5
  n_envs: 8
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 10000
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  noise_type: normal
  noise_std: 0.1
  policy_kwargs:
    net_arch: [128, 128]

HempHarvesterField-v1:
  n_envs: 16
  n_updates: 150
  learning_rate: 0.001
  lr_schedule: linear
  max_grad_norm: 1.0
  layers:
  - 64
  - 64
  activation: Tanh
  smooth_weight: 0.0
  clip_obs: 10.0
  residual_scale: 0.3
  steering_rate_weight: 0.005
  double_cut_weight: 1
  history: 4
  batch_loss: log
  headland_weight: 0.001

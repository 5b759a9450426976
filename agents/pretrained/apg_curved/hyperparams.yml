HempHarvesterCurved-v1:
  n_envs: 32
  n_updates: 300
  learning_rate: 0.001
  lr_schedule: linear
  max_grad_norm: 1.0
  layers:
  - 64
  activation: Tanh
  smooth_weight: 0.0
  clip_obs: 10.0
  residual_scale: 0.3
  history: 0
  steering_rate_weight: 0.002
  batch_loss: log
  gru_size: 32

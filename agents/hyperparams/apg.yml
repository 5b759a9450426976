# APG hyperparameters per env id (agents.jaxrl.apg.APGConfig fields). Override any entry:
#   python train.py --backend jax --algo apg --hyperparams learning_rate=3e-4 n_updates=500
HempHarvesterStraight-v1: &default
  n_envs: 32            # episodes per gradient step
  n_updates: 300        # gradient steps (300 x 32 x 600 = 5.76 M env steps)
  learning_rate: 1.0e-3 # Adam, decayed linearly to 0
  lr_schedule: linear
  max_grad_norm: 1.0
  layers: [64, 64]
  activation: Tanh
  smooth_weight: 0.0    # weight of the mean squared steering-angle change per step (rad^2)
  clip_obs: 10.0
  residual_scale: 0.3   # the correction's authority on top of LQI (command units)
  steering_rate_weight: 0.002  # m^2 per (rad/s)^2 of steering-rate mean square in the objective
  # also (defaults): history: 0 (a frame stack of K observations), gru_size: 0 (GRU units
  # after the trunk)
# HempHarvesterCurved-v1 (curved rows; the residual's LQI works about the row's steady turn;
# the steering-rate weight that keeps the shipped agent's steering at LQI's or below)
HempHarvesterCurved-v1:
  <<: *default
  steering_rate_weight: 0.005
# HempHarvesterField-v1 (a whole field: passes and headland turns, 2 passes a ~2000-step
# episode; the objective is the header's error on the passes, counted twice left of the pass
# line where it is also double cut, and, weighted by headland_weight, C1's offset from the
# turn path: about 15 cm RMS under LQI against the passes' 1 cm)
HempHarvesterField-v1:
  <<: *default
  n_envs: 16
  n_updates: 150        # 150 x 16 x 2000 = 4.8 M env steps
  double_cut_weight: 1.0
  steering_rate_weight: 0.005
  history: 4
  batch_loss: log
  headland_weight: 0.001

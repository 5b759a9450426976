# APG hyperparameters per env id (agents.jaxrl.apg.APGConfig fields). Override any entry:
#   python train.py --backend jax --algo apg --hyperparams learning_rate=3e-4 n_updates=500
HempHarvesterStraight-v2: &default
  n_envs: 32            # episodes per gradient step
  n_updates: 300        # gradient steps (300 x 32 x 600 = 5.76 M env steps)
  learning_rate: 1.0e-3 # Adam, decayed linearly to 0
  lr_schedule: linear
  max_grad_norm: 1.0
  layers: [64]          # the trunk before the GRU
  activation: Tanh
  smooth_weight: 0.0    # weight of the mean squared steering-angle change per step (rad^2)
  clip_obs: 10.0
  residual_scale: 0.3   # the correction's authority on top of LQI (command units)
  steering_rate_weight: 0.002  # m^2 per (rad/s)^2 of steering-rate mean square in the objective
  gru_size: 32          # GRU units after the trunk (0: an MLP); also history: 0 (a frame
                        # stack of K observations)
# HempHarvesterCurved-v2 (curved rows; the residual's LQI works about the row's steady turn;
# the mean log of the episodes' objectives as the batch loss, as the shipped agent)
HempHarvesterCurved-v2:
  <<: *default
  batch_loss: log
# HempHarvesterField-v2 (a whole field: passes and headland turns, 2 passes a ~2000-step
# episode; the objective is the header's error on the passes, counted twice left of the pass
# line where it is also double cut, and, weighted by headland_weight, C1's offset from the
# turn path: about 15 cm RMS under LQI against the passes' 1 cm)
HempHarvesterField-v2:
  <<: *default
  n_envs: 16
  n_updates: 150        # 150 x 16 x 2000 = 4.8 M env steps
  double_cut_weight: 1.0
  steering_rate_weight: 0.005
  layers: [64, 64]      # an MLP with a frame stack (the GRU was not shipped here)
  gru_size: 0
  history: 4
  batch_loss: log
  headland_weight: 0.001

"""Training: one experiment skeleton (`experiment`) that the trainers plug into: `sb3`
(stable-baselines3 PPO, SAC, TD3), `jax_ppo` (PPO compiled with the env, several seeds at once)
and `apg` (analytic policy gradient through the simulator); `settings` holds `TrainArgs`.
"""

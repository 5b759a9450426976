"""Classical steering controllers, all with SB3's `predict`; no learning code.

`lqr` (straight trim, linear model, LQR/LQI design and the LQI law for numpy and JAX), `mpc`
(constrained linear MPC with a Kalman filter and the row preview, and its offset-free form with
disturbance states), `lqi_tuned` (LQI with the shipped gradient-tuned gain factors, `data/`),
`baselines` (fixed and calibrated angle, Stanley, pure pursuit), `row_reference` (curvature
preview and the steady turn of curved rows), `fix_aware` (dead reckoning through GNSS faults),
`lqi_residual` (the residual-on-LQI task: its functional core over any task's core, a Gymnasium
wrapper and the trained residual as a policy) and `qp_check` (the MPC's exact QP, dev extra).
The gain factors of `lqi_tuned` are tuned by gradient in `agents.tuning.lqi` (optax).
"""

"""Tuning of the classical controllers by gradient through the differentiable simulator: `lqi`
(LQI's gain factors, the `lqi_tuned` baseline of `agents.control.lqi_tuned`; optax, the jax
extra, so outside `agents.control`, which imports no learning code)."""

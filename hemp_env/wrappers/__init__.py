"""Front ends over the functional environment: Gymnasium `Env` and `VectorEnv`, the SB3
`VecEnv` adapter (needs stable-baselines3; import `hemp_env.wrappers.sb3_vec` explicitly), the
gymnax 1.x environment (needs gymnax; `hemp_env.wrappers.gymnax_env`), the host-boundary
packing and the top-down renderer."""

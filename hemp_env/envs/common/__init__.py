"""What every task shares: `env_params` (`EnvParams`: physics, scenario, reward, timing), the
stages of a step (`disturbances`, `noise`, `gnss`, `actuator`, `observation`, `rewards`), the
batched machinery (`batching`: key protocol, same-step autoreset, `CoreFunctions`) and the
factory of every task's jitted entry points (`jitted`)."""

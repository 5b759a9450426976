"""HempHarvesterStraight-v2, the straight row: `core` (`EnvState`, the stages of a step that the
curved-row and field cores reuse, `STRAIGHT_CORE`); its params are `EnvParams`
(`hemp_env.envs.common.env_params`)."""

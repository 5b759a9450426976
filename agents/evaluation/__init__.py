"""Evaluation: episodes of any policy on the same held-out seeds, their metrics and reports.

`rollout` (batched episodes with the true states), `metrics`, `plots`, `report` (table and
report folder), `policies` (policy specs, the shipped agents, loading trained runs),
`compare` (`evaluate`: every policy on the same episodes), `foresight` (the reference that
knows each episode's future).
"""

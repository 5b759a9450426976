"""The base layer of `agents`: what every other layer shares and nothing of learning or control.

`episodes` (seed ranges and the episode key protocol), `tasks` (the env params of an env id,
scenario, row and aggregate), `runs` (the run-folder format), `hyperparams` (hyperparameter
files and the value forms every backend reads alike).
"""

#!/usr/bin/env bash
# Create .venv (if missing) and install hemp_env with its training (SB3 and JAX) and test extras.
# torch is pinned to the CPU build first; the project's own range accepts it.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet "torch==2.13.0"
.venv/bin/python -m pip install --quiet -e ".[train,jax,tune,export,dev]"

"""Test configuration: float64 everywhere so that accuracy assertions are meaningful.

The default float32 path is checked separately in a subprocess (test_simulate_inputs.py).
"""

import jax

jax.config.update("jax_enable_x64", True)

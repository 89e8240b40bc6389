"""jaxwear: differentiable simulation of the wear of diamond-tool metal matrices by a slurry.

Importing jaxwear switches JAX to float64 (``jax_enable_x64``): the lubrication and wear solvers
need it. All quantities are SI (m, s, Pa, N, kg) unless a name says otherwise.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"

# --- rheology, flow-curve and scratch calibration (foundation) ---

# --- mesoscale: microstructure, debris, roughness ---

# --- mesoscale: contact laws ---

# --- macroscale: grid, geometry, classical Reynolds ---
from ._geometry import Gap as Gap
from ._geometry import PyramidDiamond as PyramidDiamond
from ._geometry import thesis_gap as thesis_gap
from ._grid import Grid as Grid

# --- macroscale: film, generalised Reynolds, cavitation ---

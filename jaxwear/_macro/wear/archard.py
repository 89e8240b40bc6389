"""Plain Archard wear with a constant specific wear rate (B.31–B.32), for comparison."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array

from ..._validation import check_nonnegative, check_positive
from .base import AbstractWearLaw

__all__ = ["ArchardWearLaw"]


class ArchardWearLaw(AbstractWearLaw):
    """``dh/dt = k_w p |v_r|`` with a constant ``k_w``.

    **Arguments:**

    - `k_w`: specific wear rate, 1/Pa (= m^3 N^-1 m^-1; 1 mm^3/(N m) = 1e-9 1/Pa), >= 0.
      ``1 / H*`` (H* = 6.39 GPa) is the multiscale law's value at saturation.
    - `R_d`: debris radius, m (> 0; default 10 um, Tab. B-9): slip read at ``z = h - R_d``.
    """

    k_w: Array
    R_d: Array

    def __init__(self, k_w, R_d=10e-6):
        check_nonnegative("k_w", k_w, "1/Pa")
        check_positive("R_d", R_d, "m")
        self.k_w = jnp.asarray(k_w, jnp.float64)
        self.R_d = jnp.asarray(R_d, jnp.float64)

    def specific_wear_rate(self, pressure: Array) -> Array:
        return jnp.broadcast_to(self.k_w, jnp.shape(pressure))

"""Cavitation strategies of the Reynolds solve.

The thesis states no cavitation condition: it solves the Reynolds equation for a pressure of
either sign and plots and wears with ``p+ = max(p, 0)`` only (DESIGN.md §5). jaxwear's
:class:`NoCavitation` is exactly that: the pressure field is the unconstrained solution, and the
quantities that drive wear (and the load the thesis reports) use ``p+``.

:class:`JFOCavitation` is the mass-conserving alternative (Jakobsson-Floberg-Olsson, in Elrod and
Adams's void-fraction form): the film ruptures where the pressure would fall below the cavity
pressure, the cavity carries only the liquid the Couette flow brings, and the film re-forms where
that liquid fills the gap again. It is a complementarity problem in the pressure and the void
fraction, solved by :mod:`jaxwear._macro.reynolds.jfo`.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._validation import is_concrete

__all__ = ["AbstractCavitation", "JFOCavitation", "NoCavitation"]


class AbstractCavitation(eqx.Module):
    """A cavitation strategy: how the solved pressure is turned into the pressure that loads
    the surfaces and wears the matrix."""

    mass_conserving: eqx.AbstractClassVar[bool]

    @abc.abstractmethod
    def wear_pressure(self, pressure: Array) -> Array:
        """The pressure (Pa) that loads the surfaces and drives wear, same shape."""


class NoCavitation(AbstractCavitation):
    """The thesis's choice: no condition in the solve; loads and wear use ``max(p, 0)``."""

    mass_conserving: ClassVar[bool] = False

    def wear_pressure(self, pressure: Array) -> Array:
        return jnp.maximum(pressure, 0.0)


class JFOCavitation(AbstractCavitation):
    """Mass-conserving cavitation (JFO / Elrod-Adams complementarity,
    :mod:`jaxwear._macro.reynolds.jfo`).

    **Arguments:**

    - `cavitation_pressure`: gauge pressure in a cavity, Pa, <= 0 (default 0: the ambient
      pressure of the domain boundary, the same threshold as the thesis's ``p+``). An array:
      the solve is differentiable with respect to it, and changing it does not recompile.

    The solution carries a void fraction ``1 - theta``; loads and wear use ``max(p, 0)`` (the
    pressure is >= `cavitation_pressure` everywhere).
    """

    mass_conserving: ClassVar[bool] = True
    cavitation_pressure: Float[Array, ""]

    def __init__(self, cavitation_pressure=0.0):
        p = cavitation_pressure
        if is_concrete(p):
            ok = np.ndim(p) == 0 and np.isfinite(float(p)) and float(p) <= 0.0
            if not ok:
                raise ValueError(
                    f"cavitation_pressure = {p!r} Pa must be a finite scalar <= 0 (gauge "
                    "pressure in a cavity; the domain boundary is at the ambient pressure 0)"
                )
        self.cavitation_pressure = jnp.asarray(p, jnp.float64)

    def wear_pressure(self, pressure: Array) -> Array:
        return jnp.maximum(pressure, 0.0)

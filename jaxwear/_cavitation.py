"""Cavitation strategies of the Reynolds solve.

The thesis states no cavitation condition: it solves the Reynolds equation for a pressure of
either sign and plots and wears with ``p+ = max(p, 0)`` only (DESIGN.md §5). jaxwear's
:class:`NoCavitation` is exactly that: the pressure field is the unconstrained solution, and the
quantities that drive wear (and the load the thesis reports) use ``p+``.

A mass-conserving strategy (Elrod-Adams / JFO complementarity ``p >= 0, 1 - theta >= 0,
p (1 - theta) = 0``) is the other strategy the design names; it is not part of this release
(see docs/reynolds_generalised.md).
"""

from __future__ import annotations

import abc

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array

__all__ = ["AbstractCavitation", "NoCavitation"]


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

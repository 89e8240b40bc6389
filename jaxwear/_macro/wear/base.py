"""The wear law as a strategy: ``dh/dt = k_w(p) p |v_r|`` (B.32, B.43) on the exposed matrix.

A wear law turns the wearing pressure ``p`` (Pa, ``p+`` or JFO's pressure) and the slip speed
``|v_r|`` of a debris grain against the segment (m/s, B.33–B.35) into a recession rate of the
matrix (m/s). Laws differ in the specific wear rate ``k_w`` (1/Pa = m^3 / (N m)): constant for
Archard (:class:`~jaxwear._macro.wear.archard.ArchardWearLaw`), a function of the local pressure
for the thesis's multiscale law (:class:`~jaxwear._macro.wear.multiscale.MultiscaleWearLaw`).
Every law also carries the debris radius ``R_d`` (m): the grain's centre sits at
``z = h - R_d`` (B.33), where the slip velocity is read.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array

__all__ = ["AbstractWearLaw"]


class AbstractWearLaw(eqx.Module):
    """A wear law ``dh/dt = k_w(p) p |v_r|``.

    Subclasses give ``R_d`` (debris radius, m) and :meth:`specific_wear_rate`; they may give
    :meth:`attack_angle` and :meth:`saturated` (the default: no attack angle, never saturated).
    """

    R_d: eqx.AbstractVar[Array]

    @abc.abstractmethod
    def specific_wear_rate(self, pressure: Array) -> Array:
        """``k_w`` (1/Pa, i.e. m^3 N^-1 m^-1) at the wearing pressure `pressure` (Pa, >= 0)."""

    def attack_angle(self, pressure: Array) -> Array:
        """Attack angle ``theta_d`` (rad) at `pressure` (Pa); NaN for laws without one."""
        return jnp.full(jnp.shape(pressure), jnp.nan)

    def saturated(self, pressure: Array) -> Array:
        """True where the attack angle is capped at pi/2 (boolean, same shape as `pressure`)."""
        return jnp.zeros(jnp.shape(pressure), bool)

    def hardness(self) -> Array:
        """The matrix hardness the law assumes, Pa (``inf`` for a law without one): a film
        pressure above it would make the matrix yield (flagged by the transient's fields)."""
        return jnp.asarray(jnp.inf)

    def rate(self, pressure: Array, slip_speed: Array) -> Array:
        """Recession rate ``k_w(p) p |v_r|`` (m/s).

        `pressure`: Pa, >= 0; `slip_speed`: m/s.
        """
        p = jnp.maximum(pressure, 0.0)
        return self.specific_wear_rate(p) * p * slip_speed

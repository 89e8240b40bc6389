"""The thesis's multiscale specific wear rate (B.37–B.41).

A debris grain of radius ``R_d`` carries the load of a square ``4 R_d^2`` of the film (B.40),
``F_d = 4 R_d^2 p``. Its characteristic asperity (radius ``r_d*``, B.22) ploughs the matrix in
fully plastic contact over its front half (B.39): ``F_d = H* pi a_d^2 / 2`` with the scratch
hardness ``H*`` (B.7), so the half contact width is ``a_d = sqrt(8 R_d^2 p / (pi H*))``. The
groove is a circular segment of the asperity (B.37), ``V_d = r_d*^2 (2 theta - sin 2 theta)/2``,
and ``k_w = V_d / F_d`` gives (B.41)

    k_w = (2 theta_d - sin 2 theta_d) / (pi sin^2 theta_d) / H*.

Attack angle (B.38), two readings, both available (``attack_angle_law``):

- ``"consistent"``: ``sin theta_d = a_d / r_d*`` (DESIGN.md §5: the units of B.38 say so);
- ``"printed"``: B.38 exactly as printed, ``sin theta_d = a_d / r_d*^2`` with both lengths in
  micrometres, i.e. ``a_d * (1 um) / r_d*^2`` in SI.

Where ``a_d >= r_d*`` (resp. the printed ratio >= 1) the asperity is buried: the attack angle
saturates at pi/2 and ``k_w = 1 / H*``. The consistent reading saturates above
``p = pi H* r_d*^2 / (8 R_d^2)`` (134 kPa for the thesis's values), the printed one above
``pi H* r_d*^4 / (8 R_d^2 (1 um)^2)`` (713 Pa): most of the wearing area. :meth:`saturated`
says where, and the transient reports the saturated fraction of the wearing area.

Written in ``s = sin theta_d`` (so no arcsin derivative blows up at the cap):

    k_w H* = 2 (arcsin s - s sqrt(1 - s^2)) / (pi s^2),

whose numerator has the derivative ``4 s^2 / sqrt(1 - s^2)``: the law has a square-root cusp at
``s = 1`` (one-sided derivative infinite from below, zero from above). The formulation here
keeps the exact law and makes its gradient finite everywhere it is evaluated: a double
``where`` keeps the unsaturated branch away from ``s >= 1`` (there ``k_w`` is the constant
``1/H*``, derivative zero in ``p``), and from ``p = 0`` (``a_d ~ sqrt(p)``).
Below ``s = 1e-2`` the series ``(2/pi)(2s/3 + s^3/5 + 3 s^5/28)`` replaces the difference
``arcsin s - s sqrt(1 - s^2)``, which cancels there (truncation ~ s^6 relative).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jaxtyping import Array

from ..._validation import check_positive
from .base import AbstractWearLaw

__all__ = ["MultiscaleWearLaw", "ATTACK_ANGLE_LAWS"]

ATTACK_ANGLE_LAWS = ("consistent", "printed")
_MICROMETRE = 1e-6  # the unit B.38 is printed in, m
_SERIES_BELOW = 1e-2


class MultiscaleWearLaw(AbstractWearLaw):
    """The thesis's multiscale wear law (B.37–B.43), see the module notes.

    **Arguments:**

    - `H_star`: scratch hardness after many passes, Pa (> 0; default 6.39 GPa, B.7 / Fig. B-9).
    - `r_d`: radius of the characteristic asperity ``r_d*``, m (> 0; default 0.073 um).
    - `R_d`: debris radius, m (> 0; default 10 um, Tab. B-9's mean diameter 20 um).
    - `attack_angle_law`: ``"consistent"`` (default, ``a_d / r_d*``) or ``"printed"``
      (B.38 as printed, ``a_d / r_d*^2`` in um). Held as data (a 0/1 array, `printed`), not as
      a static switch: both readings share one compiled transient (a recompilation of the
      film-in-time program costs minutes).
    """

    H_star: Array
    r_d: Array
    R_d: Array
    printed: Array

    def __init__(self, H_star=6.39e9, r_d=0.073e-6, R_d=10e-6, attack_angle_law="consistent"):
        check_positive("H_star", H_star, "Pa")
        check_positive("r_d", r_d, "m")
        check_positive("R_d", R_d, "m")
        if attack_angle_law not in ATTACK_ANGLE_LAWS:
            raise ValueError(f"attack_angle_law = {attack_angle_law!r}: choose one of "
                             f"{ATTACK_ANGLE_LAWS} (sin theta_d = a_d/r_d*, or B.38 as printed, "
                             "a_d/r_d*^2 with lengths in um)")
        self.H_star = jnp.asarray(H_star, jnp.float64)
        self.r_d = jnp.asarray(r_d, jnp.float64)
        self.R_d = jnp.asarray(R_d, jnp.float64)
        self.printed = jnp.asarray(attack_angle_law == "printed")

    @property
    def attack_angle_law(self) -> str:
        """``"consistent"`` or ``"printed"`` (needs a concrete `printed`)."""
        return "printed" if bool(self.printed) else "consistent"

    def hardness(self) -> Array:
        """``H*``, Pa: the front contact of B.39 is fully plastic at this hardness."""
        return self.H_star

    def _length(self) -> Array:
        # sin theta = a_d L / r_d*^2 with L = r_d* (consistent) or 1 um (printed)
        return jnp.where(self.printed, _MICROMETRE, self.r_d)

    def contact_half_width(self, pressure: Array) -> Array:
        """``a_d`` (m) from B.39–B.40 at `pressure` (Pa; 0 where ``p <= 0``)."""
        p = jnp.asarray(pressure, jnp.float64)
        pos = p > 0.0
        p_safe = jnp.where(pos, p, 1.0)
        return jnp.where(pos, jnp.sqrt(8.0 * self.R_d**2 * p_safe / (math.pi * self.H_star)), 0.0)

    def sine_attack_angle(self, pressure: Array) -> Array:
        """``sin theta_d`` before the cap at 1 (dimensionless; > 1 where saturated)."""
        return self.contact_half_width(pressure) * self._length() / self.r_d**2

    def saturation_pressure(self) -> Array:
        """Pressure above which ``theta_d = pi/2`` (Pa)."""
        a_sat = self.r_d**2 / self._length()
        return math.pi * self.H_star * a_sat**2 / (8.0 * self.R_d**2)

    def saturated(self, pressure: Array) -> Array:
        return self.sine_attack_angle(pressure) >= 1.0

    def attack_angle(self, pressure: Array) -> Array:
        s = self.sine_attack_angle(pressure)
        below = s < 1.0
        return jnp.where(below, jnp.arcsin(jnp.where(below, s, 0.0)), 0.5 * math.pi)

    def specific_wear_rate(self, pressure: Array) -> Array:
        return _dimensionless_k(self.sine_attack_angle(pressure)) / self.H_star


def _dimensionless_k(s: Array) -> Array:
    """``k_w H* = (2 theta - sin 2 theta) / (pi sin^2 theta)`` with ``sin theta = min(s, 1)``."""
    small = s < _SERIES_BELOW
    mid = (~small) & (s < 1.0)
    s_mid = jnp.where(mid, s, 0.5)
    exact = 2.0 * (jnp.arcsin(s_mid) - s_mid * jnp.sqrt(1.0 - s_mid**2)) / (math.pi * s_mid**2)
    s_small = jnp.where(small, s, 0.0)
    series = (2.0 / math.pi) * (2.0 * s_small / 3.0 + s_small**3 / 5.0 + 3.0 * s_small**5 / 28.0)
    return jnp.where(small, series, jnp.where(mid, exact, 1.0))

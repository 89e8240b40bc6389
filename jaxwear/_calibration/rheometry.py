"""Rheometry and the dimensionless film groups (thesis B.1, B.1.1, B.30).

The measurement side of the rheology: solid fraction of a slurry from its masses (B.1), the
cone–plate conversion of torque and angular velocity to stress and shear rate (B.1.1), and the
characteristic shear rate, Newtonian-equivalent viscosity, Herschel–Bulkley number and
dimensionless viscosity of the B.30 form (sign of its exponent corrected).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._rheology import AbstractRheology, Bingham, HerschelBulkley, Papanastasiou, _f
from .._validation import check_positive

__all__ = [
    "solid_fraction",
    "cone_plate",
    "characteristic_shear_rate",
    "newtonian_equivalent_viscosity",
    "herschel_bulkley_number",
    "dimensionless_viscosity",
]



def solid_fraction(
    m_debris: ArrayLike,
    m_water: ArrayLike,
    rho_debris: ArrayLike = 2650.0,
    rho_water: ArrayLike = 1000.0,
) -> Float[Array, "..."]:
    """Volumetric solid fraction of a slurry, ``SF = V_d / (V_d + V_w)`` (B.1).

    **Arguments:** ``m_debris``, ``m_water``: masses of debris and water (any common unit,
    > 0); ``rho_debris``, ``rho_water``: densities, kg/m^3 (defaults 2650 and 1000).

    **Returns:** SF, dimensionless in (0, 1). Example: 50/40 -> 0.3205.
    """
    for name, v, u in (
        ("m_debris", m_debris, "kg"),
        ("m_water", m_water, "kg"),
        ("rho_debris", rho_debris, "kg/m^3"),
        ("rho_water", rho_water, "kg/m^3"),
    ):
        check_positive(name, v, u)
    vd = _f(m_debris) / _f(rho_debris)
    vw = _f(m_water) / _f(rho_water)
    return vd / (vd + vw)


def cone_plate(
    torque: ArrayLike, omega: ArrayLike, radius: ArrayLike, cone_angle: ArrayLike
) -> tuple[Float[Array, "..."], Float[Array, "..."]]:
    """Cone–plate rheometer conversion: ``tau = 3T/(2 pi R^3)``, ``g = omega/phi`` (B.1.1).

    **Arguments:** ``torque``: torque T, N m; ``omega``: angular velocity, rad/s;
    ``radius``: cone radius R, m (> 0); ``cone_angle``: cone angle phi, rad (> 0, small).

    **Returns:** ``(shear_stress, shear_rate)`` in Pa and 1/s, broadcast shapes.
    """
    check_positive("radius", radius, "m")
    check_positive("cone_angle", cone_angle, "rad")
    tau = 3.0 * _f(torque) / (2.0 * jnp.pi * _f(radius) ** 3)
    g = _f(omega) / _f(cone_angle)
    return tau, g


def characteristic_shear_rate(u1: ArrayLike, u2: ArrayLike, h: ArrayLike) -> Float[Array, "..."]:
    """Characteristic shear rate of the film, ``gdot* = (u2 - u1) / (h/2)`` (B.30).

    **Arguments:** ``u1``, ``u2``: wall velocities, m/s; ``h``: film thickness, m (> 0).

    **Returns:** ``gdot*``, 1/s.
    """
    check_positive("h", h, "m")
    return (_f(u2) - _f(u1)) / (0.5 * _f(h))


def newtonian_equivalent_viscosity(
    rheology: AbstractRheology, u1: ArrayLike, u2: ArrayLike, h: ArrayLike
) -> Float[Array, "..."]:
    """Newtonian-equivalent viscosity ``eta_N = C gdot*^(n-1)`` (B.30).

    **Arguments:** ``rheology``: the flow curve (its power-law part ``C``, ``n`` is used);
    ``u1``, ``u2``: wall velocities, m/s (``u2 != u1``); ``h``: film thickness, m.

    **Returns:** ``eta_N``, Pa s. SF 32 % (C = 5.26, n = 0.48), h = 80 um, 2.67 m/s -> 0.0163.
    """
    gs = jnp.abs(characteristic_shear_rate(u1, u2, h))
    return rheology.consistency * gs ** (rheology.flow_index - 1.0)


def herschel_bulkley_number(
    rheology: HerschelBulkley | Papanastasiou | Bingham,
    u1: ArrayLike,
    u2: ArrayLike,
    h: ArrayLike,
) -> Float[Array, "..."]:
    """Herschel–Bulkley number ``HB = tau_y / (eta_N gdot*) = tau_y / (C gdot*^n)`` (B.30).

    The thesis prints ``tau_y / gdot*^n / eta_N``, which is not dimensionless; the form used
    here is the one that makes B.30 an exact rewriting of B.23 and reduces to the Bingham
    number ``tau_y / (eta_N gdot*)`` for n = 1, as the thesis states.

    **Arguments:** ``rheology`` with a yield stress; ``u1``, ``u2`` m/s; ``h`` m.

    **Returns:** HB, dimensionless.
    """
    gs = jnp.abs(characteristic_shear_rate(u1, u2, h))
    eta_n = newtonian_equivalent_viscosity(rheology, u1, u2, h)
    return rheology.tau_y / (eta_n * gs)


def dimensionless_viscosity(
    rheology: Papanastasiou, shear_rate: ArrayLike, u1: ArrayLike, u2: ArrayLike, h: ArrayLike
) -> Float[Array, "..."]:
    """Dimensionless HBP viscosity (B.30, sign of the exponent corrected).

    ``eta_bar = (1 - exp(-m_bar |g_bar|)) HB / |g_bar| + |g_bar|^(n-1)`` with
    ``g_bar = g / gdot*``, ``m_bar = m gdot*``; equals ``viscosity(g) / eta_N``.

    **Arguments:** ``rheology``: a :class:`Papanastasiou` law; ``shear_rate``: 1/s (!= 0);
    ``u1``, ``u2``: m/s; ``h``: m.

    **Returns:** ``eta / eta_N``, dimensionless, shape of ``shear_rate``.
    """
    gs = jnp.abs(characteristic_shear_rate(u1, u2, h))
    gbar = jnp.abs(_f(shear_rate)) / gs
    mbar = rheology.m * gs
    hb = herschel_bulkley_number(rheology, u1, u2, h)
    return -jnp.expm1(-mbar * gbar) * hb / gbar + gbar ** (rheology.flow_index - 1.0)

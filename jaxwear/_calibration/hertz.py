"""Hertz equivalence of the 3D scratch experiment and the 2D numerical scratch (C.19–C.23).

The numerical scratch of C.3.2 is 2D; its load per unit length is chosen so that its Hertz peak
pressure equals that of the 3D sphere-on-flat experiment. Tab. C-8 is not self-consistent
(DESIGN.md §5): its inputs give a 3D half-width of 14.8 um, not the printed 10.48 um.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._validation import check_positive, check_range

__all__ = ["HertzEquivalence", "hertz_equivalent_load_2d"]


@dataclasses.dataclass(frozen=True)
class HertzEquivalence:
    """3D experiment -> 2D numerical scratch at equal Hertz peak pressure (C.19–C.23).

    Fields (SI): ``E_star_3d`` (Pa, thesis convention ``1/E* = (1/2) sum (1 - nu^2)/E``),
    ``a_3d`` (m), ``p_max`` (Pa), ``E_star_2d`` (Pa), ``load_2d`` (N/m), ``a_2d`` (m).
    """

    E_star_3d: float
    a_3d: float
    p_max: float
    E_star_2d: float
    load_2d: float
    a_2d: float


def hertz_equivalent_load_2d(
    F_s: float = 10.0,
    R_s: float = 100e-6,
    E_m: float = 210e9,
    nu_m: float = 0.31,
    E_i: float = float("inf"),
    nu_i: float = 0.07,
    modulus_2d: str = "thesis",
) -> HertzEquivalence:
    """2D load per unit length with the same Hertz peak pressure as the 3D sphere contact.

    3D (C.19–C.21): ``1/E* = (1/2)((1 - nu_i^2)/E_i + (1 - nu_m^2)/E_m)``,
    ``a = (1.5 R F / E*)^(1/3)``, ``p_max = 1.5 F / (pi a^2)``. 2D (C.22–C.23):
    ``p_max = sqrt(E*_2D F_2D / (pi R))`` so ``F_2D = p_max^2 pi R / E*_2D``, half-width
    ``a_2D = sqrt(4 R F_2D / (pi E*_2D))``.

    ``modulus_2d = "thesis"`` uses the thesis's ``1/E*_2D = (1 - nu_i)/E_i + (1 - nu_m)/E_m``;
    ``"plane_strain"`` the textbook plane-strain combination ``(1 - nu^2)/E``.
    DESIGN.md §5: Tab. C-8's a = 10.48 um is inconsistent; the formulas give a = 14.8 um, which
    reproduces its p_max = 2.18e4 MPa.

    **Arguments:** ``F_s``: 3D load, N; ``R_s``: tip radius, m; ``E_m``, ``nu_m``: matrix
    Young modulus (Pa) and Poisson ratio; ``E_i``, ``nu_i``: indenter (default rigid);
    ``modulus_2d``: see above.

    **Returns:** :class:`HertzEquivalence`.
    """
    check_positive("F_s", F_s, "N")
    check_positive("R_s", R_s, "m")
    check_positive("E_m", E_m, "Pa")
    check_range("nu_m", nu_m, -1.0, 0.5, lo_open=True, hi_open=True)
    check_range("nu_i", nu_i, -1.0, 0.5, lo_open=True, hi_open=True)
    if not (E_i > 0):
        raise ValueError(f"E_i = {E_i:.6g} Pa must be > 0 (inf for a rigid indenter)")
    if modulus_2d not in ("thesis", "plane_strain"):
        raise ValueError(f"modulus_2d = {modulus_2d!r}: choose 'thesis' or 'plane_strain'")
    inv_i = 0.0 if np.isinf(E_i) else 1.0 / E_i
    inv3 = 0.5 * ((1 - nu_i**2) * inv_i + (1 - nu_m**2) / E_m)
    E3 = 1.0 / inv3
    a3 = (1.5 * R_s * F_s / E3) ** (1.0 / 3.0)
    p_max = 1.5 * F_s / (np.pi * a3**2)
    if modulus_2d == "thesis":
        inv2 = (1 - nu_i) * inv_i + (1 - nu_m) / E_m
    else:
        inv2 = (1 - nu_i**2) * inv_i + (1 - nu_m**2) / E_m
    E2 = 1.0 / inv2
    F2 = p_max**2 * np.pi * R_s / E2
    a2 = np.sqrt(4.0 * R_s * F2 / (np.pi * E2))
    return HertzEquivalence(
        E_star_3d=float(E3), a_3d=float(a3), p_max=float(p_max), E_star_2d=float(E2),
        load_2d=float(F2), a_2d=float(a2),
    )

"""The entry point :func:`generate_microstructure`: seeds, Inverse Monte Carlo, cleaning and the
bond list of a periodic matrix strip."""

from __future__ import annotations

import math

import numpy as np

from ..._validation import check_positive, check_range
from .bonds import _assemble
from .inverse_monte_carlo import _inverse_monte_carlo, lognormal_parameters
from .mesh import _Mesh
from .structure import Microstructure

__all__ = ["generate_microstructure"]


def generate_microstructure(
    seed: int,
    *,
    length: float = 200e-6,
    thickness: float = 20e-6,
    base_thickness: float = 30e-6,
    mean_diameter: float = 2.3e-6,
    cv: float = 0.54,
    ks_tolerance: float | None = None,
    max_moves: int = 20000,
    min_edge_fraction: float = 0.05,
    min_angle_deg: float = 30.0,
    node_spacing: float = 0.1e-6,
    throw: bool = True,
) -> Microstructure:
    """Generate the degradable matrix layer: periodic bounded Voronoi + Inverse Monte Carlo.

    Steps: (1) ``n = round(length * thickness / E[pi d^2 / 4])`` seeds uniformly at random,
    with ``E[d^2] = mean^2 (1 + cv^2)`` for the lognormal target; (2) Inverse Monte Carlo: one
    seed moved at a time, a move kept iff it lowers the Cramer-von Mises distance between the
    grains' equivalent diameters and the target lognormal, until the Kolmogorov-Smirnov
    statistic is <= `ks_tolerance` or `max_moves` moves were tried; (3) cleaning: edges shorter
    than ``min_edge_fraction * mean_diameter`` collapsed, then corners sharper than
    `min_angle_deg` opened by moving their vertex; (4) the bond list and its contact nodes.

    **Arguments**
    - `seed`: seed of ``numpy.random.default_rng`` (same seed, same microstructure).
    - `length`: strip length L_x, the x period (m).
    - `thickness`: degradable-layer thickness h_m (m).
    - `base_thickness`: thickness h_b of the non-degradable base (m); geometry only.
    - `mean_diameter`: target mean equivalent diameter d_m (m).
    - `cv`: target coefficient of variation of the equivalent diameter (-).
    - `ks_tolerance`: KS statistic at which the Inverse Monte Carlo stops (-). Default
      ``0.68 / sqrt(n)``, half the 5 % critical value ``1.36 / sqrt(n)`` of the KS test for n
      grains (0.0249 for the default 745-grain strip).
    - `max_moves`: most seed moves tried.
    - `min_edge_fraction`: edges shorter than this fraction of `mean_diameter` are removed (-).
    - `min_angle_deg`: smallest interior grain angle aimed for (degrees).
    - `node_spacing`: largest distance between contact nodes along a bond (m).
    - `throw`: raise ``RuntimeError`` if the KS tolerance is not reached within `max_moves`
      (default); with False the microstructure is returned with ``report.converged = False``.

    **Returns** a :class:`Microstructure`; its `report` gives the KS statistics reached.
    """
    check_positive("length", length, "m")
    check_positive("thickness", thickness, "m")
    check_positive("base_thickness", base_thickness, "m")
    check_positive("mean_diameter", mean_diameter, "m")
    check_range("cv", cv, 0.0, 3.0, unit="-", lo_open=True)
    check_range("max_moves", max_moves, 0, 1e9, unit="moves")
    check_range("min_edge_fraction", min_edge_fraction, 0.0, 0.5, unit="-")
    check_range("min_angle_deg", min_angle_deg, 0.0, 60.0, unit="degrees")
    check_positive("node_spacing", node_spacing, "m")
    mean_area = 0.25 * math.pi * mean_diameter**2 * (1.0 + cv * cv)
    n = int(round(length * thickness / mean_area))
    if n < 4:
        raise ValueError(
            f"the strip length x thickness = {length:.3g} m x {thickness:.3g} m holds only {n} "
            f"grains of mean_diameter = {mean_diameter:.3g} m: make the strip larger or the grains "
            "smaller (need >= 4)"
        )
    if ks_tolerance is None:
        ks_tolerance = 0.68 / math.sqrt(n)
    check_range("ks_tolerance", ks_tolerance, 0.0, 1.0, unit="-", lo_open=True)
    rng = np.random.default_rng(seed)
    seeds = rng.random((n, 2)) * [length, thickness]
    spacing = math.sqrt(length * thickness / n)
    margin = min(6.0 * spacing, 0.5 * length)
    mu, sigma = lognormal_parameters(mean_diameter, cv)
    seeds, ks0, ks_imc, moves, accepted, _ = _inverse_monte_carlo(
        rng,
        seeds,
        length,
        thickness,
        margin,
        mu,
        sigma,
        ks_tolerance,
        max_moves,
        0.5 * spacing,
        spacing,
    )

    if throw and ks_imc > ks_tolerance:
        raise RuntimeError(
            f"Inverse Monte Carlo did not reach ks_tolerance = {ks_tolerance:.4g} in "
            f"max_moves = {max_moves} moves (KS = {ks_imc:.4g}, {n} grains): raise max_moves or "
            "ks_tolerance, or pass throw=False"
        )
    mesh = _Mesh(seeds, length, thickness, margin)
    collapsed = mesh.collapse_short_edges(min_edge_fraction * mean_diameter)
    opened, left = mesh.open_acute_angles(
        math.radians(min_angle_deg), min_edge_fraction * mean_diameter
    )
    return _assemble(
        mesh,
        seeds,
        mu,
        sigma,
        node_spacing,
        base_thickness,
        ks_tolerance,
        ks0,
        ks_imc,
        moves,
        accepted,
        collapsed,
        opened,
        left,
    )

"""Starting pressures of the Newton iterations (generalised and JFO Reynolds solves), as values.

- :class:`CouetteStart` (default): one Newton step from ``p = 0``, i.e. the classical solve with
  the conductances of the film linearised about pure Couette flow at every face point (tangent
  viscosity along the sliding direction, secant across it).
- :class:`B30Start`: the classical solution with the single viscosity of the rheology at
  ``|u2 - u1| / (h_c / 2)`` (B.30's ``eta_N``), ``h_c`` the largest gap; it starts a
  shear-thinning yield-stress film far above its solution (kept for comparison).
- :class:`WarmStart`: a given pressure (``solve_reynolds(initial_pressure=...)``), e.g. the
  solution of the previous wear step; the Newton forcing then follows the relative residual
  (quadratic convergence from close by).

``NewtonSettings(start="couette")`` and ``start="b30"`` remain accepted (:func:`as_start`).
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..finite_volume import classical_conductances, conductances, couette_rhs
from ..geometry import FaceGaps
from ..grid import Grid
from .classical import linear_solve

__all__ = ["AbstractStart", "B30Start", "CouetteStart", "WarmStart", "as_start"]


class AbstractStart(eqx.Module):
    """How a Newton iteration on the film pressure starts.

    `warm` (class variable): whether the start is a given pressure close to the solution (the
    forcing term of the inexact Newton steps then follows ``||r|| / ||b_ref||`` instead of
    ``sqrt(||r|| / ||r_0||)``, and the JFO start treats cells at the cavity pressure as void).
    """

    warm: eqx.AbstractClassVar[bool]

    @abc.abstractmethod
    def pressure(self, grid: Grid, fg: FaceGaps, rheology, u1, u2, smoother) -> Array:
        """The starting pressure, Pa, ``(ny, nx)`` (no gradient flows through it)."""

    def forcing(self, nr, n0, bnorm):
        """Unclipped forcing term of a Newton step at residual norm `nr` (`n0` that of the
        start, `bnorm` the reference norm ``||b_ref||``)."""
        return nr / bnorm if self.warm else jnp.sqrt(nr / n0)


class CouetteStart(AbstractStart):
    """One Newton step from ``p = 0``: the film linearised about pure Couette flow.

    At ``p = 0`` every film is in simple shear at ``g_c = |u2 - u1| / h`` and carries the Couette
    flux ``h (u1 + u2) / 2`` whatever the fluid. A small pressure gradient along the sliding
    direction changes the shear rate to first order and meets the tangent viscosity
    ``eta_t = dtau/dg (g_c)``; one across it only turns the stress and meets the secant viscosity
    ``eta_s = tau(g_c) / g_c``. So the exact Jacobian of the flux at ``p = 0`` is
    ``dq_x/dg_x = -h^3 / (12 eta_t)``, ``dq_y/dg_y = -h^3 / (12 eta_s)`` point by point, and the
    start is the classical solve with those conductances (for a Newtonian fluid: the classical
    solution). B.30's single secant ``eta_N`` overestimates the pressure of a shear-thinning,
    yield-stress film by ``eta_s / eta_t`` (~55x for n = 0.2, tau_y = 500 Pa), and Newton then
    creeps down the ``q ~ g^(1/n)`` flux law from far above.
    """

    warm: ClassVar[bool] = False

    def pressure(self, grid, fg, rheology, u1, u2, smoother):
        du = jnp.abs(u2 - u1)

        def rate(h):
            return jnp.maximum(du / h, 1e-3)

        def tangent(h):
            g = rate(h)
            return jax.jvp(rheology.stress, (g,), (jnp.ones_like(g),))[1]

        def secant(h):
            g = rate(h)
            return rheology.stress(g) / g

        kx = fg.mean_x(fg.hx**3 / (12.0 * tangent(fg.hx)))
        ky = fg.mean_y(fg.hy**3 / (12.0 * secant(fg.hy)))
        Kx, Ky = conductances(grid, kx, ky)
        b = couette_rhs(grid, fg, u1, u2)
        p, _, _, _ = linear_solve(grid, Kx, Ky, b, rtol=1e-8, max_iter=100, smoother=smoother)
        return jax.lax.stop_gradient(p)


class B30Start(AbstractStart):
    """Classical solution with ``eta_N = tau(g*)/g*``, ``g* = |u2 - u1| / (h_c / 2)`` (B.30)."""

    warm: ClassVar[bool] = False

    def pressure(self, grid, fg, rheology, u1, u2, smoother):
        h_c = jnp.max(fg.h)
        rate = jnp.maximum(jnp.abs(u2 - u1) / (0.5 * h_c), 1e-3)
        eta = rheology.stress(rate) / rate
        Kx, Ky = classical_conductances(grid, fg, eta)
        b = couette_rhs(grid, fg, u1, u2)
        p, _, _, _ = linear_solve(grid, Kx, Ky, b, rtol=1e-8, max_iter=100, smoother=smoother)
        return jax.lax.stop_gradient(p)


class WarmStart(AbstractStart):
    """A given starting pressure `pressure` (Pa, ``(ny, nx)``), and optionally a void fraction
    `void` (-, ``(ny, nx)``, used by the mass-conserving solve only), not differentiated;
    changing their values does not recompile."""

    warm: ClassVar[bool] = True
    pressure_field: Float[Array, "ny nx"]
    void_field: Float[Array, "ny nx"] | None

    def __init__(self, pressure, void=None):
        self.pressure_field = jax.lax.stop_gradient(jnp.asarray(pressure, jnp.float64))
        self.void_field = (
            None if void is None else jax.lax.stop_gradient(jnp.asarray(void, jnp.float64))
        )

    def pressure(self, grid, fg, rheology, u1, u2, smoother):
        return jax.lax.stop_gradient(self.pressure_field)


_BY_NAME = {"couette": CouetteStart, "b30": B30Start}


def as_start(start) -> AbstractStart:
    """An :class:`AbstractStart` from itself or its former name (``"couette"``, ``"b30"``)."""
    if isinstance(start, AbstractStart):
        return start
    if isinstance(start, str) and start in _BY_NAME:
        return _BY_NAME[start]()
    raise ValueError(
        f"NewtonSettings.start = {start!r}; valid: CouetteStart(), B30Start() or the names "
        "'couette', 'b30' (a given pressure goes to solve_reynolds(initial_pressure=...))")

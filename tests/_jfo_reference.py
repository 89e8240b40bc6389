"""Exact 1D JFO film of a converging-diverging gap (no re-formation): the Swift-Stieber solution.

Shared by tests/test_cavitation.py and benchmarks/bench_reynolds_cavitation.py, with the gap
module that poses the same film to jaxwear.
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import scipy.integrate as si
import scipy.optimize as so


class CosineGap(eqx.Module):
    """A gap along x only: h = h0 (1 + eps cos(2 pi x / lx)) (m), converging then diverging."""

    h0: float
    eps: float
    lx: float

    def __call__(self, x, y, worn=None):
        return self.h0 * (1.0 + self.eps * jnp.cos(2.0 * jnp.pi * x / self.lx)) + 0.0 * y


def swift_stieber(eps, eta, u, h0, lx):
    """Film ``h = h0 (1 + eps cos(2 pi x / lx))`` on [0, lx], wall speeds 0 and `u` (m/s),
    viscosity `eta` (Pa s), p = 0 at x = 0 (flooded inlet).

    dp/dx = 6 eta u (h - h*)/h^3, p(0) = 0, p = dp/dx = 0 at the rupture x_c, h* = h(x_c);
    beyond x_c the void fraction is 1 - h*/h (mass conservation). Integrals by scipy's adaptive
    quadrature on the dimensionless form, x_c by brentq.

    **Returns:** ``(x_c, p, s)``: the rupture (m) and functions of x (m) giving the pressure (Pa)
    and the void fraction.
    """
    H = lambda t: 1 + eps * np.cos(2 * np.pi * t)  # noqa: E731

    def integral(xi, hs):
        return si.quad(lambda t: (H(t) - hs) / H(t) ** 3, 0.0, xi, epsabs=1e-14, epsrel=1e-12,
                       limit=200)[0]

    xi_c = so.brentq(lambda xc: integral(xc, H(xc)), 0.5 + 1e-12, 1 - 1e-12, xtol=1e-15,
                     rtol=1e-14)
    Hs = H(xi_c)
    scale = 6 * eta * u * lx / h0**2

    def p(x):
        xi = x / lx
        return 0.0 if xi >= xi_c else scale * integral(xi, Hs)

    def s(x):
        x = np.asarray(x)
        return np.where(x / lx > xi_c, 1 - Hs / H(x / lx), 0.0)

    return xi_c * lx, p, s

"""Finite-volume operators: gradients, divergence, the SPD diffusion operator."""

import jax.numpy as jnp
import numpy as np

from jaxwear._macro.finite_volume import (
    apply_diffusion,
    conductances,
    diffusion_diagonal,
    diffusion_matrix_scipy,
    divergence,
    face_gradients,
)
from jaxwear._macro.grid import Grid


def _graded(n_scale):
    # smoothly graded unit square, refined by scaling the spacing function (same map)
    return Grid.graded(0.0, 1.0, 0.0, 1.0, h_min=0.02 / n_scale, growth=1 + 0.2 / n_scale,
                       h_max=0.1 / n_scale, x_focus=(0.3,), y_focus=(0.6,), multiple=1)


def _p(x, y):
    return np.sin(np.pi * x) * np.sin(2 * np.pi * y)


def _dpdx(x, y):
    return np.pi * np.cos(np.pi * x) * np.sin(2 * np.pi * y)


def _dpdy(x, y):
    return 2 * np.pi * np.sin(np.pi * x) * np.cos(2 * np.pi * y)


def test_face_gradients_second_order_on_graded_grids():
    errs, hs = [], []
    for k in (1, 2, 4):
        g = _graded(k)
        X, Y = (np.asarray(a) for a in g.meshgrid())
        fg = face_gradients(g, jnp.asarray(_p(X, Y)))
        # exact values at the face midpoints
        xf, yc = np.meshgrid(np.asarray(g.x_faces), np.asarray(g.y_centres))
        xc, yf = np.meshgrid(np.asarray(g.x_centres), np.asarray(g.y_faces))
        e = max(
            np.max(np.abs(fg.xface_gx - _dpdx(xf, yc))),
            np.max(np.abs(fg.xface_gy - _dpdy(xf, yc))),
            np.max(np.abs(fg.yface_gy - _dpdy(xc, yf))),
            np.max(np.abs(fg.yface_gx - _dpdx(xc, yf))),
        )
        errs.append(e)
        hs.append(float(jnp.max(g.dx)))
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    # max-norm face gradients of a smooth field on a smooth graded map: second order (p'' = 0
    # on the boundary here, so the half-cell boundary difference is second order too)
    assert order > 1.9, (errs, order)


def test_divergence_of_linear_flux_is_exact():
    g = _graded(1)
    X, Y = g.meshgrid()
    xf, yc = jnp.meshgrid(g.x_faces, g.y_centres)
    xc, yf = jnp.meshgrid(g.x_centres, g.y_faces)
    # q = (2x + 1, -3y + 5): div q = -1 everywhere, cell integral = -area (exact for FV)
    d = divergence(g, 2 * xf + 1, -3 * yf + 5)
    np.testing.assert_allclose(d, -g.cell_area, rtol=1e-10, atol=1e-16)
    # a constant flux has zero net outflow
    np.testing.assert_allclose(divergence(g, jnp.ones(xf.shape), jnp.ones(xc.shape)), 0.0,
                               atol=1e-15)


def test_apply_diffusion_consistent_symmetric_and_matches_scipy():
    g = _graded(1)
    rng = np.random.default_rng(1)
    kx = rng.uniform(0.5, 2.0, (g.ny, g.nx + 1))
    ky = rng.uniform(0.5, 2.0, (g.ny + 1, g.nx))
    Kx, Ky = conductances(g, kx, ky)
    p = jnp.asarray(rng.standard_normal(g.shape))
    v = jnp.asarray(rng.standard_normal(g.shape))
    fg = face_gradients(g, p)
    # A p == divergence of the diffusive flux -k grad p (same discretisation)
    np.testing.assert_allclose(apply_diffusion(g, Kx, Ky, p),
                               divergence(g, -kx * fg.xface_gx, -ky * fg.yface_gy),
                               rtol=1e-12, atol=1e-12)
    Ap, Av = apply_diffusion(g, Kx, Ky, p), apply_diffusion(g, Kx, Ky, v)
    np.testing.assert_allclose(jnp.vdot(v, Ap), jnp.vdot(p, Av), rtol=1e-12)
    assert float(jnp.vdot(p, Ap)) > 0
    A = diffusion_matrix_scipy(Kx, Ky)
    np.testing.assert_allclose(A @ np.asarray(p).ravel(), np.asarray(Ap).ravel(), rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(A.diagonal(), np.asarray(diffusion_diagonal(Kx, Ky)).ravel(),
                               rtol=1e-14)

"""Grids, the pyramid-diamond gap (B.24-B.28) and Gauss sampling of the gap along faces."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

from jaxwear._macro.geometry import (
    Gap,
    PyramidDiamond,
    dimensionless_gap,
    face_gaps,
    gauss_points,
    interpolate_cells,
    thesis_gap,
)
from jaxwear._macro.grid import Grid

B = 187.5e-6  # b = L_D / 2 of Tab. B-4, m


def test_uniform_grid_properties():
    g = Grid.uniform(-1.0, 3.0, 0.0, 2.0, 8, 4)
    assert (g.nx, g.ny, g.shape) == (8, 4, (4, 8))
    np.testing.assert_allclose(g.dx, 0.5, rtol=0, atol=1e-15)
    np.testing.assert_allclose(g.x_centres[0], -0.75, atol=1e-15)
    np.testing.assert_allclose(np.asarray(g.x_dist)[[0, 1, -1]], [0.25, 0.5, 0.25], atol=1e-15)
    # cell areas tile the domain exactly (up to rounding)
    np.testing.assert_allclose(jnp.sum(g.cell_area), 8.0, rtol=1e-14)


def test_graded_grid_spacing_and_growth():
    h_min, growth = 1e-6, 1.15
    g = Grid.graded(-1e-3, 1e-3, -5e-4, 5e-4, h_min=h_min, growth=growth, h_max=1e-4,
                    x_focus=(0.0, 3e-4), y_focus=(0.0,), multiple=16)
    dx = np.asarray(g.dx)
    assert g.nx % 16 == 0 and g.ny % 16 == 0
    assert g.x_faces[0] == -1e-3 and g.x_faces[-1] == 1e-3
    # rounding the cell count up shrinks the spacing a little: min spacing <= h_min, and not
    # much below it (16 extra cells at most over > 100 cells)
    assert 0.8 * h_min < dx.min() <= h_min * (1 + 1e-9)
    assert dx.max() <= 1e-4 * (1 + 1e-9)
    # neighbour ratio bounded by the requested growth (the map is smooth; 2 % slack for the
    # density quadrature and the rescaling of the count)
    ratio = np.maximum(dx[1:] / dx[:-1], dx[:-1] / dx[1:])
    assert ratio.max() < growth * 1.02
    # the second focus is resolved as well
    i = np.argmin(np.abs(np.asarray(g.x_centres) - 3e-4))
    assert dx[i] < 1.5 * h_min


def test_graded_refinement_doubles_cells():
    kw = dict(x_focus=(0.0,), y_focus=(0.0,), multiple=1)
    g1 = Grid.graded(-1.0, 1.0, -1.0, 1.0, h_min=0.02, growth=1.2, h_max=0.2, **kw)
    g2 = Grid.graded(-1.0, 1.0, -1.0, 1.0, h_min=0.01, growth=1.1, h_max=0.1, **kw)
    assert abs(g2.nx / g1.nx - 2.0) < 0.05


def test_grid_bad_input():
    with pytest.raises(ValueError, match="x_max"):
        Grid.uniform(1.0, 0.0, 0.0, 1.0, 4, 4)
    with pytest.raises(ValueError, match="h_min"):
        Grid.graded(0.0, 1.0, 0.0, 1.0, h_min=-1.0, x_focus=(0.5,), y_focus=(0.5,))
    with pytest.raises(ValueError, match="growth"):
        Grid.graded(0.0, 1.0, 0.0, 1.0, h_min=0.01, growth=3.0, x_focus=(0.5,), y_focus=(0.5,))
    with pytest.raises(ValueError, match="increasing"):
        Grid(np.array([0.0, 2.0, 1.0]), np.array([0.0, 1.0]))


def test_gap_matches_dimensionless_B28():
    gap = thesis_gap()
    rng = np.random.default_rng(0)
    X, Y = rng.uniform(-3, 3, (2, 1000))
    np.testing.assert_allclose(gap(X * B, Y * B) / 80e-6, dimensionless_gap(X, Y, 0.01),
                               rtol=1e-13)
    # tip and far field
    np.testing.assert_allclose(gap(0.0, 0.0), 0.8e-6, rtol=1e-14)
    np.testing.assert_allclose(gap(2 * B, 0.0), 80e-6, rtol=1e-14)
    # the pyramid meets the matrix at |x|+|y| = b (1 - delta/h_c0)
    np.testing.assert_allclose(gap(0.99 * B * 0.5, 0.99 * B * 0.5), 80e-6, rtol=1e-12)


def test_pyramid_rotation_position_and_several_diamonds():
    d0 = PyramidDiamond(375e-6, 1e-6, h_c0=80e-6)
    d90 = PyramidDiamond(375e-6, 1e-6, h_c0=80e-6, angle=np.pi / 2)
    d45 = PyramidDiamond(375e-6, 1e-6, h_c0=80e-6, angle=np.pi / 4)
    x, y = 50e-6, 20e-6
    np.testing.assert_allclose(d0.surface(x, y), d90.surface(x, y), rtol=1e-12)  # square symmetry
    # rotated by 45 deg the level sets are squares aligned with the axes: max norm * sqrt(2)
    np.testing.assert_allclose(d45.surface(x, y),
                               np.sqrt(2) * max(abs(x), abs(y)) * float(d0.tan_beta) + 1e-6,
                               rtol=1e-12)
    a = PyramidDiamond(375e-6, 1e-6, h_c0=80e-6, x0=-4e-4)
    b = PyramidDiamond(375e-6, 2e-6, tan_beta=0.5, x0=4e-4, y0=1e-4)
    gap = Gap(80e-6, [a, b])
    np.testing.assert_allclose(gap(-4e-4, 0.0), 1e-6, rtol=1e-14)
    np.testing.assert_allclose(gap(4e-4, 1e-4), 2e-6, rtol=1e-14)
    np.testing.assert_allclose(gap(0.0, 0.0), 80e-6, rtol=1e-14)
    # a worn matrix recedes; the diamond does not wear
    np.testing.assert_allclose(gap(0.0, 0.0, 5e-6), 85e-6, rtol=1e-14)
    np.testing.assert_allclose(gap(-4e-4, 0.0, 5e-6), 1e-6, rtol=1e-14)


def test_geometry_bad_input():
    with pytest.raises(ValueError, match="L_D"):
        PyramidDiamond(-1.0, 1e-6, h_c0=1e-5)
    with pytest.raises(ValueError, match="exactly one"):
        PyramidDiamond(1e-4, 1e-6)
    with pytest.raises(ValueError, match="h_c0"):
        Gap(0.0, ())


def test_gauss_points_and_face_gap_shapes():
    t, w = gauss_points(3)
    np.testing.assert_allclose(w.sum(), 1.0, rtol=1e-15)
    np.testing.assert_allclose(np.sum(w * t**5), 1 / 6, rtol=1e-14)  # exact up to degree 5
    grid = Grid.uniform(-2 * B, 2 * B, -B, B, 8, 6)
    fg = face_gaps(thesis_gap(), grid, n_quad=3)
    assert fg.hx.shape == (3, 6, 9) and fg.hy.shape == (3, 7, 8) and fg.h.shape == (6, 8)


def _exact_face_mean(f, a, b, kinks):
    pts = [k for k in kinks if a < k < b]
    val, _ = quad(f, a, b, points=pts or None, epsabs=0, epsrel=1e-13, limit=200)
    return val / (b - a)


def test_gauss_face_means_across_kinks():
    """mean(h^3) along faces crossing pyramid edges and the diamond/matrix border: the Gauss
    rule is exact on smooth faces and converges (error ~ ds^2 at a slope jump) on kinked ones."""
    gap = thesis_gap()
    hc, tb, dl = 80e-6, 80e-6 / B, 0.8e-6
    x_face = 0.3 * B  # an x-face; along it h(y) has kinks at y = 0 and |y| = b(1-0.01) - x
    yk = B * 0.99 - x_face
    kinks = [-yk, 0.0, yk]
    h = lambda y: min(hc, (abs(x_face) + abs(y)) * tb + dl)  # noqa: E731
    errs = []
    for n_quad, ny in ((1, 16), (3, 16), (3, 32)):
        if True:
            grid = Grid.uniform(-B, B, -B, B, 4, ny)
            # put an x-face exactly at x_face
            grid = Grid(np.array([-B, -0.5 * B, 0.0, x_face, B]), grid.y_faces)
            fg = face_gaps(gap, grid, n_quad=n_quad)
            got = np.asarray(fg.mean_x(fg.hx**3))[:, 3]
            yf = np.asarray(grid.y_faces)
            ref = np.array([_exact_face_mean(lambda y: h(y) ** 3, yf[j], yf[j + 1], kinks)
                            for j in range(ny)])
            rel = np.abs(got - ref) / ref
            crossed = np.array([any(yf[j] < k < yf[j + 1] for k in kinks) for j in range(ny)])
            if n_quad >= 2:
                # smooth faces: h^3 is a cubic there, Gauss is exact to rounding
                assert rel[~crossed].max() < 1e-12
            errs.append((n_quad, ny, rel[crossed].max() if crossed.any() else 0.0))
    e = {(n, m): v for n, m, v in errs}
    # halving the face length reduces the kinked-face error (second order: ~4x; allow 2.5x)
    assert e[(3, 32)] < e[(3, 16)] / 2.5
    # 3 points beat the midpoint rule, and the kinked-face error is a few per cent at most
    assert e[(3, 16)] < e[(1, 16)]
    assert e[(3, 16)] < 0.05


def test_face_gaps_with_worn_field():
    grid = Grid.uniform(-2 * B, 2 * B, -2 * B, 2 * B, 16, 16)
    d = PyramidDiamond(375e-6, 0.8e-6, h_c0=80e-6)
    g = Gap(80e-6, d)
    # uniform wear of 3 um equals a clearance of 83 um with the same pyramid
    fg_w = face_gaps(g, grid, worn_cells=jnp.full(grid.shape, 3e-6))
    fg_ref = face_gaps(Gap(83e-6, d), grid)
    np.testing.assert_allclose(fg_w.hx, fg_ref.hx, rtol=1e-14)
    np.testing.assert_allclose(fg_w.hy, fg_ref.hy, rtol=1e-14)
    np.testing.assert_allclose(fg_w.h, fg_ref.h, rtol=1e-14)
    # bilinear interpolation reproduces a linear field exactly between the outer centres
    X, Y = grid.meshgrid()
    lin = 1.0 + 2.0 * X + 3.0 * Y
    xq = jnp.array([0.1 * B, -1.3 * B])
    yq = jnp.array([0.7 * B, 0.2 * B])
    np.testing.assert_allclose(interpolate_cells(grid, lin, xq, yq), 1 + 2 * xq + 3 * yq,
                               rtol=1e-13)
    with pytest.raises(ValueError, match="worn_cells"):
        face_gaps(g, grid, worn_cells=-jnp.ones(grid.shape))


def test_gap_is_differentiable_in_parameters():
    def mean_h(h_c0, L_D):
        grid = Grid.uniform(-2 * B, 2 * B, -2 * B, 2 * B, 8, 8)
        fg = face_gaps(thesis_gap(h_c0, 0.01, L_D), grid)
        return jnp.mean(fg.hx)

    g = jax.grad(mean_h, argnums=(0, 1))(80e-6, 375e-6)
    eps = (1e-9, 1e-9)
    fd0 = (mean_h(80e-6 + eps[0], 375e-6) - mean_h(80e-6 - eps[0], 375e-6)) / (2 * eps[0])
    fd1 = (mean_h(80e-6, 375e-6 + eps[1]) - mean_h(80e-6, 375e-6 - eps[1])) / (2 * eps[1])
    # piecewise linear in the parameters away from kinks: central FD exact up to rounding
    np.testing.assert_allclose(g, (fd0, fd1), rtol=1e-6)

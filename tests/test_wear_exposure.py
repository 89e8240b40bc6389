"""The sub-cell exposure: the matrix fraction of a cell (the exact pyramid footprint in it)
against a hand calculation, its derivative, a rotated diamond against sampling (no film
solve: fast)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw
from jaxwear._macro.wear import transient


@jax.jit
def _fraction_and_slope(grid, gap, level):
    """The matrix fraction at `level` and its derivative along a uniform rise of the level:
    one compiled program for all the tests here (grid and gap are data)."""
    return jax.jvp(lambda lev: transient.matrix_fraction(grid, gap, lev), (level,),
                   (jnp.ones_like(level),))


def matrix_fraction(grid, gap, level):
    return _fraction_and_slope(grid, gap, level)[0]

B = 187.5e-6
GAP = jw.thesis_gap()  # h_c0 = 80 um, delta_D = 0.8 um, tan(beta) = h_c0 / b, tip at 0
# at the level w = delta_D the matrix surface h_c0 + w meets the pyramid on |x| + |y| = b
LEVEL = 0.8e-6
XF = np.array([-1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0]) * B
YF = np.array([0.0, 0.5, 1.0]) * B
GRID = jw.Grid(XF, YF)


def test_matrix_fraction_of_a_few_cells_by_hand():
    f = np.asarray(matrix_fraction(GRID, GAP, jnp.full(GRID.shape, LEVEL)))
    # the exposed footprint is |x| + |y| <= b; by hand, cell by cell:
    #   [-b, -b/2] x [0, b/2]: the triangle y <= b + x, legs b/2: area b^2/8 of b^2/4 -> 1/2
    #   [-b/4, 0] x [b/2, b]: covered length b/2 + x over x in [-b/4, 0]: 3 b^2/32 of b^2/8
    #     -> 3/4 covered, fraction 1/4
    #   [0, b/4] x [0, b/2]: x + y <= 3b/4 < b, all covered -> 0
    #   [b/2, b] x [b/2, b]: x + y >= b, touches at a corner -> 1
    #   [b/2, b] x [0, b/2]: the triangle (b/2, 0), (b, 0), (b/2, b/2) -> 1/2
    expected = {(0, 0): 0.5, (1, 2): 0.25, (0, 3): 0.0, (1, 5): 1.0, (0, 5): 0.5}
    for (j, i), e in expected.items():
        assert f[j, i] == pytest.approx(e, abs=1e-12), (j, i)  # exact up to rounding
    # a matrix level of 0 far from the diamond, a level deep enough to bare the whole cell
    assert np.all(np.asarray(matrix_fraction(GRID, GAP, jnp.full(GRID.shape, 1e-3))) == 0.0)


def test_matrix_fraction_moves_smoothly_with_the_level():
    # cell [-b, -b/2] x [0, b/2] at w = delta_D + h_c0 / 10, r = 1.1 b: covered where
    # y <= min(r + x, b/2), i.e. 0.1 b * 0.4 b + (0.4 b)^2 / 2 + 0.1 b * b/2 = 0.17 b^2 of
    # b^2 / 4 -> fraction 0.32; d covered / dr = the length of x where r + x < b/2, 0.4 b, so
    # d fraction / d w = -0.4 b / (b^2/4) / tan(beta) = -1.6 / h_c0 = -20000 1/m
    # (b tan(beta) = h_c0). Off the levels where two breakpoints of the section coincide
    # (r = b here), where the sort's derivative is one-sided.
    w0 = 0.8e-6 + 8e-6

    f, slope = _fraction_and_slope(GRID, GAP, jnp.full(GRID.shape, w0))
    assert float(f[0, 0]) == pytest.approx(0.32, abs=1e-12)
    assert float(slope[0, 0]) == pytest.approx(-1.6 / 80e-6, rel=1e-9)


def test_matrix_fraction_of_a_rotated_diamond_against_sampling():
    # any in-plane angle: the footprint is the rotated square; reference by 400^2 midpoint
    # samples per cell (error ~ perimeter / 400 of a cell; 1e-4 measured at 600^2)
    gap = jw.Gap(80e-6, jw.PyramidDiamond(375e-6, 0.8e-6, h_c0=80e-6, angle=0.3, x0=1e-5))
    g = GRID  # the same shapes: the same compiled program
    f = np.asarray(matrix_fraction(g, gap, jnp.full(g.shape, LEVEL)))
    r = (80e-6 + LEVEL - 0.8e-6) / (80e-6 / B)
    xf, yf = np.asarray(g.x_faces), np.asarray(g.y_faces)
    c, s = np.cos(0.3), np.sin(0.3)
    for j in range(g.ny):
        for i in range(g.nx):
            xs = xf[i] + (np.arange(400) + 0.5) / 400 * (xf[i + 1] - xf[i])
            ys = yf[j] + (np.arange(400) + 0.5) / 400 * (yf[j + 1] - yf[j])
            X, Y = np.meshgrid(xs - 1e-5, ys)
            ref = np.mean(np.abs(c * X + s * Y) + np.abs(-s * X + c * Y) > r)
            assert f[j, i] == pytest.approx(ref, abs=3e-3), (j, i)

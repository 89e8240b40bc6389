"""The crater measure (crater_height, crater_location) on hand-built worn fields with known
maxima, its gradient against central differences, and its grid convergence (slow)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw

B = 187.5e-6
GAP = jw.thesis_gap()  # h_c0 = 80 um, delta_D = 0.8 um, L_D = 375 um, tip at the origin
U2 = 2.67
# the bump sits 1.5 b upstream, off the centre line, where the pyramid is buried under ~50 um
# of matrix (cap = 1.7 b tan(beta) + delta_D - h_c0 = 57 um > its 10 um): never capped
XC, YC, W0 = -1.5 * B, 0.23 * B, 10e-6


def _quadratic_bump(grid, xc=XC, yc=YC):
    X, Y = (np.asarray(a) for a in grid.meshgrid())
    dx, dy = (X - xc) / B, (Y - yc) / B
    # an elongated, tilted paraboloid (the cross term matters: the lobes run along the faces)
    return np.maximum(W0 * (1 - 2.0 * dx**2 - 1.2 * dx * dy - 3.0 * dy**2), 0.0)


def _gauss_bump(grid, xc=XC):
    X, Y = (np.asarray(a) for a in grid.meshgrid())
    return W0 * np.exp(-(((X - xc) / (0.2 * B)) ** 2) - ((Y - YC) / (0.15 * B)) ** 2)


def _grid(n):
    return jw.Grid.uniform(-3 * B, 3 * B, -3 * B, 3 * B, n, n)


@pytest.mark.parametrize("shift", [0.0, 0.37, 0.5, 0.81])
def test_crater_reads_the_vertex_of_a_quadratic_bump_between_cell_centres(shift):
    # a quadratic is fitted exactly by the 3 x 3 least-squares quadratic: the reading is the
    # bump's maximum to rounding wherever its vertex falls between the cell centres (shift in
    # cells), while the cell maximum is low by up to a quarter-cell's curvature
    g = _grid(60)
    h = 6 * B / 60
    xc, yc = XC + shift * h, YC - 0.6 * shift * h
    w = jnp.asarray(_quadratic_bump(g, xc, yc))
    hp = float(jw.crater_height(g, GAP, w, 0.0, U2))
    expected = 80e-6 + W0 - 0.8e-6
    assert hp == pytest.approx(expected, rel=1e-12, abs=1e-15)  # rounding of the 6x6 fit
    x, y = jw.crater_location(g, GAP, w, 0.0, U2)
    assert float(x) == pytest.approx(xc, abs=1e-12)
    assert float(y) == pytest.approx(yc, abs=1e-12)


def test_crater_of_a_smooth_peak_converges_at_second_order_and_beats_the_cell_maximum():
    # a Gaussian bump (widths 0.2 b, 0.15 b: 2-3 cells on the coarsest grid), sampled at the
    # cell centres of uniform grids halving h: the interpolated maximum's error falls by >= 3.5
    # per halving (second order would be 4; measured 12, the bump is symmetric) and is below
    # the cell maximum's on every grid (measured 6e-2, 5e-3, 4e-4 against 8e-2, 2e-2, 6e-3)
    errs, cell_errs = [], []
    for n in (60, 120, 240):
        g = _grid(n)
        w = _gauss_bump(g)
        hp = float(jw.crater_height(g, GAP, jnp.asarray(w), 0.0, U2))
        errs.append(abs(hp - (80e-6 + W0 - 0.8e-6)))
        cell_errs.append(W0 - w.max())
    assert all(e < c for e, c in zip(errs, cell_errs, strict=True))
    assert errs[0] / errs[1] > 3.5 and errs[1] / errs[2] > 3.5


def test_crater_ignores_the_downstream_side_and_the_diamond():
    g = _grid(60)
    w = _quadratic_bump(g)
    X, _ = (np.asarray(a) for a in g.meshgrid())
    # a deeper pit downstream of the tip (+x here) is not the crater in front of the diamond
    w = w + 3 * W0 * np.exp(-(((X - 1.5 * B) / (0.2 * B)) ** 2))
    hp = float(jw.crater_height(g, GAP, jnp.asarray(w), 0.0, U2))
    assert hp == pytest.approx(80e-6 + W0 - 0.8e-6, rel=1e-9)
    # sliding the other way, upstream is +x: the pit is read
    hp_rev = float(jw.crater_height(g, GAP, jnp.asarray(w), 0.0, -U2))
    assert hp_rev > 80e-6 + 2 * W0
    # a depth beyond the pyramid counts only up to it (the capped field): 1 m of "wear"
    # everywhere reads the pyramid's deepest point in the region (upstream, within L_D = 2 b
    # of the tip along both axes; the pyramid is linear there, so no concave fit: the cell
    # value), never the 1 m
    X, Y = (np.asarray(a) for a in g.meshgrid())
    tan_beta = 80e-6 / B
    region = (X < 0) & (np.abs(X) <= 2 * B) & (np.abs(Y) <= 2 * B)
    cap = np.maximum((np.abs(X) + np.abs(Y)) * tan_beta + 0.8e-6 - 80e-6, 0.0)
    hp_big = float(jw.crater_height(g, GAP, jnp.ones(g.shape), 0.0, U2))
    assert hp_big == pytest.approx(80e-6 + cap[region].max() - 0.8e-6, rel=1e-12)


def test_crater_batches_over_saved_times_and_checks_its_input():
    g = _grid(60)
    w = jnp.asarray(_quadratic_bump(g))
    stack = jnp.stack([0.5 * w, w])
    hp = jw.crater_height(g, GAP, stack, 0.0, U2)
    assert hp.shape == (2,)
    assert float(hp[1]) == pytest.approx(80e-6 + W0 - 0.8e-6, rel=1e-12)
    with pytest.raises(ValueError, match="worn has shape"):
        jw.crater_height(g, GAP, w[:-1], 0.0, U2)
    with pytest.raises(ValueError, match="reach"):
        jw.crater_height(g, GAP, w, 0.0, U2, reach=-1.0)


def test_crater_gradient_matches_central_differences():
    # d h_p / d w along a random direction, a smooth non-quadratic peak (so the fit's
    # weights, not only one cell, carry the gradient); the deepest cell does not change for
    # the small step (the bump's centre is off the midpoint of two cell centres, where the
    # two would tie), so the reading is smooth there: central differences to 1e-6
    g = _grid(60)
    w = jnp.asarray(_gauss_bump(g, XC + 0.031 * B))
    v = jax.random.normal(jax.random.PRNGKey(0), w.shape) * 1e-6

    def f(w):
        return jw.crater_height(g, GAP, w, 0.0, U2)

    grad = jax.grad(f)(w)
    eps = 1e-4
    fd = (f(w + eps * v) - f(w - eps * v)) / (2 * eps)
    assert float(jnp.vdot(grad, v)) == pytest.approx(float(fd), rel=1e-6)
    assert int(jnp.sum(grad != 0)) == 9  # the 3 x 3 stencil


def test_crater_soft_maximum_is_the_area_weighted_p_norm_of_the_capped_field():
    # reference: the p-norm computed by numpy from its definition on a graded grid (unequal
    # cell areas), with the cap of the pyramid written out (module notes); it lies below the
    # bump's maximum and approaches it as p grows
    g = jw.Grid.graded(-3 * B, 3 * B, -3 * B, 3 * B, h_min=4e-6, growth=1.3, h_max=0.2 * B)
    w = _gauss_bump(g, XC + 0.031 * B) + 2e-6
    X, Y = (np.asarray(a) for a in g.meshgrid())
    A = np.asarray(g.cell_area)
    region = (X < 0) & (np.abs(X) <= 2 * B) & (np.abs(Y) <= 2 * B)
    cap = np.maximum((np.abs(X) + np.abs(Y)) * 80e-6 / B + 0.8e-6 - 80e-6, 0.0)
    wc = np.minimum(w, cap)
    vals = []
    for p in (4.0, 32.0):
        ref = (np.sum(A[region] * wc[region] ** p) / np.sum(A[region])) ** (1 / p)
        got = float(jw.crater_height(g, GAP, jnp.asarray(w), 0.0, U2, p=p)) - 80e-6 + 0.8e-6
        assert got == pytest.approx(ref, rel=1e-12)
        vals.append(got)
    assert vals[0] < vals[1] < wc[region].max()
    with pytest.raises(ValueError, match="p = 0.5"):
        jw.crater_height(g, GAP, jnp.asarray(w), 0.0, U2, p=0.5)

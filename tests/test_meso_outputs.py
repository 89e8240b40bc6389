"""Wear and damage levels, counts and roughness from frames (Fig. C-14 definitions)."""

import dataclasses

import numpy as np
import pytest
import scipy.stats

from jaxwear._meso.engine.geometry import square_grid_microstructure
from jaxwear._meso.engine.model import build_model
from jaxwear._meso.engine.outputs import fit_steady_rate, wear_history
from jaxwear._meso.engine.run import Frame


def _frame(model, active, damage, t):
    n = model.n_bodies
    return Frame(
        step=0,
        time=t,
        position=np.asarray(model.ref_position),
        angle=np.zeros(n),
        active=active,
        damage=damage,
        workpiece=np.zeros(3),
        work=0.0,
        workpiece_force=np.zeros(2),
        n_contacts=0,
        n_builds=0,
    )


def test_levels_counts_and_roughness_of_a_square_matrix():
    # 4 x 2 grains of side a: ejecting top grain 4 lowers the surface by a over a quarter of the
    # period (z_w = a / 4 exactly with sample points at cell midpoints); breaking every bond of
    # top grain 5 as well lowers the damage front by another a / 4 (z_d = a / 2); Q_d = 2/8
    # (the ejected grain is damaged too), Q_w = 1/8. The profile is a - ... two-level signal
    # whose Ra, Rq, Rsk, Rku follow from its level fractions.
    a = 2e-6
    micro = square_grid_microstructure(4, 2, a)
    model = build_model(micro, None, dt=1e-12)
    nb = model.n_bond_nodes
    ba, bb = np.asarray(model.bond_a), np.asarray(model.bond_b)
    d = np.zeros(nb)
    d[(ba == 4) | (bb == 4) | (ba == 5) | (bb == 5)] = 1.0
    active = np.ones(8, bool)
    active[4] = False
    f0 = _frame(model, np.ones(8, bool), np.zeros(nb), 0.0)
    f1 = _frame(model, active, d, 1e-6)
    h = wear_history(micro, model, [f1], f0, n_samples=400)
    np.testing.assert_allclose(h.wear_level, [0.0, a / 4], atol=1e-18)
    np.testing.assert_allclose(h.damage_level, [0.0, a / 2], atol=1e-18)
    np.testing.assert_allclose(h.damaged_fraction, [0.0, 2 / 8])
    np.testing.assert_allclose(h.ejected_fraction, [0.0, 1 / 8])
    # profile: height a on 1/4 of the samples, 2a on 3/4: deviations -3a/4 (p = 1/4), +a/4 (3/4)
    p, q = 0.25, 0.75
    dev = np.array([-0.75 * a, 0.25 * a])
    w = np.array([p, q])
    rq = np.sqrt(np.sum(w * dev**2))
    np.testing.assert_allclose(h.ra[1], np.sum(w * np.abs(dev)), rtol=1e-12)
    np.testing.assert_allclose(h.rq[1], rq, rtol=1e-12)
    np.testing.assert_allclose(h.rsk[1], np.sum(w * dev**3) / rq**3, rtol=1e-12)
    np.testing.assert_allclose(h.rku[1], np.sum(w * dev**4) / rq**4, rtol=1e-12)
    assert h.ra[0] == 0.0


def test_pried_grain_raises_the_surface_not_the_wear_level():
    # top grain 4 of the 4 x 2 square matrix lifted by a / 2 (pried up, still bonded): the
    # current surface rises by a / 2 over a quarter of the period, z_s = -a / 8, while no matter
    # has left, z_w = z_d = 0; then grain 5 is ejected as well: z_w = a / 4 (its quarter of the
    # period drops from 2a to a), and z_s = -a / 8 + a / 4.
    a = 2e-6
    micro = square_grid_microstructure(4, 2, a)
    model = build_model(micro, None, dt=1e-12)
    nb = model.n_bond_nodes
    f0 = _frame(model, np.ones(8, bool), np.zeros(nb), 0.0)
    lifted = dataclasses.replace(
        f0,
        time=1e-6,
        position=f0.position + np.where(np.arange(8)[:, None] == 4, [0.0, a / 2], [0.0, 0.0]),
    )
    active = np.ones(8, bool)
    active[5] = False
    gone = dataclasses.replace(lifted, time=2e-6, active=active)
    h = wear_history(micro, model, [lifted, gone], f0, n_samples=400)
    np.testing.assert_allclose(h.surface_level, [0.0, -a / 8, a / 8], atol=1e-18)
    np.testing.assert_allclose(h.wear_level, [0.0, 0.0, a / 4], atol=1e-18)
    np.testing.assert_allclose(h.damage_level, [0.0, 0.0, a / 4], atol=1e-18)


def _ar1(rng, n, rho):
    from scipy.signal import lfilter

    e = rng.normal(size=n)
    e[0] /= np.sqrt(1 - rho**2)  # stationary start
    return lfilter([1.0], [1.0, -rho], e)


@pytest.mark.parametrize("n, rho, lo, hi", [(50, 0.0, 0.92, 0.98), (200, 0.5, 0.91, 0.985)])
def test_steady_rate_interval_covers_the_true_rate_at_its_nominal_level(n, rho, lo, hi):
    # a line of slope 2 (unit / s) plus white or AR(1) noise, 400 seeds: the 95 % interval holds
    # the true slope in 95 % of them; the bounds are 95 % -+ 3 binomial standard deviations
    # (0.011 at 400 seeds), less the small downward bias of rho estimated from 200 residuals
    # (measured over 1000 seeds: 0.958 white, n = 50; 0.949 AR(1) rho = 0.5, n = 200)
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 1.0, n)
    hit = naive = 0
    for _ in range(400):
        z = 2.0 * t + 0.3 * _ar1(rng, n, rho)
        r = fit_steady_rate(t, z)
        assert r.ok, r.reason
        hit += r.ci_low <= 2.0 <= r.ci_high
        # the uncorrected least-squares interval, for contrast
        se0 = r.stderr * np.sqrt((1 - r.autocorrelation) / (1 + r.autocorrelation))
        naive += abs(r.rate - 2.0) <= scipy.stats.t.ppf(0.975, n - 2) * se0
    assert lo <= hit / 400 <= hi
    if rho > 0:  # correlated samples: the plain interval is too narrow (measured 0.757)
        assert naive / 400 < 0.85


def test_steady_rate_refuses_noise():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 100)
    # pure white noise: a 95 % test accepts a slope in 5 % of the windows (binomial bound 3 sd)
    accepted = sum(fit_steady_rate(t, 1e-8 * rng.normal(size=t.size)).ok for _ in range(400))
    assert accepted / 400 <= 0.05 + 3 * 0.011
    r = fit_steady_rate(t, 1e-8 * rng.normal(size=t.size))
    if not r.ok:
        assert "not significantly different from zero" in r.reason
    # a level that never moves (no grain ejected): refused, not a rate of 0
    r = fit_steady_rate(t, np.full(t.size, 1.3e-8))
    assert not r.ok and "does not change" in r.reason
    # a random walk (rho ~ 1): 100 frames worth a handful of independent points
    walk = np.cumsum(rng.normal(size=t.size))
    r = fit_steady_rate(t, walk)
    assert not r.ok and r.n_effective < 5 and "independent" in r.reason
    # three points are the least
    assert not fit_steady_rate(t[:2], t[:2]).ok


def test_damage_depth_profile_of_a_square_matrix():
    # 4 x 3 grains of side a (h_m = 3a), 4 nodes a bond at (k + 1/2) a / 4 along it, 4 depth bins
    # of 3a/4: the top row's vertical interfaces (nodes at depths 1/8, 3/8, 5/8, 7/8 a) at
    # D = 0.4, the interface under the top row (depth a) broken, the rest intact. Bin 0 holds 3
    # nodes of each of the 4 top vertical interfaces; bin 1 the fourth (D 0.4), the 16 broken
    # nodes and 2 nodes of each middle-row vertical interface (depths 9/8, 11/8 a; D = 0); the
    # base pairs (depth 3a) fall in the last bin.
    from jaxwear._meso.engine.outputs import damage_depth_profile

    a, nx = 2e-6, 4
    micro = square_grid_microstructure(nx, 3, a)
    model = build_model(micro, None, dt=1e-12)
    ba, bb = np.asarray(model.bond_a), np.asarray(model.bond_b)
    row_a, row_b = ba // nx, np.where(bb >= 0, bb // nx, -1)
    d = np.zeros(model.n_bond_nodes)
    d[(row_a == 2) & (row_b == 2)] = 0.4
    d[((row_a == 1) & (row_b == 2)) | ((row_a == 2) & (row_b == 1))] = 1.0
    p = damage_depth_profile(micro, model, d, n_bins=4)
    np.testing.assert_allclose(p.depth_edges, np.arange(5) * 0.75 * a, rtol=1e-12)
    np.testing.assert_array_equal(p.n_pairs[:2], [12, 4 + 16 + 8])
    np.testing.assert_array_equal(p.n_intact[:2], [12, 12])
    np.testing.assert_allclose(p.mean_damage[:2], [0.4, (4 * 0.4 + 16) / 28], rtol=1e-12)
    np.testing.assert_allclose(p.mean_intact_damage[:2], [0.4, 4 * 0.4 / 12], rtol=1e-12)
    np.testing.assert_allclose(p.broken_fraction[:2], [0.0, 16 / 28], rtol=1e-12)
    np.testing.assert_allclose(p.mean_damage[2:], 0.0, atol=0.0)
    base = int(np.sum(bb < 0))
    assert base == 4 * nx and p.n_pairs[3] >= base
    assert p.n_pairs.sum() == model.n_bond_nodes
    np.testing.assert_array_equal(p.removed_fraction, 0.0)
    # grain 9 (top row) ejected: its pairs are removed, whatever their damage. Bin 0: 6 of the
    # 12 top vertical nodes (interfaces 8-9, 9-10); bin 1: 2 of their 4 deeper nodes, and the 4
    # already broken nodes of its bottom interface
    active = np.ones(12, bool)
    active[9] = False
    q = damage_depth_profile(micro, model, d, active, n_bins=4)
    np.testing.assert_allclose(q.removed_fraction[:2], [6 / 12, 6 / 28], rtol=1e-12)
    np.testing.assert_allclose(q.broken_fraction[:2], [6 / 12, 18 / 28], rtol=1e-12)
    np.testing.assert_allclose(q.mean_damage[:2], [(6 + 6 * 0.4) / 12, (2 + 2 * 0.4 + 16) / 28],
                               rtol=1e-12)
    np.testing.assert_allclose(q.mean_intact_damage[:2], [0.4, 2 * 0.4 / 10], rtol=1e-12)
    np.testing.assert_array_equal(q.n_intact[:2], [6, 10])
    with pytest.raises(ValueError, match="n_bins"):
        damage_depth_profile(micro, model, d, n_bins=0)
    with pytest.raises(ValueError, match="bond node pairs"):
        damage_depth_profile(micro, model, d[:-1])
    with pytest.raises(ValueError, match="matrix grains"):
        damage_depth_profile(micro, model, d, active[:5])

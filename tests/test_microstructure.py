"""Periodic bounded Voronoi microstructure: tiling, periodicity, IMC size match, cleaning, bonds."""

import math

import numpy as np
import pytest
import scipy.spatial
import scipy.stats

from jaxwear import BASE, generate_microstructure, lognormal_parameters, surface_profile
from jaxwear._meso.microstructure.inverse_monte_carlo import _cell_areas
from jaxwear._meso.microstructure.mesh import _extend

L, H, DM, CV = 30e-6, 8e-6, 2.3e-6, 0.54


@pytest.fixture(scope="module")
def micro():
    # small strip (~45 grains) to stay fast; loose KS tolerance for so few grains
    return generate_microstructure(7, length=L, thickness=H, ks_tolerance=0.05)


def _polys(m):
    v, n = np.asarray(m.vertices), np.asarray(m.n_vertices)
    return [v[i, : n[i]] for i in range(m.n_grains)]


def _area(p):
    x, y = p[:, 0], p[:, 1]
    return 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_cell_areas_match_scipy_voronoi_polygons():
    # the Delaunay circumcentric-dual areas used in the IMC loop against scipy's Voronoi regions
    rng = np.random.default_rng(0)
    seeds = rng.random((60, 2)) * [L, H]
    margin = 6 * math.sqrt(L * H / 60)
    areas = _cell_areas(seeds, L, H, margin)
    pts, _, _, _ = _extend(seeds, L, H, margin)
    vor = scipy.spatial.Voronoi(pts)
    ref = np.array([abs(_area(vor.vertices[vor.regions[vor.point_region[i]]])) for i in range(60)])
    # two exact constructions of the same cells: float64 rounding of um-sized coordinates
    np.testing.assert_allclose(areas, ref, rtol=1e-9)
    assert areas.sum() == pytest.approx(L * H, rel=1e-12)


def test_reproducible_from_seed(micro):
    again = generate_microstructure(7, length=L, thickness=H, ks_tolerance=0.05)
    np.testing.assert_array_equal(np.asarray(again.vertices), np.asarray(micro.vertices))
    np.testing.assert_array_equal(np.asarray(again.node_position), np.asarray(micro.node_position))
    other = generate_microstructure(8, length=L, thickness=H, ks_tolerance=0.05)
    assert other.n_bonds != micro.n_bonds or not np.allclose(
        np.asarray(other.seeds), np.asarray(micro.seeds)
    )


def test_grains_tile_the_strip(micro):
    polys = _polys(micro)
    areas = np.array([_area(p) for p in polys])
    assert np.all(areas > 0)  # counter-clockwise, non-degenerate
    np.testing.assert_allclose(areas, np.asarray(micro.area), rtol=1e-12)
    assert areas.sum() == pytest.approx(L * H, rel=1e-10)  # no gap, no overlap
    ys = np.concatenate([p[:, 1] for p in polys])
    assert ys.min() >= -1e-18 and ys.max() <= H + 1e-18  # bounded in y
    np.testing.assert_allclose(np.asarray(micro.diameter), np.sqrt(4 * areas / np.pi), rtol=1e-12)
    # sample points: each lies in exactly one grain (periodic images considered)
    from matplotlib.path import Path

    rng = np.random.default_rng(1)
    pts = rng.random((400, 2)) * [L, H]
    hits = np.zeros(len(pts), int)
    for p in polys:
        for s in (-L, 0.0, L):
            hits += Path(p + [s, 0.0]).contains_points(pts)
    assert np.all(hits == 1)


def test_periodic_neighbours_and_bond_geometry(micro):
    polys = _polys(micro)
    a, b = np.asarray(micro.bond_a), np.asarray(micro.bond_b)
    shift = np.asarray(micro.bond_shift)
    start, end = np.asarray(micro.bond_start), np.asarray(micro.bond_end)
    n, t = np.asarray(micro.bond_normal), np.asarray(micro.bond_tangent)
    assert np.any(shift != 0)  # grains near x = 0 bond with grains near x = L
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(t, np.c_[-n[:, 1], n[:, 0]], atol=1e-15)
    np.testing.assert_allclose(
        np.asarray(micro.bond_length), np.linalg.norm(end - start, axis=1), rtol=1e-14
    )
    c = np.asarray(micro.centroid)
    for k in range(micro.n_bonds):
        pa = polys[a[k]]
        # the edge is an edge of grain a ...
        assert np.min(np.linalg.norm(pa - start[k], axis=1)) < 1e-15
        assert np.min(np.linalg.norm(pa - end[k], axis=1)) < 1e-15
        if b[k] == BASE:
            assert abs(start[k, 1]) < 1e-18 and abs(end[k, 1]) < 1e-18
            np.testing.assert_allclose(n[k], [0.0, -1.0])
            continue
        # ... and of grain b seen at x + shift * L, with the normal pointing from a to b
        pb = polys[b[k]] + [shift[k] * L, 0.0]
        assert np.min(np.linalg.norm(pb - start[k], axis=1)) < 1e-12
        assert np.min(np.linalg.norm(pb - end[k], axis=1)) < 1e-12
        assert np.dot(n[k], c[b[k]] + [shift[k] * L, 0.0] - c[a[k]]) > 0
    # one-sided pairs: no bond listed twice
    keys = {(int(a[k]), int(b[k]), int(shift[k])) for k in range(micro.n_bonds) if b[k] != BASE}
    assert len(keys) == int(np.sum(b != BASE))
    assert all((bb, aa, -s) not in keys for aa, bb, s in keys)


def test_perimeters_split_into_bonds_base_and_surface(micro):
    polys = _polys(micro)
    a, b = np.asarray(micro.bond_a), np.asarray(micro.bond_b)
    blen = np.asarray(micro.bond_length)
    base_len = blen[b == BASE].sum()
    assert base_len == pytest.approx(L, rel=1e-12)  # the base is bonded along the whole strip
    per = np.zeros(micro.n_grains)
    np.add.at(per, a, blen)
    np.add.at(per, b[b != BASE], blen[b != BASE])
    perimeter = np.array([np.linalg.norm(np.roll(p, -1, 0) - p, axis=1).sum() for p in polys])
    free = perimeter - per  # what is left is the free surface y = H
    assert free.sum() == pytest.approx(L, rel=1e-10)
    on_surface = np.asarray(micro.on_surface)
    assert np.all(free[~on_surface] < 1e-15) and np.all(free[on_surface] > 0)
    assert np.array_equal(
        np.asarray(micro.on_base), np.isin(np.arange(micro.n_grains), a[b == BASE])
    )
    assert bool(np.all(np.asarray(micro.degradable))) and micro.degradable.shape == (
        micro.n_grains,
    )


def test_contact_nodes(micro):
    nb = np.asarray(micro.node_bond)
    trib = np.asarray(micro.node_tributary)
    blen = np.asarray(micro.bond_length)
    sums = np.zeros(micro.n_bonds)
    np.add.at(sums, nb, trib)
    np.testing.assert_allclose(sums, blen, rtol=1e-13)
    assert np.all(trib <= micro.node_spacing * (1 + 1e-12))
    counts = np.bincount(nb, minlength=micro.n_bonds)
    np.testing.assert_array_equal(counts, np.maximum(1, np.ceil(blen / micro.node_spacing - 1e-9)))
    # nodes lie on their edge, at the midpoints of equal sub-segments
    start, end = np.asarray(micro.bond_start)[nb], np.asarray(micro.bond_end)[nb]
    p = np.asarray(micro.node_position)
    s = np.einsum("ij,ij->i", p - start, end - start) / np.einsum(
        "ij,ij->i", end - start, end - start
    )
    np.testing.assert_allclose(start + s[:, None] * (end - start), p, atol=1e-18)
    assert np.all((s > 0) & (s < 1))


def test_imc_matches_target_lognormal(micro):
    rep = micro.report
    mu, sigma = lognormal_parameters(DM, CV)
    ks = scipy.stats.kstest(
        np.asarray(micro.diameter), scipy.stats.lognorm(s=sigma, scale=np.exp(mu)).cdf
    )
    assert rep.ks_final == pytest.approx(ks.statistic, rel=1e-12)
    assert rep.ks_pvalue == pytest.approx(ks.pvalue, rel=1e-9)
    assert rep.converged and rep.ks_imc <= 0.05 < rep.ks_initial
    assert rep.n_accepted <= rep.n_moves


def test_lognormal_parameters_give_mean_and_cv():
    mu, sigma = lognormal_parameters(DM, CV)
    dist = scipy.stats.lognorm(s=sigma, scale=np.exp(mu))
    assert dist.mean() == pytest.approx(DM, rel=1e-13)
    assert dist.std() / dist.mean() == pytest.approx(CV, rel=1e-13)


def test_cleaning_thresholds(micro):
    rep = micro.report
    polys = _polys(micro)
    edges = np.concatenate([np.linalg.norm(np.roll(p, -1, 0) - p, axis=1) for p in polys])
    assert edges.min() == pytest.approx(rep.min_edge_length, rel=1e-12)
    assert edges.min() >= 0.05 * DM * (1 - 1e-12)
    angles = []
    for p in polys:
        a = np.roll(p, -1, 0) - p
        b = np.roll(p, 1, 0) - p
        angles.append(
            np.degrees(
                np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.einsum("ij,ij->i", a, b))
                % (2 * np.pi)
            )
        )
    angles = np.concatenate(angles)
    assert angles.min() == pytest.approx(rep.min_angle, rel=1e-10)
    assert np.all(angles < 180.0)  # grains stay convex
    assert np.sum(angles < 30.0 * (1 - 1e-9)) == rep.n_angles_left
    raw = generate_microstructure(
        7, length=L, thickness=H, ks_tolerance=0.05, min_edge_fraction=0.0, min_angle_deg=0.0
    )
    assert raw.report.n_edges_collapsed == 0 and raw.report.n_angles_opened == 0
    assert (
        raw.report.min_angle <= rep.min_angle and raw.report.min_edge_length <= rep.min_edge_length
    )


def test_surface_profile(micro):
    x = np.linspace(0.0, L, 301)
    np.testing.assert_allclose(np.asarray(surface_profile(micro, x)), H, rtol=1e-13)
    # remove one surface grain: under it the surface drops to the top of the grains below it
    g = int(np.nonzero(np.asarray(micro.on_surface))[0][0])
    active = np.ones(micro.n_grains, bool)
    active[g] = False
    z = np.asarray(surface_profile(micro, x, active))
    p = _polys(micro)[g]
    cx = float(np.asarray(micro.centroid)[g, 0]) % L
    zc = float(surface_profile(micro, np.array([cx]), active)[0])
    assert zc < H
    # independent check at the centroid abscissa: highest crossing of the other grains' edges
    best = 0.0
    for i, q in enumerate(_polys(micro)):
        if i == g:
            continue
        for s in (-L, 0.0, L):
            qa, qb = q + [s, 0.0], np.roll(q, -1, 0) + [s, 0.0]
            for u, w in zip(qa, qb, strict=False):
                if min(u[0], w[0]) <= cx <= max(u[0], w[0]) and u[0] != w[0]:
                    best = max(best, u[1] + (cx - u[0]) / (w[0] - u[0]) * (w[1] - u[1]))
    assert zc == pytest.approx(best, rel=1e-12)
    assert np.all(z <= H * (1 + 1e-13)) and np.sum(z < H * (1 - 1e-9)) > 0
    del p


def test_default_tolerance_and_non_convergence():
    m = generate_microstructure(7, length=L, thickness=H)
    assert m.report.ks_tolerance == pytest.approx(0.68 / math.sqrt(m.n_grains), rel=1e-14)
    assert m.report.converged and m.report.ks_imc <= m.report.ks_tolerance
    with pytest.raises(RuntimeError, match="did not reach"):
        generate_microstructure(7, length=L, thickness=H, ks_tolerance=0.01, max_moves=20)
    loose = generate_microstructure(
        7, length=L, thickness=H, ks_tolerance=0.01, max_moves=20, throw=False
    )
    assert not loose.report.converged and loose.report.n_moves == 20


def test_bad_input():
    with pytest.raises(ValueError, match="thickness"):
        generate_microstructure(0, thickness=-1e-6)
    with pytest.raises(ValueError, match="cv"):
        generate_microstructure(0, cv=0.0)
    with pytest.raises(ValueError, match="grains"):
        generate_microstructure(0, length=2e-6, thickness=2e-6)


def test_local_area_updates_follow_the_full_rebuild():
    # a long thin strip, so the local updates (radius 6 spacings < L/2) are used; the IMC path
    # (same random numbers, same acceptances) must be identical to rebuilding every tessellation
    from jaxwear._meso.microstructure.inverse_monte_carlo import _inverse_monte_carlo

    Ls, Hs = 90e-6, 4e-6
    n = round(Ls * Hs / (0.25 * np.pi * DM**2 * (1 + CV**2)))
    sp = math.sqrt(Ls * Hs / n)
    mu, sigma = lognormal_parameters(DM, CV)
    out = []
    for local in (True, False):
        rng = np.random.default_rng(3)
        seeds = rng.random((n, 2)) * [Ls, Hs]
        out.append(
            _inverse_monte_carlo(
                rng, seeds, Ls, Hs, 6 * sp, mu, sigma, 0.0, 300, 0.5 * sp, sp, local
            )
        )
    (s_loc, _, ks_loc, mv, acc, rebuilds), (s_full, _, ks_full, _, acc_full, _) = out
    assert rebuilds < mv // 2  # the local path is the one being tested
    assert acc == acc_full > 0
    np.testing.assert_array_equal(s_loc, s_full)
    assert ks_loc == pytest.approx(ks_full, rel=1e-9)
    np.testing.assert_allclose(_cell_areas(s_loc, Ls, Hs, 6 * sp).sum(), Ls * Hs, rtol=1e-12)


@pytest.mark.slow
def test_thesis_strip_matches_lognormal():
    # the thesis's 200 um x 20 um layer (745 grains): KS below 0.68/sqrt(n) and scipy's KS test
    # does not reject the target lognormal (the benchmark reports p = 0.74-0.83 for seeds 0-2)
    m = generate_microstructure(0)
    mu, sigma = lognormal_parameters(DM, CV)
    ks = scipy.stats.kstest(
        np.asarray(m.diameter), scipy.stats.lognorm(s=sigma, scale=np.exp(mu)).cdf
    )
    assert m.n_grains == 745
    assert ks.statistic <= 0.68 / math.sqrt(745) * 1.1  # cleaning may move KS a little
    assert ks.pvalue > 0.5
    assert float(np.sum(np.asarray(m.area))) == pytest.approx(200e-6 * 20e-6, rel=1e-10)

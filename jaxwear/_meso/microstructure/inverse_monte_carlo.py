"""Grain sizes of the matrix: the target lognormal distribution of the equivalent diameters, the
Voronoi cell areas of the seed cloud (full and local rebuilds) and the greedy Inverse Monte
Carlo that moves seeds until the sizes match the target (thesis C.1.1.2)."""

from __future__ import annotations

import math

import numpy as np

from .mesh import _extend

__all__ = ["lognormal_parameters"]


def lognormal_parameters(mean: float, cv: float) -> tuple[float, float]:
    """Parameters (mu, sigma) of the lognormal law with the given mean and coefficient of variation.

    **Arguments**
    - `mean`: mean of the variable (any unit, e.g. m).
    - `cv`: coefficient of variation std/mean (-).

    **Returns** `(mu, sigma)` with ``ln X ~ N(mu, sigma^2)``: ``sigma^2 = ln(1 + cv^2)``,
    ``mu = ln(mean) - sigma^2 / 2`` (mu in log of the unit of `mean`).
    """
    sigma2 = math.log1p(cv * cv)
    return math.log(mean) - 0.5 * sigma2, math.sqrt(sigma2)


def _target_cdf(d: np.ndarray, mu: float, sigma: float) -> np.ndarray:
    import scipy.stats

    return scipy.stats.norm.cdf((np.log(d) - mu) / sigma)


def _cvm(sorted_cdf: np.ndarray) -> float:
    """Cramer-von Mises statistic of a sample from its sorted target-CDF values."""
    n = sorted_cdf.size
    i = np.arange(1, n + 1)
    return float(1.0 / (12 * n) + np.sum((sorted_cdf - (2 * i - 1) / (2 * n)) ** 2))


def _ks(sorted_cdf: np.ndarray) -> float:
    """Two-sided Kolmogorov-Smirnov statistic from the sorted target-CDF values."""
    n = sorted_cdf.size
    i = np.arange(1, n + 1)
    return float(max(np.max(i / n - sorted_cdf), np.max(sorted_cdf - (i - 1) / n)))


def _dual_areas(points: np.ndarray):
    """Circumcentric-dual (Voronoi) cell areas of all `points` from their Delaunay triangulation:
    the cell of a point is the union over its triangles of the signed quadrilaterals (point, edge
    midpoint, circumcentre, other edge midpoint), exact for Delaunay triangulations, obtuse
    triangles included (signed areas); meaningless for points on the hull.

    Returns (areas, triangles, circumcentres, circumradii, hull point indices)."""
    import scipy.spatial

    delaunay = scipy.spatial.Delaunay(points)
    tri = delaunay.simplices
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    flip = cross < 0  # orient counter-clockwise
    ia = tri[:, 0]
    ib = np.where(flip, tri[:, 2], tri[:, 1])
    ic = np.where(flip, tri[:, 1], tri[:, 2])
    b, c = points[ib], points[ic]
    d = 2 * np.abs(cross)
    aa, bb, cc = (a**2).sum(1), (b**2).sum(1), (c**2).sum(1)
    ox = (aa * (b[:, 1] - c[:, 1]) + bb * (c[:, 1] - a[:, 1]) + cc * (a[:, 1] - b[:, 1])) / d
    oy = (aa * (c[:, 0] - b[:, 0]) + bb * (a[:, 0] - c[:, 0]) + cc * (b[:, 0] - a[:, 0])) / d
    o = np.c_[ox, oy]

    def tri_area(p, q, r):
        return 0.5 * (
            (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])
        )

    areas = np.zeros(points.shape[0])
    for p, q, r, ip in ((a, b, c, ia), (b, c, a, ib), (c, a, b, ic)):
        np.add.at(areas, ip, tri_area(p, 0.5 * (p + q), o) + tri_area(p, o, 0.5 * (r + p)))
    rho = np.linalg.norm(a - o, axis=1)
    return areas, np.c_[ia, ib, ic], o, rho, np.unique(delaunay.convex_hull)


def _cell_areas(seeds: np.ndarray, length: float, height: float, margin: float) -> np.ndarray:
    """Voronoi cell areas of the original seeds of the periodic bounded strip (full rebuild)."""
    points, _, _, _ = _extend(seeds, length, height, margin)
    return _dual_areas(points)[0][: seeds.shape[0]]


def _local_areas(seeds, length, height, centre, radius, of):
    """Exact areas of the cells near `centre`, from the Delaunay triangulation of the seeds
    within `radius` (minimum image in x) and of their mirrors that fall within `radius`.

    Exactness is checked, not assumed: a local triangle whose circumcircle lies inside the disk
    of `radius` about `centre` is a triangle of the full triangulation (every point of the full
    cloud inside that disk is in the local set: a mirror is never closer to an in-strip centre
    than its original, and ``radius < length / 2`` keeps one periodic image). A seed all of whose
    triangles pass and that is not on the local hull (closed fan) has its exact cell; only
    those are returned. Returns (certified seed indices,
    their areas, Delaunay neighbours of seed `of` or None if `of` is not certified), or None if
    ``radius >= length / 2``."""
    if radius >= 0.5 * length:
        return None
    dx = seeds[:, 0] - centre[0]
    dx -= length * np.round(dx / length)
    dy = seeds[:, 1] - centre[1]
    sel = np.nonzero(np.hypot(dx, dy) < radius)[0]
    loc = np.c_[centre[0] + dx[sel], seeds[sel, 1]]
    below = loc * [1, -1]
    above = np.c_[loc[:, 0], 2 * height - loc[:, 1]]
    keep_b = np.hypot(below[:, 0] - centre[0], below[:, 1] - centre[1]) < radius
    keep_a = np.hypot(above[:, 0] - centre[0], above[:, 1] - centre[1]) < radius
    owner = np.concatenate([sel, sel[keep_b], sel[keep_a]])
    pts = np.concatenate([loc, below[keep_b], above[keep_a]])
    areas, tri, o, rho, hull = _dual_areas(pts)
    bad = np.linalg.norm(o - centre, axis=1) + rho >= radius
    m = sel.size
    ok = np.ones(m, bool)
    ok[tri[bad].ravel()[tri[bad].ravel() < m]] = False
    ok[hull[hull < m]] = False  # an open fan: its cell is not closed by the local set
    k = np.nonzero(sel == of)[0]
    nbrs = None
    if k.size and ok[k[0]]:
        nbrs = set(owner[tri[(tri == k[0]).any(axis=1)].ravel()].tolist()) - {int(of)}
    return sel[ok], areas[:m][ok], nbrs


def _inverse_monte_carlo(
    rng, seeds, length, height, margin, mu, sigma, tol, max_moves, step, spacing, local=True
):
    """Greedy Inverse Monte Carlo: move one seed at a time (half of the proposals a Gaussian
    step of standard deviation `step`, half a jump to a uniformly random point of the strip),
    accept the move iff it lowers the Cramer-von Mises distance between the equivalent
    diameters and the target lognormal; stop once the KS statistic is <= tol.

    The areas after a move are updated locally (only the moved seed and its old and new
    Delaunay neighbours change; see :func:`_local_areas`), with a full rebuild whenever the local
    update cannot be certified exact; the tracked areas are compared with a full rebuild at the
    end. Returns (seeds, KS initial, KS final, moves, accepted, full rebuilds)."""
    n = seeds.shape[0]
    radius = 6.0 * spacing if local else math.inf

    def stats(areas):
        d = np.sqrt(4.0 * np.maximum(areas, 1e-300) / np.pi)
        f = np.sort(_target_cdf(d, mu, sigma))
        return _cvm(f), _ks(f)

    areas = _cell_areas(seeds, length, height, margin)
    cost, ks = stats(areas)
    ks0 = ks
    moves = accepted = rebuilds = 0
    while ks > tol and moves < max_moves:
        moves += 1
        i = int(rng.integers(n))
        trial = seeds.copy()
        if rng.random() < 0.5:
            p = seeds[i] + rng.normal(0.0, step, 2)
        else:
            p = rng.random(2) * [length, height]
        p[0] %= length
        p[1] = abs(p[1])
        p[1] = height - abs(height - p[1])
        p[1] = min(max(p[1], 1e-6 * height), (1 - 1e-6) * height)
        trial[i] = p
        new_areas = None
        before = _local_areas(seeds, length, height, seeds[i], radius, i)
        at_old = _local_areas(trial, length, height, seeds[i], radius, i)
        at_new = _local_areas(trial, length, height, p, radius, i)
        if before is not None and at_old is not None and at_new is not None:
            if before[2] is not None and at_new[2] is not None:
                exact = set(at_old[0].tolist()) | set(at_new[0].tolist())
                if before[2] | at_new[2] | {i} <= exact:
                    new_areas = areas.copy()
                    new_areas[at_old[0]] = at_old[1]
                    new_areas[at_new[0]] = at_new[1]
        if new_areas is None:
            rebuilds += 1
            new_areas = _cell_areas(trial, length, height, margin)
        c, k = stats(new_areas)
        if c < cost:
            seeds, areas, cost, ks = trial, new_areas, c, k
            accepted += 1
    full = _cell_areas(seeds, length, height, margin)
    if not np.allclose(full, areas, rtol=1e-9, atol=1e-12 * length * height):
        raise RuntimeError(
            "Inverse Monte Carlo: locally updated cell areas drifted from the tessellation"
        )
    return seeds, ks0, ks, moves, accepted, rebuilds

"""Matrix microstructure: periodic bounded Voronoi strip, Inverse-Monte-Carlo size matching,
cleaning of short edges and acute angles, and the bond list between grains (thesis C.1.1.2).

Geometry generation is host-side set-up (numpy / scipy.spatial), done once per scene and
reproducible from a seed; its output, :class:`Microstructure`, holds plain arrays ready for the
JAX contact kernels.

Frame: x along the strip, periodic with period ``length``; y upwards. The non-degradable base
occupies ``-base_thickness <= y <= 0``, the degradable layer of Voronoi grains
``0 <= y <= thickness``; the free surface (exposed to the debris flow) is the line
``y = thickness``. A scene that wants the matrix above the debris flips y.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .._validation import check_positive, check_range

__all__ = [
    "BASE",
    "GenerationReport",
    "Microstructure",
    "generate_microstructure",
    "lognormal_parameters",
    "surface_profile",
]

BASE = -1
"""Body index of the non-degradable base in :attr:`Microstructure.bond_b`."""


# ---------------------------------------------------------------------------------------------
# target distribution
# ---------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------
# periodic / mirrored extension of the seed cloud
# ---------------------------------------------------------------------------------------------


def _extend(seeds: np.ndarray, length: float, height: float, margin: float):
    """Seeds plus the copies that close the cells: mirrors across y = 0 and y = height
    (bounded Voronoi: the bisector of a seed and its mirror is the boundary line) and periodic
    images at x +- length of all of those. Only copies within `margin` of an edge are made.

    Returns (points, origin index, x-image shift in periods, kind) with kind 0 = original,
    -1 = mirrored below, +1 = mirrored above.
    """
    n = seeds.shape[0]
    idx = np.arange(n)
    x, y = seeds[:, 0], seeds[:, 1]
    lo = y < margin
    hi = y > height - margin
    pts = [seeds, np.c_[x[lo], -y[lo]], np.c_[x[hi], 2 * height - y[hi]]]
    org = [idx, idx[lo], idx[hi]]
    kind = [np.zeros(n, int), -np.ones(lo.sum(), int), np.ones(hi.sum(), int)]
    p = np.concatenate(pts)
    o = np.concatenate(org)
    k = np.concatenate(kind)
    left = p[:, 0] < margin
    right = p[:, 0] > length - margin
    points = np.concatenate([p, p[left] + [length, 0.0], p[right] - [length, 0.0]])
    origin = np.concatenate([o, o[left], o[right]])
    shift = np.concatenate(
        [np.zeros(len(p), int), np.ones(left.sum(), int), -np.ones(right.sum(), int)]
    )
    kinds = np.concatenate([k, k[left], k[right]])
    return points, origin, shift, kinds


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


# ---------------------------------------------------------------------------------------------
# Inverse Monte Carlo
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class GenerationReport:
    """Diagnostics of a generated microstructure (all lengths in m, angles in degrees).

    - `n_grains`: number of grains.
    - `ks_initial`, `ks_imc`: KS statistic of the equivalent diameters against the target
      lognormal for the random seeds and at the end of the Inverse Monte Carlo.
    - `ks_final`, `ks_pvalue`: the same after cleaning (the grains actually returned), with the
      p-value of ``scipy.stats.kstest``.
    - `ks_tolerance`, `converged`: the stopping tolerance and whether ``ks_imc <= ks_tolerance``.
    - `n_moves`, `n_accepted`: proposed and accepted seed moves.
    - `n_edges_collapsed`: short edges removed; `n_angles_opened`: acute corners opened;
      `n_angles_left`: acute corners that could not be opened without creating a worse one.
    - `min_edge_length`, `min_angle`: the shortest grain edge and the smallest interior angle left.
    """

    n_grains: int
    ks_initial: float
    ks_imc: float
    ks_final: float
    ks_pvalue: float
    ks_tolerance: float
    converged: bool
    n_moves: int
    n_accepted: int
    n_edges_collapsed: int
    n_angles_opened: int
    n_angles_left: int
    min_edge_length: float
    min_angle: float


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


# ---------------------------------------------------------------------------------------------
# polygons with shared (periodic) vertices, cleaning
# ---------------------------------------------------------------------------------------------


class _Mesh:
    """Cells as lists of shared vertices ``(vertex id, x-image shift)``: the position of a cell
    vertex is ``P[id] + shift * length`` in the frame of that cell's central copy, so a vertex
    seen from both sides of the periodic boundary is one vertex and moves as one."""

    def __init__(self, seeds, length, height, margin):
        self.length, self.height = length, height
        n = seeds.shape[0]
        points, _, _, _ = _extend(seeds, length, height, margin)
        import scipy.sparse
        import scipy.sparse.csgraph
        import scipy.spatial

        vor = scipy.spatial.Voronoi(points)
        regions = []
        for i in range(n):
            region = vor.regions[vor.point_region[i]]
            if -1 in region or len(region) < 3:
                raise RuntimeError("open Voronoi cell: the extension margin is too small")
            xy = vor.vertices[region]
            regions.append(xy[::-1] if _signed_area(xy) < 0 else xy)
        # one vertex per point of the torus-in-x: corners closer than 1e-9 L (the same Voronoi
        # vertex computed from different periodic copies) are merged
        raw = np.concatenate(regions)
        xc = np.mod(raw[:, 0], length)
        xc[xc >= length] = 0.0
        tree = scipy.spatial.cKDTree(np.c_[xc, raw[:, 1] + height], boxsize=[length, 4.0 * height])
        pairs = tree.query_pairs(1e-9 * length, output_type="ndarray")
        graph = scipy.sparse.coo_matrix(
            (np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(raw),) * 2
        )
        _, label = scipy.sparse.csgraph.connected_components(graph, directed=False)
        first = np.full(label.max() + 1, -1)
        for k in range(len(raw) - 1, -1, -1):
            first[label[k]] = k
        rep = raw[first]
        shift = np.round((raw[:, 0] - rep[label, 0]) / length).astype(int)
        y = rep[:, 1].copy()
        y[np.abs(y) < 1e-9 * height] = 0.0
        y[np.abs(y - height) < 1e-9 * height] = height
        self.P = np.c_[rep[:, 0], y]
        self.cells: list[list[tuple[int, int]]] = []
        k = 0
        for xy in regions:
            self.cells.append([(int(label[k + j]), int(shift[k + j])) for j in range(len(xy))])
            k += len(xy)

    def xy(self, i: int) -> np.ndarray:
        ids = [v for v, _ in self.cells[i]]
        shifts = np.array([s for _, s in self.cells[i]], dtype=float)
        out = self.P[ids].copy()
        out[:, 0] += shifts * self.length
        return out

    def on_boundary(self, v: int) -> int:
        y = self.P[v, 1]
        return -1 if y == 0.0 else (1 if y == self.height else 0)

    def incidence(self) -> dict[int, list[tuple[int, int]]]:
        inc: dict[int, list[tuple[int, int]]] = {}
        for i, cell in enumerate(self.cells):
            for k, (v, _) in enumerate(cell):
                inc.setdefault(v, []).append((i, k))
        return inc

    # -- short edges --------------------------------------------------------------------------
    def collapse_short_edges(self, l_min: float) -> int:
        """Merge the two end vertices of every edge shorter than `l_min` (shortest first): the
        two grains sharing that edge lose their contact, the grains at its ends now meet at one
        vertex. The merged vertex is the midpoint, or stays on the boundary line if one end is on
        it. An edge is kept if a cell would be left with fewer than 3 vertices."""
        count = 0
        while True:
            short = []
            for i, cell in enumerate(self.cells):
                xy = self.xy(i)
                lens = np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1)
                for k in np.nonzero(lens < l_min)[0]:
                    short.append((lens[k], cell[k], cell[(k + 1) % len(cell)]))
            short.sort(key=lambda e: e[0])
            touched: set[int] = set()
            merged = 0
            for _, a, b in short:  # shortest first; vertices moved in this pass wait for the next
                if (
                    a[0] in touched
                    or b[0] in touched
                    or a[0] == b[0]
                    or not self._can_merge(a[0], b[0])
                ):
                    continue
                self._merge(a[0], a[1], b[0], b[1])
                touched.update((a[0], b[0]))
                merged += 1
            count += merged
            if merged == 0:
                return count

    def _can_merge(self, va: int, vb: int) -> bool:
        ba, bb = self.on_boundary(va), self.on_boundary(vb)
        if ba and bb and ba != bb:
            return False
        for cell in self.cells:
            ids = [v for v, _ in cell]
            if va in ids and vb in ids and len(cell) < 4:
                return False
        return True

    def _merge(self, va, sa, vb, sb):
        L = self.length
        pa = self.P[va] + [sa * L, 0.0]
        pb = self.P[vb] + [sb * L, 0.0]
        ba, bb = self.on_boundary(va), self.on_boundary(vb)
        new = pb if (bb and not ba) else (pa if (ba and not bb) else 0.5 * (pa + pb))
        delta = (
            sb - sa
        )  # P[vb] + sb L ~ P[va] + sa L  =>  vb seen with shift s is va with s - delta
        self.P[va] = new - [sa * L, 0.0]
        for i, cell in enumerate(self.cells):
            cell = [(va, s - delta) if v == vb else (v, s) for v, s in cell]
            out = []
            for item in cell:
                if not out or out[-1] != item:
                    out.append(item)
            while len(out) > 1 and out[0] == out[-1]:
                out.pop()
            self.cells[i] = out

    # -- acute angles ---------------------------------------------------------------------------
    def open_acute_angles(
        self, theta_min: float, l_min: float, sweeps: int = 10
    ) -> tuple[int, int]:
        """Open the corners sharper than `theta_min` (radians) by optimisation-based vertex
        smoothing: each vertex of a grain that has an interior angle below `theta_min` is moved to
        the best of a polar grid of candidate points (24 directions x 8 radii up to half of its
        shortest edge; for a vertex on the bottom or top line, 16 points along that line) - best
        meaning the largest smallest interior angle of the grains touching it - provided those
        grains stay convex, keep their edges >= `l_min` and their smallest angle improves.
        Repeated for up to `sweeps` sweeps. Returns (moves made, corners still below theta_min)."""
        moved = 0
        for _ in range(sweeps):
            inc = self.incidence()
            sharp = {
                i
                for i, c in enumerate(self.cells)
                if any(self._angle(i, k) < theta_min for k in range(len(c)))
            }
            changed = False
            for v, uses in inc.items():
                if not any(i in sharp for i, _ in uses):
                    continue
                if self._smooth(v, uses, l_min):
                    moved += 1
                    changed = True
            if not changed:
                break
        left = sum(
            1
            for i, c in enumerate(self.cells)
            for k in range(len(c))
            if self._angle(i, k) < theta_min * (1 - 1e-9)
        )
        return moved, left

    def _quality(self, cells: list[int], l_min: float) -> float:
        """Smallest interior angle of `cells`, or -inf if one is non-convex or has a short edge."""
        worst = math.inf
        for c in cells:
            xy = self.xy(c)
            nxt = np.roll(xy, -1, axis=0) - xy
            prv = np.roll(xy, 1, axis=0) - xy
            if np.min(np.linalg.norm(nxt, axis=1)) < l_min:
                return -math.inf
            ang = np.arctan2(
                nxt[:, 0] * prv[:, 1] - nxt[:, 1] * prv[:, 0], np.einsum("ij,ij->i", nxt, prv)
            )
            ang = np.mod(ang, 2 * math.pi)
            if np.max(ang) >= math.pi:
                return -math.inf
            worst = min(worst, float(np.min(ang)))
        return worst

    def _smooth(self, v: int, uses: list[tuple[int, int]], l_min: float) -> bool:
        cells = sorted({c for c, _ in uses})
        old = self.P[v].copy()
        reach = math.inf
        for c, k in uses:
            xy = self.xy(c)
            n = len(xy)
            reach = min(
                reach,
                np.linalg.norm(xy[(k + 1) % n] - xy[k]),
                np.linalg.norm(xy[(k - 1) % n] - xy[k]),
            )
        reach *= 0.5
        if self.on_boundary(v):
            cand = [np.array([t, 0.0]) for t in np.linspace(-reach, reach, 17) if t != 0.0]
        else:
            cand = [
                r * np.array([math.cos(a), math.sin(a)])
                for r in reach * np.arange(1, 9) / 8
                for a in np.arange(24) * (2 * math.pi / 24)
            ]
        best_q = self._quality(cells, 0.0)
        best = None
        for d in cand:
            self.P[v] = old + d
            q = self._quality(cells, l_min)
            if q > best_q + 1e-12:
                best_q, best = q, d
        self.P[v] = old if best is None else old + best
        return best is not None

    def _angle(self, i: int, k: int) -> float:
        xy = self.xy(i)
        n = len(xy)
        a = xy[(k + 1) % n] - xy[k]
        b = xy[(k - 1) % n] - xy[k]
        return math.atan2(a[0] * b[1] - a[1] * b[0], a @ b) % (2 * math.pi)


def _signed_area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _polygon_props(xy: np.ndarray) -> tuple[float, np.ndarray]:
    x, y = xy[:, 0], xy[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    a = 0.5 * cr.sum()
    cx = ((x + xn) * cr).sum() / (6 * a)
    cy = ((y + yn) * cr).sum() / (6 * a)
    return float(a), np.array([cx, cy])


# ---------------------------------------------------------------------------------------------
# the public result
# ---------------------------------------------------------------------------------------------


class Microstructure(eqx.Module):
    """A periodic strip of Voronoi grains on a non-degradable base, with its bond list.

    Frame (m): x in ``[0, length)`` periodic, base ``-base_thickness <= y <= 0``, grains
    ``0 <= y <= thickness``, free surface ``y = thickness``. Every grain is degradable; the base
    is one body, index :data:`BASE` (= -1) in `bond_b`.

    **Grains** (``n`` grains, polygons counter-clockwise, padded to ``max_vertices`` by repeating
    the last vertex, which adds nothing to areas or perimeters):
    - `seeds` (n, 2) m: Voronoi seeds after the Inverse Monte Carlo.
    - `vertices` (n, max_vertices, 2) m, `n_vertices` (n,): polygons, each in the frame of its
      central periodic copy (a grain near x = 0 may reach slightly below x = 0).
    - `area` (n,) m^2 (per unit depth), `centroid` (n, 2) m, `diameter` (n,) m: equivalent
      diameter ``sqrt(4 area / pi)``.
    - `on_base`, `on_surface` (n,) bool: grain has an edge on y = 0 (bonded to the base) or on
      the free surface.

    **Bonds** (``nb`` bonds): one entry per pair of bodies sharing an edge (one-sided pair
    formulation: each bond is listed once and carries the full interface strength).
    - `bond_a` (nb,) grain index; `bond_b` (nb,) grain index or -1 for the base.
    - `bond_shift` (nb,) int: grain b is seen from grain a at ``x + bond_shift * length``
      (0 except across the periodic boundary).
    - `bond_start`, `bond_end` (nb, 2) m: the shared edge, in the frame of grain a.
    - `bond_length` (nb,) m; `bond_normal` (nb, 2): unit normal pointing from a to b;
      `bond_tangent` (nb, 2): ``(-n_y, n_x)``, from `bond_start` to `bond_end`.

    **Contact nodes** (``nn`` nodes; each edge of length l carries ``ceil(l / node_spacing)``
    nodes at the midpoints of equal sub-segments):
    - `node_position` (nn, 2) m in the frame of grain a; `node_bond` (nn,) owning bond index;
      `node_tributary` (nn,) m: tributary length, summing to the bond length. The force per
      unit depth of a node is traction (Pa) x tributary length (m), in N/m.
    """

    seeds: Float[Array, "n 2"]
    vertices: Float[Array, "n v 2"]
    n_vertices: Int[Array, " n"]
    area: Float[Array, " n"]
    centroid: Float[Array, "n 2"]
    diameter: Float[Array, " n"]
    on_base: Bool[Array, " n"]
    on_surface: Bool[Array, " n"]
    bond_a: Int[Array, " nb"]
    bond_b: Int[Array, " nb"]
    bond_shift: Int[Array, " nb"]
    bond_start: Float[Array, "nb 2"]
    bond_end: Float[Array, "nb 2"]
    bond_length: Float[Array, " nb"]
    bond_normal: Float[Array, "nb 2"]
    bond_tangent: Float[Array, "nb 2"]
    node_position: Float[Array, "nn 2"]
    node_bond: Int[Array, " nn"]
    node_tributary: Float[Array, " nn"]
    length: float = eqx.field(static=True)
    thickness: float = eqx.field(static=True)
    base_thickness: float = eqx.field(static=True)
    node_spacing: float = eqx.field(static=True)
    report: GenerationReport = eqx.field(static=True)

    @property
    def n_grains(self) -> int:
        return int(self.area.shape[0])

    @property
    def n_bonds(self) -> int:
        return int(self.bond_length.shape[0])

    @property
    def degradable(self) -> Bool[Array, " n"]:
        """(n,) bool: every grain of the layer is degradable (the base, body -1, is not)."""
        return jnp.ones(self.n_grains, bool)

    @property
    def base_polygon(self) -> np.ndarray:
        """The base, ``[0, length] x [-base_thickness, 0]``, as a (4, 2) counter-clockwise array
        (m)."""
        L, hb = self.length, self.base_thickness
        return np.array([[0.0, -hb], [L, -hb], [L, 0.0], [0.0, 0.0]])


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


def _assemble(
    mesh,
    seeds,
    mu,
    sigma,
    node_spacing,
    base_thickness,
    tol,
    ks0,
    ks_imc,
    moves,
    accepted,
    collapsed,
    opened,
    left,
) -> Microstructure:
    L, h = mesh.length, mesh.height
    n = len(mesh.cells)
    polys = [mesh.xy(i) for i in range(n)]
    props = [_polygon_props(p) for p in polys]
    area = np.array([a for a, _ in props])
    if np.any(area <= 0) or abs(area.sum() - L * h) > 1e-9 * L * h:
        raise RuntimeError(
            "tessellation does not tile the strip: "
            f"total area {area.sum():.6g} m^2 != {L * h:.6g} m^2"
        )
    centroid = np.array([c for _, c in props])
    diameter = np.sqrt(4 * area / np.pi)
    max_v = max(len(p) for p in polys)
    verts = np.stack([np.concatenate([p, np.repeat(p[-1:], max_v - len(p), 0)]) for p in polys])
    nverts = np.array([len(p) for p in polys])

    # edges -> bonds
    on_base = np.zeros(n, bool)
    on_surface = np.zeros(n, bool)
    edges: dict[tuple[int, int, int], list[tuple[int, int]]] = {}
    base_edges = []
    min_edge = math.inf
    min_angle = math.inf
    for i, cell in enumerate(mesh.cells):
        m = len(cell)
        for k in range(m):
            min_angle = min(min_angle, mesh._angle(i, k))
            (va, sa), (vb, sb) = cell[k], cell[(k + 1) % m]
            min_edge = min(min_edge, float(np.linalg.norm(polys[i][(k + 1) % m] - polys[i][k])))
            ba, bb = mesh.on_boundary(va), mesh.on_boundary(vb)
            if ba == bb == -1:
                on_base[i] = True
                base_edges.append((i, k))
                continue
            if ba == bb == 1:
                on_surface[i] = True
                continue
            key = (va, vb, sb - sa) if va < vb else (vb, va, sa - sb)
            edges.setdefault(key, []).append((i, k))
    bonds = []  # (a, b, shift, start, end)
    for key, uses in edges.items():
        if len(uses) != 2:
            raise RuntimeError(f"edge {key} is shared by {len(uses)} grains (expected 2)")
        (i, k), (j, kj) = sorted(uses)
        ci, cj = mesh.cells[i], mesh.cells[j]
        sa_i = ci[k][1]
        # the same first vertex of edge (i, k) is the second vertex of edge (j, kj)
        va = ci[k][0]
        sa_j = [s for v, s in (cj[kj], cj[(kj + 1) % len(cj)]) if v == va][0]
        shift = sa_i - sa_j
        bonds.append((i, j, shift, polys[i][k], polys[i][(k + 1) % len(ci)]))
    for i, k in base_edges:
        m = len(mesh.cells[i])
        bonds.append((i, BASE, 0, polys[i][k], polys[i][(k + 1) % m]))
    bond_a = np.array([b[0] for b in bonds])
    bond_b = np.array([b[1] for b in bonds])
    bond_shift = np.array([b[2] for b in bonds])
    start = np.array([b[3] for b in bonds])
    end = np.array([b[4] for b in bonds])
    vec = end - start
    blen = np.linalg.norm(vec, axis=1)
    tangent = vec / blen[:, None]
    normal = np.c_[tangent[:, 1], -tangent[:, 0]]  # outward of a counter-clockwise grain a

    # contact nodes
    counts = np.maximum(1, np.ceil(blen / node_spacing - 1e-9).astype(int))
    node_bond = np.repeat(np.arange(len(bonds)), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    local = np.arange(node_bond.size) - first
    frac = (local + 0.5) / counts[node_bond]
    node_pos = start[node_bond] + frac[:, None] * vec[node_bond]
    node_trib = blen[node_bond] / counts[node_bond]

    f = np.sort(_target_cdf(diameter, mu, sigma))
    ks_final = _ks(f)
    import scipy.stats

    pvalue = float(
        scipy.stats.kstest(diameter, scipy.stats.lognorm(s=sigma, scale=math.exp(mu)).cdf).pvalue
    )
    report = GenerationReport(
        n_grains=n,
        ks_initial=float(ks0),
        ks_imc=float(ks_imc),
        ks_final=float(ks_final),
        ks_pvalue=pvalue,
        ks_tolerance=float(tol),
        converged=bool(ks_imc <= tol),
        n_moves=int(moves),
        n_accepted=int(accepted),
        n_edges_collapsed=int(collapsed),
        n_angles_opened=int(opened),
        n_angles_left=int(left),
        min_edge_length=float(min_edge),
        min_angle=float(math.degrees(min_angle)),
    )
    f64 = lambda a: jnp.asarray(a, dtype=jnp.float64)  # noqa: E731
    i32 = lambda a: jnp.asarray(a, dtype=jnp.int32)  # noqa: E731
    return Microstructure(
        seeds=f64(seeds),
        vertices=f64(verts),
        n_vertices=i32(nverts),
        area=f64(area),
        centroid=f64(centroid),
        diameter=f64(diameter),
        on_base=jnp.asarray(on_base),
        on_surface=jnp.asarray(on_surface),
        bond_a=i32(bond_a),
        bond_b=i32(bond_b),
        bond_shift=i32(bond_shift),
        bond_start=f64(start),
        bond_end=f64(end),
        bond_length=f64(blen),
        bond_normal=f64(normal),
        bond_tangent=f64(tangent),
        node_position=f64(node_pos),
        node_bond=i32(node_bond),
        node_tributary=f64(node_trib),
        length=float(L),
        thickness=float(h),
        base_thickness=float(base_thickness),
        node_spacing=float(node_spacing),
        report=report,
    )


def surface_profile(micro: Microstructure, x, active=None):
    """Height of the matrix surface: the highest point of the active grains above each x.

    Where no active grain lies above x the surface is the top of the base, y = 0. Pure
    ``jax.numpy`` (a ``lax.scan`` over grains), so it can run under ``jit``.

    **Arguments**
    - `micro`: the :class:`Microstructure`.
    - `x`: (m,) abscissae (m), any real values (taken modulo ``micro.length``).
    - `active`: (n,) bool, grains still in place (default: all).

    **Returns** (m,) heights (m) - feed them to :func:`jaxwear.roughness_parameters`.
    """
    L = micro.length
    x = jnp.mod(jnp.asarray(x, dtype=jnp.float64), L)
    n = micro.n_grains
    active = jnp.ones(n, bool) if active is None else jnp.asarray(active, bool)
    shifts = jnp.array([-L, 0.0, L])

    def body(carry, grain):
        verts, on = grain
        a = verts
        b = jnp.roll(verts, -1, axis=0)
        xa = a[:, None, 0] + shifts[None, :]
        xb = b[:, None, 0] + shifts[None, :]
        lo = jnp.minimum(xa, xb)[..., None]
        hi = jnp.maximum(xa, xb)[..., None]
        inside = (x >= lo) & (x <= hi) & (hi > lo)
        t = jnp.where(
            inside,
            (x - xa[..., None]) / jnp.where(hi > lo, xb[..., None] - xa[..., None], 1.0),
            0.0,
        )
        y = a[:, None, None, 1] + t * (b[:, None, None, 1] - a[:, None, None, 1])
        top = jnp.max(jnp.where(inside & on, y, -jnp.inf), axis=(0, 1))
        return jnp.maximum(carry, top), None

    init = jnp.zeros_like(x)
    out, _ = jax.lax.scan(body, init, (micro.vertices, active))
    return out

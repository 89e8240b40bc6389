"""The periodic bounded Voronoi mesh of the matrix strip: the mirrored and periodic extension of
the seed cloud, cells as lists of shared vertices, and its cleaning (short edges collapsed,
acute corners opened); polygon area and centroid."""

from __future__ import annotations

import math

import numpy as np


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

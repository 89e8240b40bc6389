"""Assembly of a cleaned mesh into a :class:`~.structure.Microstructure`: grain polygons and
their properties, the bond list between grains (and with the base), the contact nodes along
each bond, and the final size statistics of the :class:`~.structure.GenerationReport`."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from .inverse_monte_carlo import _ks, _target_cdf
from .mesh import _polygon_props
from .structure import BASE, GenerationReport, Microstructure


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

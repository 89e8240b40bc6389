"""Hand-made geometry for verification scenes: a square-grain matrix, debris from given polygons.

A regular grid of square grains has closed-form elastic constants (a column of blocks of side a
on node-pair springs of stiffness k0 per unit interface: modulus ``k0 a``, Poisson ratio 0), and
debris polygons at chosen places give collisions and sliding blocks with closed-form answers.
They produce the same :class:`jaxwear.Microstructure` and :class:`jaxwear.DebrisLayer` as the
random generators, so every scene runs through the same engine.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from ..._validation import check_positive, check_range
from ..debris import DebrisLayer, PackingReport, polygon_properties
from ..microstructure import BASE, GenerationReport, Microstructure

__all__ = [
    "square_grid_microstructure",
    "debris_from_polygons",
    "regular_polygon",
    "rectangle_polygon",
]


def regular_polygon(diameter: float, n_nodes: int = 64) -> np.ndarray:
    """(n_nodes, 2) counter-clockwise regular polygon about the origin whose area is that of
    the circle of equivalent `diameter` (m)."""
    th = 2 * np.pi * np.arange(n_nodes) / n_nodes
    r = 0.5 * diameter * math.sqrt(np.pi / (0.5 * n_nodes * math.sin(2 * np.pi / n_nodes)))
    return np.c_[r * np.cos(th), r * np.sin(th)]


def rectangle_polygon(width: float, height: float, nodes_per_side: int = 8) -> np.ndarray:
    """Counter-clockwise rectangle about the origin with `nodes_per_side` nodes on each side (m)."""
    t = np.arange(nodes_per_side) / nodes_per_side
    w, h = 0.5 * width, 0.5 * height
    sides = [
        np.c_[-w + 2 * w * t, -h + 0 * t],
        np.c_[w + 0 * t, -h + 2 * h * t],
        np.c_[w - 2 * w * t, h + 0 * t],
        np.c_[-w + 0 * t, h - 2 * h * t],
    ]
    return np.concatenate(sides)


def debris_from_polygons(
    polygons, centres, length: float, *, bottom: float = 0.0, thickness: float | None = None
) -> DebrisLayer:
    """A :class:`jaxwear.DebrisLayer` of the given polygons placed at `centres`.

    **Arguments:**

    - `polygons`: list of (N, 2) counter-clockwise polygons about any origin (m), same N.
    - `centres`: (n, 2) positions of their centroids (m).
    - `length`: x period (m); `bottom`, `thickness`: the layer's extent (m, metadata).
    """
    polys = [np.asarray(p, float) for p in polygons]
    area, cen, polar = polygon_properties(np.stack(polys))
    body = np.stack([p - c for p, c in zip(polys, cen, strict=True)])
    centres = np.asarray(centres, float).reshape(-1, 2)
    verts = body + centres[:, None, :]
    radii = np.linalg.norm(body, axis=2)
    d = np.sqrt(4 * area / np.pi)
    top = float(verts[..., 1].max())
    thickness = top - bottom if thickness is None else thickness
    rep = PackingReport(
        target_solid_fraction=float("nan"),
        solid_fraction=float(area.sum() / (length * max(thickness, 1e-300))),
        n_requested=len(polys),
        n_placed=len(polys),
        mean_diameter=float(d.mean()),
        cv=float(d.std() / d.mean()),
        uniformity=float("nan"),
        size_scale=1.0,
        attempts=0,
    )
    f = lambda a: jnp.asarray(a, dtype=jnp.float64)  # noqa: E731
    return DebrisLayer(
        vertices=f(verts),
        vertices_body=f(body),
        radii=f(radii),
        position=f(centres),
        area=f(area),
        diameter=f(d),
        polar_moment=f(polar),
        length=float(length),
        thickness=float(thickness),
        bottom=float(bottom),
        report=rep,
    )


def square_grid_microstructure(
    nx: int,
    ny: int,
    side: float,
    *,
    node_spacing: float | None = None,
    periodic: bool = True,
    base: bool = True,
    base_thickness: float = 30e-6,
) -> Microstructure:
    """A matrix of ``nx * ny`` square grains of side `side` (m) on the base.

    Grain ``i + nx j`` occupies ``[i a, (i + 1) a] x [j a, (j + 1) a]``. Bonds join horizontal
    neighbours (across x = L too when `periodic`), vertical neighbours, and the bottom row to the
    base (when `base`). Each bond carries ``ceil(a / node_spacing)`` nodes (default 4).
    """
    check_range("nx", nx, 1, 1e6, unit="grains")
    check_range("ny", ny, 1, 1e6, unit="grains")
    check_positive("side", side, "m")
    a = float(side)
    L = nx * a
    n = nx * ny
    node_spacing = a / 4 if node_spacing is None else float(node_spacing)
    sq = np.array([[0, 0], [a, 0], [a, a], [0, a]], float)
    verts = np.stack([sq + [i * a, j * a] for j in range(ny) for i in range(nx)])
    cen = verts.mean(axis=1)
    bonds = []  # (a, b, shift, start, end)
    for j in range(ny):
        for i in range(nx):
            g = i + nx * j
            x0, y0 = i * a, j * a
            if i + 1 < nx or (periodic and nx > 1):
                h = (i + 1) % nx + nx * j
                shift = 1 if i + 1 == nx else 0
                bonds.append((g, h, shift, np.array([x0 + a, y0]), np.array([x0 + a, y0 + a])))
            if j + 1 < ny:
                bonds.append((g, g + nx, 0, np.array([x0 + a, y0 + a]), np.array([x0, y0 + a])))
            if j == 0 and base:
                bonds.append((g, BASE, 0, np.array([x0, y0]), np.array([x0 + a, y0])))
    ba = np.array([b[0] for b in bonds], int)
    bb = np.array([b[1] for b in bonds], int)
    sh = np.array([b[2] for b in bonds], int)
    st = np.array([b[3] for b in bonds]).reshape(-1, 2)
    en = np.array([b[4] for b in bonds]).reshape(-1, 2)
    vec = en - st
    bl = np.linalg.norm(vec, axis=1)
    tan = vec / bl[:, None]
    nor = np.c_[tan[:, 1], -tan[:, 0]]
    counts = np.maximum(1, np.ceil(bl / node_spacing - 1e-9).astype(int))
    node_bond = np.repeat(np.arange(len(bonds)), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    frac = (np.arange(node_bond.size) - first + 0.5) / counts[node_bond]
    node_pos = st[node_bond] + frac[:, None] * vec[node_bond]
    trib = bl[node_bond] / counts[node_bond]
    rep = GenerationReport(
        n_grains=n,
        ks_initial=float("nan"),
        ks_imc=float("nan"),
        ks_final=float("nan"),
        ks_pvalue=float("nan"),
        ks_tolerance=float("nan"),
        converged=True,
        n_moves=0,
        n_accepted=0,
        n_edges_collapsed=0,
        n_angles_opened=0,
        n_angles_left=0,
        min_edge_length=a,
        min_angle=90.0,
    )
    f = lambda x: jnp.asarray(x, dtype=jnp.float64)  # noqa: E731
    i32 = lambda x: jnp.asarray(x, dtype=jnp.int32)  # noqa: E731
    rows = np.repeat(np.arange(ny), nx)
    return Microstructure(
        seeds=f(cen),
        vertices=f(verts),
        n_vertices=i32(np.full(n, 4)),
        area=f(np.full(n, a * a)),
        centroid=f(cen),
        diameter=f(np.full(n, math.sqrt(4 * a * a / math.pi))),
        on_base=jnp.asarray(rows == 0),
        on_surface=jnp.asarray(rows == ny - 1),
        bond_a=i32(ba),
        bond_b=i32(bb),
        bond_shift=i32(sh),
        bond_start=f(st),
        bond_end=f(en),
        bond_length=f(bl),
        bond_normal=f(nor),
        bond_tangent=f(tan),
        node_position=f(node_pos),
        node_bond=i32(node_bond),
        node_tributary=f(trib),
        length=float(L),
        thickness=float(ny * a),
        base_thickness=float(base_thickness),
        node_spacing=float(node_spacing),
        report=rep,
    )

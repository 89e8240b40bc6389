"""The microstructure as the engine reads it: :class:`Microstructure` (grains, bonds, contact
nodes as plain arrays), its :class:`GenerationReport`, the base index :data:`BASE`, and
:func:`surface_profile` (the height of the matrix surface, under ``jit``)."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

__all__ = ["BASE", "GenerationReport", "Microstructure", "surface_profile"]

BASE = -1
"""Body index of the non-degradable base in :attr:`Microstructure.bond_b`."""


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

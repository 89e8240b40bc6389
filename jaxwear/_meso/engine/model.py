"""The mesoscale model: bodies, segments, contact nodes, bonds and laws as arrays.

Bodies are rigid with three degrees of freedom (x, y, rotation) per unit depth: the matrix
grains (rigid Voronoi blocks, indices ``0 .. n_matrix - 1``), then the debris grains (indices
``n_matrix .. n_bodies - 1``). The non-degradable base is a fixed rigid half-plane ``y <= 0``
(not a body: bonds to it are listed with ``bond_b = -1``); the workpiece is a rigid plane above
the debris, ``y = workpiece_y``, with its normal pointing down, sliding at the imposed velocity
and pressed down by the imposed pressure. A profiled workpiece (`workpiece_profile`) has the
surface ``y = workpiece_y + z(x - x_w)`` instead, ``z`` periodic and piecewise linear
(:mod:`jaxwear._meso.engine.profile`), moving with the workpiece.

A matrix grain whose base bonds are all broken (or that has none, and fell down to the base once
the grains under it were ejected) rests on the base through a penalty contact of its contour
vertices with the plane ``y = 0`` (switch `has_base_contact`, docs/mesoscale_engine.md): its
broken base bonds then carry no compression, so that the base is never felt twice. The debris
contour nodes meet the same plane under the same law: where the matrix is worn through, the
debris rest on the non-degradable base instead of falling through it (before 2026-12-21 they
fell through, and their segments crowded the cell list's clipped bottom row until it overflowed).

Matrix grains are held together by the bond nodes of :class:`jaxwear.Microstructure`: one node
pair per contact node (one-sided pair formulation: each pair carries the full interface strength,
traction x tributary length). The elasticity of the matrix lives in the node pair's stiffness: the
grains' elastic spring ``k_e`` in series with the interface's ``k0``
(:class:`jaxwear.CZMParams`, ``series_stiffness``); ``docs/mesoscale_engine.md`` gives the
measured effective modulus.

Geometry is assembled on the host (numpy) once; :class:`MesoModel` holds float64 / int32 arrays
and the static switches and capacities.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from ..._validation import check_nonnegative, check_positive, check_range
from ..contact.base import EXACT, AbstractRelaxation
from ..contact.czm import CZMParams
from ..contact.mohr_coulomb import ImpactMohrCoulombParams
from ..debris import DebrisLayer, polygon_properties
from ..microstructure import Microstructure
from .stability import critical_frequency

__all__ = [
    "MesoModel", "build_meso_model", "build_model", "LawSet", "bond_law", "bond_law_axes"
]

MATRIX = 0
DEBRIS = 1


class LawSet(eqx.Module):
    """Contact laws of a scene (thesis Tab. C-5, C-6).

    **Arguments:**

    - `bond`: :class:`jaxwear.CZMParams` of the matrix-matrix bonds (and of the matrix-base
      bonds when `base_bond` is None).
    - `base_bond`: CZM law of the bonds between the matrix grains and the non-degradable base;
      None (default): `bond`, as in the thesis (C.1.2.2: "CZM with fatigue for the degradable
      and non-degradable contact"). It may differ from `bond` in strength and fatigue
      (``p_lim``, ``delta_res``, ``p_res``, ``p_f``, the fatigue rates, ``nt_ratio``) but must
      have its stiffness (``k0``, ``k_e``): the critical step, the bond dashpot and the base
      contact are set from the bonds' stiffness. For a rigid base whose bonds fatigue faster
      than the deformable base of the thesis (docs/mesoscale_engine.md §6).
    - `debris_matrix`: :class:`jaxwear.ImpactMohrCoulombParams` of debris-matrix contacts;
      the thesis's plain Mohr-Coulomb law is ``zeta = 1`` (the default), which the impact law
      reproduces exactly.
    - `debris_debris`: impact Mohr-Coulomb of debris-debris contacts (``zeta = 0.1``). Each
      debris-debris interface is detected from both sides (the nodes of each grain against the
      segments of the other), so the engine uses ``per_side`` halves of it (stiffness and
      pressures halved).
    - `debris_workpiece`: impact Mohr-Coulomb of debris-workpiece contacts (``zeta = 0.1``).
    - `matrix_base`: impact Mohr-Coulomb of the contour vertices of a loose matrix grain on the
      base plane ``y = 0``; None (default): stiffness the bonds' compressive stiffness (the
      largest series stiffness ``k0`` with ``k_e``), friction ``mu`` of `debris_matrix`,
      ``zeta = 1`` (plain Mohr-Coulomb).
    """

    bond: CZMParams = CZMParams()
    debris_matrix: ImpactMohrCoulombParams = ImpactMohrCoulombParams(mu=0.3, zeta=1.0)
    debris_debris: ImpactMohrCoulombParams = ImpactMohrCoulombParams(mu=0.3, zeta=0.1)
    debris_workpiece: ImpactMohrCoulombParams = ImpactMohrCoulombParams(mu=0.3, zeta=0.1)
    matrix_base: ImpactMohrCoulombParams | None = None
    base_bond: CZMParams | None = None


def _halve(p: ImpactMohrCoulombParams) -> ImpactMohrCoulombParams:
    return ImpactMohrCoulombParams(
        k0=p.k0 / 2, mu=p.mu, gamma=p.gamma / 2, p_cut=p.p_cut / 2, zeta=p.zeta
    )


class MesoModel(eqx.Module):
    """Everything a mesoscale scene needs that does not change during a run.

    Arrays (SI, per unit depth; ``n`` bodies, ``ns`` segments, ``nc`` debris contact nodes,
    ``nb`` bond nodes):

    - `inv_mass` (n,) 1/(kg/m), `inv_inertia` (n,) 1/(kg m): zero for a body held by
      `driven` (its velocity is imposed).
    - `kind` (n,) int: 0 matrix grain, 1 debris grain. `radius` (n,) m: largest distance of a
      body's vertices from its centroid. `ref_position` (n, 2) m: centroids at t = 0.
    - `driven` (n,) bool, `driven_velocity` (n, 2) m/s: bodies moved at an imposed velocity
      (no rotation); `external_force` (n, 2) N/m: constant applied forces.
    - `seg_body` (ns,), `seg_a`, `seg_b` (ns, 2) m: segment end points in the body frame
      (about the centroid, counter-clockwise contour, outward normal on the right of a -> b);
      `seg_bis_a`, `seg_bis_b` (ns, 2): outward bisectors of the contour at the two ends (body
      frame), which close the thesis's detection box (Fig. C-9); `seg_valid` (ns,) bool.
    - `node_body` (nc,), `node_local` (nc, 2) m, `node_trib` (nc,) m: debris contour nodes.
    - `bond_a`, `bond_b` (nb,) (``-1``: base), `bond_ra`, `bond_rb` (nb, 2) m: the node in the
      frames of a and b (for the base: its world position), `bond_n0`, `bond_t0` (nb, 2): unit
      normal (a -> b) and tangent at t = 0, `bond_trib` (nb,) m, `bond_shift` (nb,) m: x offset
      of b seen from a (multiple of the period).
    - `vertex_body` (nv,), `vertex_local` (nv, 2) m, `vertex_trib` (nv,) m: contour vertices
      of the matrix grains, then the debris contour nodes (half the two adjacent edges each),
      for the base contact: a loose matrix grain's vertices and the debris nodes (a debris grain
      has no bond, so it is always loose) meet the base plane where the matrix is gone.
    - `tip_body` (nt,), `tip_local` (nt, 2) m, `tip_trib` (nt,) m: the matrix contour's nodes
      that meet the scratch indenter (:func:`jaxwear._meso.engine.indenter.tip_nodes`; empty
      without one); `indenter_radius` m, `indenter_law`: its radius and contact law
      (``has_indenter``: the workpiece slot of the state and `pressure`, `velocity`,
      `workpiece_mass` are the indenter's, ``pressure = F_s / length``).
    - `laws`: :class:`LawSet`; `base_law`: the resolved matrix-base law (``laws.matrix_base``
      or its default); `relaxation`: exact or smooth contact switches.
    - `profile_z` (n_w,) m, `profile_slope` (n_w,) -: heights of a profiled workpiece at
      ``k L / n_w`` and the slopes of the segments after them (empty for the plane).
    - `pressure` Pa, `velocity` m/s: workpiece loading; `workpiece_mass` kg/m;
      `bond_damping` Pa s/m: viscous traction per unit relative velocity of a bond node pair
      (0: none); `dt` s; `ejection_length` m (l_de, C.19), measured along y only with the
      static `ejection_vertical` (the scratch test's deactivation, C.3.3.2); `load_ramp` s: the
      workpiece's (or indenter's) load grows linearly from 0 over this time (0: all at once);
      `indenter_damping` N s/m^2: the indenter's vertical dashpot (0: none).

    Static: `length` (x period, m), `y_lo`, `y_hi` (m, extent of the cell grid), `n_matrix`,
    `n_debris`, `capacity` (segments kept per node), `cell_capacity`, `cell_size` (m), `skin` (m),
    `node_batch`, `pair_block` (pairs per block of the flat pair list, each evaluated by the
    step only when it holds a pair; 0: the whole list in one pass), and the switches
    `has_bonds`, `has_debris`, `has_workpiece`, `fatigue`,
    `has_base_contact` (the vertex contact of loose matrix grains with the base plane),
    `has_base_law` (the bonds to the base follow ``laws.base_bond``, see :func:`bond_law`),
    `has_indenter` (the scratch test's rigid circular indenter, C.3.2),
    `has_profile` (a profiled workpiece instead of the plane).
    """

    inv_mass: Float[Array, " n"]
    inv_inertia: Float[Array, " n"]
    mass: Float[Array, " n"]
    inertia: Float[Array, " n"]
    kind: Int[Array, " n"]
    radius: Float[Array, " n"]
    ref_position: Float[Array, "n 2"]
    driven: Bool[Array, " n"]
    driven_velocity: Float[Array, "n 2"]
    external_force: Float[Array, "n 2"]
    seg_body: Int[Array, " ns"]
    seg_a: Float[Array, "ns 2"]
    seg_b: Float[Array, "ns 2"]
    seg_bis_a: Float[Array, "ns 2"]
    seg_bis_b: Float[Array, "ns 2"]
    seg_valid: Bool[Array, " ns"]
    node_body: Int[Array, " nc"]
    node_local: Float[Array, "nc 2"]
    node_trib: Float[Array, " nc"]
    bond_a: Int[Array, " nb"]
    bond_b: Int[Array, " nb"]
    bond_ra: Float[Array, "nb 2"]
    bond_rb: Float[Array, "nb 2"]
    bond_n0: Float[Array, "nb 2"]
    bond_t0: Float[Array, "nb 2"]
    bond_trib: Float[Array, " nb"]
    bond_shift: Float[Array, " nb"]
    profile_z: Float[Array, " nw"]
    profile_slope: Float[Array, " nw"]
    vertex_body: Int[Array, " nv"]
    vertex_local: Float[Array, "nv 2"]
    vertex_trib: Float[Array, " nv"]
    tip_body: Int[Array, " nt"]
    tip_local: Float[Array, "nt 2"]
    tip_trib: Float[Array, " nt"]
    indenter_radius: Float[Array, ""]
    indenter_law: ImpactMohrCoulombParams
    laws: LawSet
    base_law: ImpactMohrCoulombParams
    relaxation: AbstractRelaxation
    pressure: Float[Array, ""]
    velocity: Float[Array, ""]
    workpiece_mass: Float[Array, ""]
    bond_damping: Float[Array, ""]
    dt: Float[Array, ""]
    ejection_length: Float[Array, ""]
    load_ramp: Float[Array, ""]
    indenter_damping: Float[Array, ""]
    length: float = eqx.field(static=True)
    y_lo: float = eqx.field(static=True)
    y_hi: float = eqx.field(static=True)
    n_matrix: int = eqx.field(static=True)
    n_debris: int = eqx.field(static=True)
    capacity: int = eqx.field(static=True)
    cell_capacity: int = eqx.field(static=True)
    cell_size: float = eqx.field(static=True)
    cell_capacity_matrix: int = eqx.field(static=True)
    cell_size_matrix: float = eqx.field(static=True)
    skin: float = eqx.field(static=True)
    node_batch: int = eqx.field(static=True)
    has_bonds: bool = eqx.field(static=True)
    has_debris: bool = eqx.field(static=True)
    has_workpiece: bool = eqx.field(static=True)
    fatigue: bool = eqx.field(static=True)
    has_base_contact: bool = eqx.field(static=True, default=False)
    has_profile: bool = eqx.field(static=True, default=False)
    pair_block: int = eqx.field(static=True, default=1024)
    has_base_law: bool = eqx.field(static=True, default=False)
    has_indenter: bool = eqx.field(static=True, default=False)
    ejection_vertical: bool = eqx.field(static=True, default=False)
    # smooth deactivation (for gradients): instead of removing a grain at l_de, its interactions
    # are weighted by sigmoid((l_de - |dy|) / ejection_width) (scratch_fit.smooth_deactivation)
    smooth_ejection: bool = eqx.field(static=True, default=False)
    ejection_width: Float[Array, ""] | float = 0.0

    @property
    def n_bodies(self) -> int:
        return self.n_matrix + self.n_debris

    @property
    def n_nodes(self) -> int:
        return int(self.node_body.shape[0])

    @property
    def n_bond_nodes(self) -> int:
        return int(self.bond_a.shape[0])

    @property
    def n_cells(self) -> tuple[int, int]:
        nx = max(1, int(math.floor(self.length / self.cell_size)))
        ny = max(1, int(math.floor((self.y_hi - self.y_lo) / self.cell_size)))
        return nx, ny

    @property
    def debris_debris_per_side(self) -> ImpactMohrCoulombParams:
        return _halve(self.laws.debris_debris)


def _bisectors(poly: np.ndarray, nv: int):
    """Outward unit normals of the edges and outward bisectors at their end points."""
    p = poly[:nv]
    q = np.roll(p, -1, axis=0)
    t = q - p
    ln = np.linalg.norm(t, axis=1)
    t = t / np.where(ln > 0, ln, 1.0)[:, None]
    n = np.c_[t[:, 1], -t[:, 0]]
    n_prev = np.roll(n, 1, axis=0)
    b_start = n + n_prev
    b_start /= np.maximum(np.linalg.norm(b_start, axis=1), 1e-300)[:, None]
    b_end = np.roll(b_start, -1, axis=0)
    return p, q, b_start, b_end, ln


def _dedupe(poly: np.ndarray, nv: int, tol: float):
    """Drop consecutive vertices closer than `tol` (zero-length edges)."""
    keep = [poly[0]]
    for k in range(1, nv):
        if np.linalg.norm(poly[k] - keep[-1]) > tol:
            keep.append(poly[k])
    while len(keep) > 3 and np.linalg.norm(keep[0] - keep[-1]) <= tol:
        keep.pop()
    return np.array(keep)


def build_meso_model(
    micro: Microstructure | None = None,
    debris: DebrisLayer | None = None,
    *,
    laws: LawSet = LawSet(),
    relaxation: AbstractRelaxation = EXACT,
    matrix_density: float = 8900.0,
    debris_density: float = 27.0,
    mass_scale: float = 1.0,
    pressure: float = 3.4e6,
    velocity: float = 50.0,
    workpiece: bool = True,
    workpiece_mass: float | None = None,
    bond_damping_ratio: float = 0.0,
    dt: float | None = None,
    dt_safety: float = 0.2,
    ejection_length: float | None = None,
    ejection_vertical: bool = False,
    capacity: int = 16,
    cell_capacity: int = 24,
    cell_capacity_matrix: int = 64,
    skin: float | None = None,
    y_hi: float | None = None,
    fatigue: bool = True,
    node_batch: int = 4096,
    pair_block: int = 1024,
    length: float | None = None,
    driven: np.ndarray | None = None,
    driven_velocity: np.ndarray | None = None,
    external_force: np.ndarray | None = None,
    base_contact: bool | None = None,
    workpiece_profile: np.ndarray | None = None,
    indenter=None,
) -> MesoModel:
    """Assemble a :class:`MesoModel` from a microstructure and/or a debris layer.

    **Arguments:**

    - `micro`: :class:`jaxwear.Microstructure` (matrix grains, bonds) or None (no matrix).
    - `debris`: :class:`jaxwear.DebrisLayer` (rigid debris) or None (no debris).
    - `laws`: :class:`LawSet` (Tab. C-5, C-6 defaults).
    - `relaxation`: :data:`jaxwear.EXACT` (default) or :class:`jaxwear.SmoothRelaxation`
      (for gradients through the time loop).
    - `matrix_density`, `debris_density`: kg/m^3 (Tab. C-3: 8900 and 2700 / 100 = 27).
    - `mass_scale`: factor on every mass and inertia (-), numerical acceleration; the checks of
      :func:`scene_checks` report what it does to the wave speed and inertial number.
    - `pressure`: workpiece normal pressure p_n, Pa (Tab. C-3: 3.4 MPa).
    - `velocity`: workpiece tangential velocity v_t, m/s (Tab. C-3: 50 m/s).
    - `workpiece`: include the workpiece (only with debris).
    - `workpiece_mass`: kg/m per unit depth; default the mass of the debris layer.
    - `bond_damping_ratio`: damping ratio of a viscous dashpot in parallel with each bond node
      pair, relative to ``2 sqrt(k_s rho d_m / 2)`` with ``k_s`` the bonds' series stiffness
      (-); 0 (default) adds none.
    - `dt`: time step, s; default `dt_safety` times the critical step ``2 / omega_max``.
    - `ejection_length`: l_de, m; default half the mean equivalent diameter of the grains
      (C.19).
    - `ejection_vertical`: measure l_de along y only (the scratch test's deactivation at a
      vertical displacement, C.3.3.2); False (default): the displacement's length.
    - `capacity`: segments kept per debris node (the neighbour list's width).
    - `cell_capacity`, `cell_capacity_matrix`: debris / matrix segments per cell of the broad
      phase (two cell lists, each with cells of side ``skin + l_max / 2`` of its class).
    - `skin`: neighbour-list skin, m; default a quarter of the shortest debris diameter.
    - `y_hi`: top of the cell grid, m (default: above the debris layer by its thickness).
    - `fatigue`: False sets the fatigue rates to zero (monotonic CZM).
    - `node_batch`: nodes per batch of the broad phase (memory bound).
    - `pair_block`: pairs per block of the flat (node, segment) pair list; the step evaluates a
      block only when it holds a pair (the list is packed at the front), 0 evaluates the whole
      list in one pass (the former step; the same forces to rounding).
    - `length`: x period, m (default: the microstructure's or the debris layer's).
    - `driven`, `driven_velocity`, `external_force`: per body (n,), (n, 2) m/s, (n, 2) N/m.
    - `base_contact`: contact of the contour vertices of loose matrix grains (no base bond with
      ``D < 1``) with the base plane ``y = 0`` (law ``laws.matrix_base``); None (default): on
      when the microstructure has bonds to the base. Off, the step is the one without it.
    - `workpiece_profile`: (n_w,) heights z_k (m) of a profiled workpiece at ``k L / n_w``
      (periodic, linear between; slopes at most 1, :func:`check_profile`), e.g. from
      :func:`sinusoid_profile`; None (default): the flat plane. Needs `workpiece`.
    - `indenter`: :class:`jaxwear._meso.engine.indenter.Indenter`, the scratch test's rigid
      circular indenter (C.3.2), for a matrix without debris; its load, velocity and mass
      replace `pressure`, `velocity` and `workpiece_mass`. None (default): none.

    **Returns:** a :class:`MesoModel`.
    """
    if int(pair_block) != pair_block or not 0 <= pair_block <= 1 << 24:
        raise ValueError(
            f"pair_block = {pair_block} is out of range: valid range is whole numbers in "
            f"[0, {1 << 24}] (pairs; 0: the whole pair list in one pass)"
        )
    L = _check_inputs(
        micro, debris, length, matrix_density=matrix_density, debris_density=debris_density,
        mass_scale=mass_scale, pressure=pressure, velocity=velocity,
        bond_damping_ratio=bond_damping_ratio, dt=dt, dt_safety=dt_safety, capacity=capacity,
        cell_capacity=cell_capacity,
    )
    if indenter is not None:
        if micro is None or debris is not None:
            raise ValueError(
                "indenter: the scratch test's indenter presses a matrix without debris: pass a "
                f"microstructure and debris = None (got micro = {type(micro).__name__}, debris "
                f"= {type(debris).__name__})"
            )
        pressure, velocity, workpiece_mass = indenter.load / L, indenter.velocity, indenter.mass
    bodies = _bodies(micro, debris, L, matrix_density, debris_density, mass_scale)
    bonds = _bonds(micro, bodies.centroids, L)
    laws = _resolve_laws(laws, fatigue)
    grid = _grid(micro, debris, bodies, L, skin, y_hi)
    loading = _loading(
        micro, debris, bodies, bonds, laws, L, matrix_density=matrix_density,
        debris_density=debris_density, mass_scale=mass_scale, workpiece=workpiece,
        workpiece_mass=workpiece_mass, bond_damping_ratio=bond_damping_ratio,
        ejection_length=ejection_length, driven=driven, driven_velocity=driven_velocity,
        external_force=external_force, base_contact=base_contact,
        workpiece_profile=workpiece_profile,
    )
    model = _assemble(
        bodies, bonds, grid, loading, laws, L, indenter=indenter, relaxation=relaxation,
        pressure=pressure,
        velocity=velocity, dt=dt, capacity=capacity, cell_capacity=cell_capacity,
        cell_capacity_matrix=cell_capacity_matrix, node_batch=node_batch, pair_block=pair_block,
        workpiece=workpiece, fatigue=fatigue, has_bonds=bool(micro is not None and bonds.a.size),
        has_profile=workpiece_profile is not None, ejection_vertical=ejection_vertical,
    )
    if dt is None:
        omega_max = critical_frequency(model)
        if omega_max <= 0:
            raise ValueError("no stiffness in the scene: pass dt")
        model = eqx.tree_at(lambda m: m.dt, model, _f64(dt_safety * 2.0 / omega_max))
    return model


build_model = build_meso_model  # the engine's modules call it by its former name


def _f64(a):
    return jnp.asarray(a, dtype=jnp.float64)


def _i32(a):
    return jnp.asarray(a, dtype=jnp.int32)


def _cat2(xs):
    return np.concatenate(xs) if xs else np.zeros((0, 2))


def _check_inputs(
    micro, debris, length, *, matrix_density, debris_density, mass_scale, pressure, velocity,
    bond_damping_ratio, dt, dt_safety, capacity, cell_capacity,
) -> float:
    """Stage 1: refuse bad arguments before anything is built; **returns** the x period L, m."""
    if micro is None and debris is None:
        raise ValueError("build_meso_model needs a microstructure, a debris layer, or both")
    check_positive("matrix_density", matrix_density, "kg/m^3")
    check_positive("debris_density", debris_density, "kg/m^3")
    check_positive("mass_scale", mass_scale, "(dimensionless)")
    check_nonnegative("pressure", pressure, "Pa")
    check_range("velocity", velocity, -1e4, 1e4, unit="m/s")
    check_range("bond_damping_ratio", bond_damping_ratio, 0.0, 10.0, unit="(dimensionless)")
    check_range("dt_safety", dt_safety, 0.0, 1.0, unit="(dimensionless)", lo_open=True)
    check_range("capacity", capacity, 1, 256, unit="segments")
    check_range("cell_capacity", cell_capacity, 1, 4096, unit="segments")
    if dt is not None:
        check_positive("dt", dt, "s")
    explicit = length is not None
    if length is None:
        length = micro.length if micro is not None else debris.length
    L = float(length)
    if (
        not explicit
        and micro is not None
        and debris is not None
        and abs(micro.length - debris.length) > 1e-12 * L
    ):
        raise ValueError(
            f"debris layer length = {debris.length:.6g} m differs from the microstructure length = "
            f"{micro.length:.6g} m: generate both with the same period"
        )
    return L


@dataclasses.dataclass(frozen=True)
class _BodyArrays:
    """Stage 2's output (host numpy): per body, per segment, per debris node, per matrix vertex."""

    n_m: int
    n_d: int
    masses: np.ndarray
    inertias: np.ndarray
    kinds: list
    radii: list
    centroids: np.ndarray
    seg_body: list
    seg_a: list
    seg_b: list
    bis_a: list
    bis_b: list
    seg_len: np.ndarray
    vert_body: list
    vert_local: list
    vert_trib: list
    node_body: list
    node_local: list
    node_trib: list


def _bodies(micro, debris, L, matrix_density, debris_density, mass_scale) -> _BodyArrays:
    """Stage 2: masses, inertias, centroids, contour segments (with the bisectors closing their
    detection boxes), the matrix grains' contour vertices and the debris contour nodes."""
    masses, inertias, kinds, radii, centroids = [], [], [], [], []
    seg_body, seg_a, seg_b, bis_a, bis_b, seg_len = [], [], [], [], [], []
    vert_body, vert_local, vert_trib = [], [], []
    n_m = 0 if micro is None else micro.n_grains
    if micro is not None:
        verts = np.asarray(micro.vertices)
        nv = np.asarray(micro.n_vertices)
        cen = np.asarray(micro.centroid)
        for i in range(n_m):
            poly = _dedupe(verts[i], int(nv[i]), 1e-12 * L)
            a, (cx, cy), J = polygon_properties(poly)
            c = np.array([cx, cy])
            masses.append(matrix_density * a * mass_scale)
            inertias.append(matrix_density * J * mass_scale)
            kinds.append(MATRIX)
            centroids.append(c)
            p, q, b0, b1, ln = _bisectors(poly - c, len(poly))
            radii.append(float(np.linalg.norm(poly - c, axis=1).max()))
            seg_body += [i] * len(p)
            seg_a.append(p), seg_b.append(q), bis_a.append(b0), bis_b.append(b1), seg_len.append(ln)
            vert_body += [i] * len(p)
            vert_local.append(p)
            vert_trib.append(0.5 * (ln + np.roll(ln, 1)))
            if np.linalg.norm(c - cen[i]) > 1e-9 * L:
                raise RuntimeError(f"grain {i}: centroid mismatch after removing repeated vertices")
    n_d = 0 if debris is None else int(debris.area.shape[0])
    node_body, node_local, node_trib = [], [], []
    if debris is not None:
        body = np.asarray(debris.vertices_body)
        pos = np.asarray(debris.position)
        area = np.asarray(debris.area)
        polar = np.asarray(debris.polar_moment)
        for j in range(n_d):
            b = n_m + j
            masses.append(debris_density * area[j] * mass_scale)
            inertias.append(debris_density * polar[j] * mass_scale)
            kinds.append(DEBRIS)
            centroids.append(pos[j])
            poly = body[j]
            p, q, b0, b1, ln = _bisectors(poly, len(poly))
            radii.append(float(np.linalg.norm(poly, axis=1).max()))
            seg_body += [b] * len(p)
            seg_a.append(p), seg_b.append(q), bis_a.append(b0), bis_b.append(b1), seg_len.append(ln)
            node_body += [b] * len(p)
            node_local.append(p)
            node_trib.append(0.5 * (ln + np.roll(ln, 1)))
            # the debris nodes touch the base plane too (where the matrix is worn through)
            vert_body += [b] * len(p)
            vert_local.append(p)
            vert_trib.append(node_trib[-1])
    n = n_m + n_d
    return _BodyArrays(
        n_m=int(n_m), n_d=n_d, masses=np.array(masses), inertias=np.array(inertias),
        kinds=kinds, radii=radii, centroids=np.array(centroids).reshape(n, 2),
        seg_body=seg_body, seg_a=seg_a, seg_b=seg_b, bis_a=bis_a, bis_b=bis_b,
        seg_len=np.concatenate(seg_len), vert_body=vert_body, vert_local=vert_local,
        vert_trib=vert_trib, node_body=node_body, node_local=node_local, node_trib=node_trib,
    )


@dataclasses.dataclass(frozen=True)
class _BondArrays:
    """Stage 3's output (host numpy, per bond node pair; see :class:`MesoModel`'s ``bond_*``)."""

    a: np.ndarray
    b: np.ndarray
    shift: np.ndarray
    ra: np.ndarray
    rb: np.ndarray
    n0: np.ndarray
    t0: np.ndarray
    trib: np.ndarray


def _bonds(micro, centroids, L) -> _BondArrays:
    """Stage 3: the bond node pairs, each node in the frames of its two grains (the base: its
    world position), the normal and tangent at t = 0, the tributary length and the x shift."""
    if micro is None:
        z1, z2 = np.zeros(0), np.zeros((0, 2))
        zi = np.zeros(0, int)
        return _BondArrays(a=zi, b=zi, shift=z1, ra=z2, rb=z2, n0=z2, t0=z2, trib=z1)
    nb_bond = np.asarray(micro.node_bond)
    ba = np.asarray(micro.bond_a)[nb_bond]
    bb = np.asarray(micro.bond_b)[nb_bond]
    shift = np.asarray(micro.bond_shift)[nb_bond] * L
    pos_node = np.asarray(micro.node_position)
    ra = pos_node - centroids[ba]
    cb = np.where(
        bb[:, None] >= 0, centroids[np.maximum(bb, 0)] + np.c_[shift, np.zeros_like(shift)], 0.0
    )
    rb = pos_node - cb  # for the base (b = -1): the world position of the node
    return _BondArrays(
        a=ba, b=bb, shift=shift, ra=ra, rb=rb,
        n0=np.asarray(micro.bond_normal)[nb_bond], t0=np.asarray(micro.bond_tangent)[nb_bond],
        trib=np.asarray(micro.node_tributary),
    )


_CZM_STIFFNESS = ("k0", "compliance")


def _check_base_bond(laws: LawSet) -> None:
    """A base law must keep the bonds' stiffness (k0, k_e): refused otherwise, by name."""
    if laws.base_bond is None:
        return
    for name in _CZM_STIFFNESS:
        mine = np.asarray(getattr(laws.base_bond, name), float)
        theirs = np.asarray(getattr(laws.bond, name), float)
        label = "k0 (Pa/m)" if name == "k0" else "compliance 1/k_e (m/Pa)"
        if mine.ndim or theirs.ndim:
            raise ValueError(
                f"laws.base_bond and laws.bond must give {label} as one scalar each (shapes "
                f"{mine.shape} and {theirs.shape}): the base law is one law for the base bonds"
            )
        if mine != theirs:
            raise ValueError(
                f"laws.base_bond {label} = {float(mine):.6g} differs from laws.bond's "
                f"{float(theirs):.6g}: the base law may change strength and fatigue only (the "
                "step, the dashpot and the base contact are set from the bonds' stiffness)"
            )


def _no_fatigue(p: CZMParams) -> CZMParams:
    return eqx.tree_at(lambda b: (b.dD_f_n, b.dD_f_t), p, (p.dD_f_n * 0.0, p.dD_f_t * 0.0))


def _resolve_laws(laws: LawSet, fatigue: bool) -> LawSet:
    """Stage 4: the laws as the step uses them (no fatigue: the bonds' fatigue rates zero)."""
    _check_base_bond(laws)
    if fatigue:
        return laws
    laws = eqx.tree_at(lambda s: s.bond, laws, _no_fatigue(laws.bond))
    if laws.base_bond is not None:
        laws = eqx.tree_at(
            lambda s: s.base_bond, laws, _no_fatigue(laws.base_bond), is_leaf=lambda x: x is None
        )
    return laws


def bond_law(model: "MesoModel") -> CZMParams:
    """The CZM parameters of the bond node pairs: ``laws.bond`` (scalars, one law for all)
    or, with ``model.has_base_law``, per node pair (nb,), ``laws.base_bond`` where the pair
    ties a grain to the base (``bond_b = -1``)."""
    bond = model.laws.bond
    if not model.has_base_law:
        return bond
    base = model.bond_b < 0
    return jax.tree_util.tree_map(lambda x, y: jnp.where(base, y, x), bond, model.laws.base_bond)


def bond_law_axes(model: "MesoModel"):
    """``in_axes`` of :func:`bond_law`'s parameters for a ``jax.vmap`` over the node pairs."""
    return 0 if model.has_base_law else None


@dataclasses.dataclass(frozen=True)
class _Grid:
    """Stage 5's output: the cell grid's extent and cell sizes, the neighbour-list skin (m)."""

    y_lo: float
    y_hi: float
    skin: float
    cell_size: float
    cell_size_matrix: float


def _grid(micro, debris, bodies: _BodyArrays, L, skin, y_hi) -> _Grid:
    """Stage 5: extent of the cell grid, skin, and the cells' side (``skin + l_max / 2`` of the
    debris and of the matrix segments)."""
    h_top = micro.thickness if micro is not None else 0.0
    if debris is not None:
        top = debris.bottom + debris.thickness
        y_hi_default = top + debris.thickness
        y_lo = (
            min(-1e-12, debris.bottom - 0.1 * debris.thickness)
            if micro is None
            else -0.05 * micro.thickness
        )
    else:
        y_hi_default = h_top * 1.5
        y_lo = -0.05 * h_top
    y_hi = float(y_hi_default if y_hi is None else y_hi)
    if skin is None:
        skin = 0.25 * float(np.min(np.asarray(debris.diameter))) if debris is not None else 0.1 * L
        skin = min(skin, 0.5e-6)
    seg_len = bodies.seg_len
    kinds_seg = (
        np.asarray(bodies.kinds)[np.asarray(bodies.seg_body, int)]
        if seg_len.size
        else np.zeros(0, int)
    )
    l_deb = float(seg_len[kinds_seg == DEBRIS].max()) if np.any(kinds_seg == DEBRIS) else 0.0
    l_mat = float(seg_len[kinds_seg == MATRIX].max()) if np.any(kinds_seg == MATRIX) else 0.0
    return _Grid(
        y_lo=float(y_lo), y_hi=y_hi, skin=float(skin),
        cell_size=float(skin + 0.5 * l_deb + 1e-12),
        cell_size_matrix=float(skin + 0.5 * l_mat + 1e-12),
    )


@dataclasses.dataclass(frozen=True)
class _Loading:
    """Stage 6's output: drives and loads, damping, workpiece profile, base contact and law."""

    workpiece_mass: float
    damping: float
    ejection_length: float
    drv: np.ndarray
    dvel: np.ndarray
    fext: np.ndarray
    inv_m: np.ndarray
    inv_i: np.ndarray
    prof_z: np.ndarray
    prof_s: np.ndarray
    base_contact: bool
    base_law: ImpactMohrCoulombParams


def _loading(
    micro, debris, bodies: _BodyArrays, bonds: _BondArrays, laws: LawSet, L, *,
    matrix_density, debris_density, mass_scale, workpiece, workpiece_mass, bond_damping_ratio,
    ejection_length, driven, driven_velocity, external_force, base_contact, workpiece_profile,
) -> _Loading:
    """Stage 6: ejection length, workpiece mass, bond dashpot, imposed motions and forces,
    inverse masses, the workpiece profile, the base contact switch and its law."""
    n, n_m, n_d = bodies.n_m + bodies.n_d, bodies.n_m, bodies.n_d
    bond = laws.bond
    if ejection_length is None:
        dm = float(np.mean(np.asarray(micro.diameter))) if micro is not None else 0.0
        ejection_length = 0.5 * dm if dm > 0 else math.inf
    if workpiece_mass is None:
        workpiece_mass = (
            debris_density * float(np.sum(np.asarray(debris.area))) * mass_scale
            if debris is not None
            else 1.0
        )
    k0_bond = float(np.mean(np.asarray(bond.series_stiffness)))
    dm = float(np.mean(np.asarray(micro.diameter))) if micro is not None else 1.0
    damping = 2.0 * bond_damping_ratio * math.sqrt(k0_bond * matrix_density * mass_scale * dm / 2.0)

    drv = np.zeros(n, bool) if driven is None else np.asarray(driven, bool)
    dvel = np.zeros((n, 2)) if driven_velocity is None else np.asarray(driven_velocity, float)
    fext = np.zeros((n, 2)) if external_force is None else np.asarray(external_force, float)
    if drv.shape != (n,) or dvel.shape != (n, 2) or fext.shape != (n, 2):
        raise ValueError(
            f"driven (n,), driven_velocity and external_force (n, 2) must match the {n} bodies"
        )
    inv_m = np.where(drv, 0.0, 1.0 / bodies.masses)
    inv_i = np.where(drv, 0.0, 1.0 / np.maximum(bodies.inertias, 1e-300))

    if workpiece_profile is not None:
        from .profile import check_profile

        if not (workpiece and n_d > 0):
            raise ValueError(
                "workpiece_profile is given but the scene has no workpiece (workpiece = "
                f"{workpiece}, {n_d} debris grains): a profile needs the workpiece and debris"
            )
        prof_z = check_profile(workpiece_profile, L)
        prof_s = (np.roll(prof_z, -1) - prof_z) / (L / prof_z.shape[0])
    else:
        prof_z = prof_s = np.zeros(0)
    has_base_bonds = bool(micro is not None and np.any(bonds.b < 0))
    if base_contact is None:
        base_contact = has_base_bonds
    base_contact = bool(base_contact and n_m > 0)
    base_law = laws.matrix_base
    if base_law is None:
        # the bonds' stiffest response: k0 in series with the grain's spring
        k0b = float(np.max(np.asarray(bond.series_stiffness)))
        base_law = ImpactMohrCoulombParams(
            k0=k0b, mu=float(np.max(np.asarray(laws.debris_matrix.mu))), zeta=1.0
        )
    return _Loading(
        workpiece_mass=workpiece_mass, damping=damping, ejection_length=ejection_length,
        drv=drv, dvel=dvel, fext=fext, inv_m=inv_m, inv_i=inv_i, prof_z=prof_z, prof_s=prof_s,
        base_contact=base_contact, base_law=base_law,
    )


def _assemble(
    bodies: _BodyArrays, bonds: _BondArrays, grid: _Grid, loading: _Loading, laws: LawSet, L,
    *, relaxation, pressure, velocity, dt, capacity, cell_capacity, cell_capacity_matrix,
    node_batch, workpiece, fatigue, has_bonds, has_profile, pair_block=1024, indenter=None,
    ejection_vertical=False,
) -> MesoModel:
    """The device arrays and static switches of :class:`MesoModel` (a step of 1 s stands in
    when `dt` is None: :func:`build_meso_model` sets it from the critical frequency)."""
    n_d = bodies.n_d
    if indenter is not None:
        from .indenter import tip_nodes

        tb, tl, tt = tip_nodes(
            bodies.vert_local[: bodies.n_m], range(bodies.n_m), indenter.spacing
        )
        radius, ind_law = indenter.radius, indenter.law
    else:
        tb, tl, tt = np.zeros(0, int), np.zeros((0, 2)), np.zeros(0)
        radius, ind_law = 0.0, ImpactMohrCoulombParams(k0=1.0, mu=0.0, zeta=1.0)
    return MesoModel(
        inv_mass=_f64(loading.inv_m),
        inv_inertia=_f64(loading.inv_i),
        mass=_f64(bodies.masses),
        inertia=_f64(bodies.inertias),
        kind=_i32(bodies.kinds),
        radius=_f64(bodies.radii),
        ref_position=_f64(bodies.centroids),
        driven=jnp.asarray(loading.drv),
        driven_velocity=_f64(loading.dvel),
        external_force=_f64(loading.fext),
        seg_body=_i32(bodies.seg_body),
        seg_a=_f64(_cat2(bodies.seg_a)),
        seg_b=_f64(_cat2(bodies.seg_b)),
        seg_bis_a=_f64(_cat2(bodies.bis_a)),
        seg_bis_b=_f64(_cat2(bodies.bis_b)),
        seg_valid=jnp.asarray(bodies.seg_len > 0),
        node_body=_i32(bodies.node_body),
        node_local=_f64(_cat2(bodies.node_local)),
        node_trib=_f64(np.concatenate(bodies.node_trib) if bodies.node_trib else np.zeros(0)),
        bond_a=_i32(bonds.a),
        bond_b=_i32(bonds.b),
        bond_ra=_f64(bonds.ra),
        bond_rb=_f64(bonds.rb),
        bond_n0=_f64(bonds.n0),
        bond_t0=_f64(bonds.t0),
        bond_trib=_f64(bonds.trib),
        bond_shift=_f64(bonds.shift),
        profile_z=_f64(loading.prof_z),
        profile_slope=_f64(loading.prof_s),
        vertex_body=_i32(bodies.vert_body),
        vertex_local=_f64(_cat2(bodies.vert_local)),
        vertex_trib=_f64(np.concatenate(bodies.vert_trib) if bodies.vert_trib else np.zeros(0)),
        tip_body=_i32(tb),
        tip_local=_f64(tl),
        tip_trib=_f64(tt),
        indenter_radius=_f64(radius),
        indenter_law=ind_law,
        laws=laws,
        base_law=loading.base_law,
        relaxation=relaxation,
        pressure=_f64(pressure),
        velocity=_f64(velocity),
        workpiece_mass=_f64(loading.workpiece_mass),
        bond_damping=_f64(loading.damping),
        dt=_f64(1.0 if dt is None else dt),
        ejection_length=_f64(loading.ejection_length),
        load_ramp=_f64(indenter.ramp_time if indenter is not None else 0.0),
        indenter_damping=_f64(indenter.damping if indenter is not None else 0.0),
        length=L,
        y_lo=grid.y_lo,
        y_hi=grid.y_hi,
        n_matrix=bodies.n_m,
        n_debris=int(n_d),
        capacity=int(capacity),
        cell_capacity=int(cell_capacity),
        cell_size=grid.cell_size,
        cell_capacity_matrix=int(cell_capacity_matrix),
        cell_size_matrix=grid.cell_size_matrix,
        skin=grid.skin,
        node_batch=int(node_batch),
        pair_block=int(pair_block),
        has_bonds=has_bonds,
        has_debris=bool(n_d > 0),
        has_workpiece=bool(workpiece and n_d > 0),
        fatigue=bool(fatigue),
        has_base_contact=loading.base_contact,
        has_profile=has_profile,
        has_base_law=bool(laws.base_bond is not None and np.any(bonds.b < 0)),
        has_indenter=indenter is not None,
        ejection_vertical=bool(ejection_vertical),
    )

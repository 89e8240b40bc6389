"""The state of a mesoscale run: body kinematics, contact histories, neighbour list, counters."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from ..contact.czm import CZMState, czm_initial_state
from ..contact.mohr_coulomb import ImpactMohrCoulombState, impact_mohr_coulomb_initial_state

__all__ = ["NeighbourList", "MesoState", "initial_state"]


class NeighbourList(eqx.Module):
    """Compact neighbour list of (debris contour node, segment) pairs.

    - `node`, `segment` (npair,) int: the pairs within the skin at the last build, node by node
      (each node's segments nearest first); ``segment = -1``: an empty slot (at the end).
      ``npair = detection.pair_capacity(model)``.
    - `ref_position` (n, 2) m, `ref_angle` (n,) rad: body poses when the list was built; it is
      rebuilt once the two largest body motions since then add up to the skin.
    - `overflow` bool: sticky; True once a node had more candidates than K, a build more pairs
      than npair or a cell more segments than its capacity (some contact could have been
      missed: the run is invalid).
    - `n_builds` int: number of builds so far.
    - `max_candidates` int: the most candidates a node had at a build (to size K).
    - `max_cell` (2,) int: the most segments a cell held at a build (first table, second).
    - `max_pairs` int: the most pairs a build found (to size npair).
    """

    node: Int[Array, " npair"]
    segment: Int[Array, " npair"]
    ref_position: Float[Array, "n 2"]
    ref_angle: Float[Array, " n"]
    overflow: Bool[Array, ""]
    n_builds: Int[Array, ""]
    max_candidates: Int[Array, ""]
    max_cell: Int[Array, " 2"]
    max_pairs: Int[Array, ""]


class MesoState(eqx.Module):
    """State of a run after `step` steps.

    - `step` int, `time` s.
    - `position` (n, 2) m (debris x wrapped into [0, L)), `angle` (n,) rad,
      `velocity` (n, 2) m/s, `omega` (n,) rad/s.
    - `workpiece` (3,): x (m, unwrapped), y (m) and vertical velocity (m/s) of the workpiece;
      in a scratch scene, of the indenter (x of its centre, y of its lowest point).
    - `bonds`: :class:`jaxwear.CZMState` (nb,); `contacts`: impact Mohr-Coulomb state of each
      pair of the neighbour list (npair,); `wall`: of each node against the workpiece (nc,);
      `base`: of each matrix contour vertex against the base plane (nv,); `tip`: of each tip
      node against the scratch indenter (nt,; empty without one).
    - `nlist`: :class:`NeighbourList`.
    - `active` (n,) bool: False once a matrix grain is ejected.
    - `ejected_at` (n,) s: time of ejection (inf if not ejected).
    - `work` J/m: work done on the system by the workpiece's imposed loads (the drive that
      keeps its velocity plus the pressure).
    - `nonfinite` bool: sticky; True once a position or velocity was NaN or inf.
    """

    step: Int[Array, ""]
    time: Float[Array, ""]
    position: Float[Array, "n 2"]
    angle: Float[Array, " n"]
    velocity: Float[Array, "n 2"]
    omega: Float[Array, " n"]
    workpiece: Float[Array, " 3"]
    bonds: CZMState
    contacts: ImpactMohrCoulombState
    wall: ImpactMohrCoulombState
    base: ImpactMohrCoulombState
    tip: ImpactMohrCoulombState
    nlist: NeighbourList
    active: Bool[Array, " n"]
    ejected_at: Float[Array, " n"]
    work: Float[Array, ""]
    nonfinite: Bool[Array, ""]


def meso_initial_state(model, *, velocity=None, workpiece_y=None, initial_damage=None) -> MesoState:
    """State at t = 0: bodies at rest at their reference poses, intact bonds, no contacts.

    **Arguments:**

    - `model`: the :class:`MesoModel`.
    - `velocity`: optional (n, 2) initial body velocities, m/s.
    - `workpiece_y`: height of the workpiece plane, m (default: the top of the highest debris
      grain, so that it just touches; for a profiled workpiece, the lowest height at which no
      debris node is above the surface ``workpiece_y + z(x)``; for the scratch indenter, the
      height of its lowest point at which it just touches the matrix, centre at x = 0).
    - `initial_damage`: optional (nb,) initial bond damage (-), e.g. 1 for a pre-cut bond.

    **Returns:** a :class:`MesoState` whose neighbour list still has to be built
    (:func:`jaxwear.meso_simulate` builds it before the first step).
    """
    from .detection import build_neighbour_list, pair_capacity

    n = model.n_bodies
    f = jnp.float64
    pos = model.ref_position
    vel = jnp.zeros((n, 2), f) if velocity is None else jnp.asarray(velocity, f)
    if workpiece_y is None:
        if model.has_debris:
            from .kinematics import node_positions

            xy = node_positions(model, pos, jnp.zeros(n, f))
            if model.has_profile:
                from .profile import profile_height

                z = profile_height(model.profile_z, model.length, xy[:, 0])
                workpiece_y = jnp.max(xy[:, 1] - z)
            else:
                workpiece_y = jnp.max(xy[:, 1])
        elif model.has_indenter:
            from .indenter import indenter_touch_height

            workpiece_y = indenter_touch_height(model, pos, jnp.zeros(n, f))
        else:
            workpiece_y = model.y_hi
    nc, npair = model.n_nodes, pair_capacity(model)
    nb = model.n_bond_nodes
    bonds = czm_initial_state(nb)
    if initial_damage is not None:
        bonds = eqx.tree_at(
            lambda s: s.damage, bonds, jnp.broadcast_to(jnp.asarray(initial_damage, f), (nb,))
        )
    empty = NeighbourList(
        node=jnp.zeros(npair, jnp.int32),
        segment=-jnp.ones(npair, jnp.int32),
        ref_position=pos,
        ref_angle=jnp.zeros(n, f),
        overflow=jnp.asarray(False),
        n_builds=jnp.asarray(0, jnp.int32),
        max_candidates=jnp.asarray(0, jnp.int32),
        max_cell=jnp.zeros(2, jnp.int32),
        max_pairs=jnp.asarray(0, jnp.int32),
    )
    state = MesoState(
        step=jnp.asarray(0, jnp.int32),
        time=jnp.asarray(0.0, f),
        position=pos,
        angle=jnp.zeros(n, f),
        velocity=vel,
        omega=jnp.zeros(n, f),
        workpiece=jnp.stack(
            [jnp.asarray(0.0, f), jnp.asarray(workpiece_y, f), jnp.asarray(0.0, f)]
        ),
        bonds=bonds,
        contacts=impact_mohr_coulomb_initial_state((npair,)),
        wall=impact_mohr_coulomb_initial_state((nc,)),
        base=impact_mohr_coulomb_initial_state((int(model.vertex_body.shape[0]),)),
        tip=impact_mohr_coulomb_initial_state((int(model.tip_body.shape[0]),)),
        nlist=empty,
        active=jnp.ones(n, bool),
        ejected_at=jnp.full((n,), jnp.inf, f),
        work=jnp.asarray(0.0, f),
        nonfinite=jnp.asarray(False),
    )
    if model.has_debris:
        state = eqx.tree_at(
            lambda s: s.nlist,
            state,
            build_neighbour_list(model, state, state.nlist, state.contacts)[0],
        )
    return state


initial_state = meso_initial_state  # the name inside the engine

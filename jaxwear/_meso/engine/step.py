"""One explicit step: contact detection (narrow phase), contact laws, forces, integration, ejection.

Forces per unit depth (N/m) are traction (Pa) x tributary length (m) of a node. The integrator is
symplectic Euler (velocity first, then position with the new velocity), second-order accurate in
energy over a period and stable for ``dt omega_max < 2``.

Narrow phase (thesis Fig. C-9, stage III): a debris node P and a segment A -> B of another body
(outward normal n on the right of A -> B, tangent t) are in contact when P lies in the segment's
detection box: between the two outward bisectors of the contour at A and B (the half-open
condition ``cross(b_A, P - A) >= 0 > cross(b_B, P - B)`` assigns a node at a convex corner to
exactly one segment) and inside the band ``-l / 2 < gap_n < skin``, with ``gap_n = (P - A) . n``.
The thesis's box reaches ``l / 10`` inwards; jaxwear reaches ``l / 2``, so that a node pushed
deeper by an impact (soft penalties of a reduced scene) is still pushed back instead of falling
through the grain. The tangential gap is the relative tangential displacement accumulated
since the pair came into contact (``dt v_rel . t`` per step); a pair that leaves the box starts
afresh.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp

from ..contact.czm import czm_fatigue
from ..contact.mohr_coulomb import ImpactMohrCoulombState, impact_mohr_coulomb
from .detection import build_neighbour_list, needs_rebuild
from .kinematics import cross, min_image, node_positions, perp_velocity, rotate, segment_world

__all__ = ["meso_step", "forces"]


class StepInfo(eqx.Module):
    """Per-step outputs that are not part of the state (all per unit depth)."""

    workpiece_force: jax.Array  # (2,) N/m contact force of the debris on the workpiece
    body_force: jax.Array  # (n, 2) N/m total force on each body (external included; for a
    # driven body, the force its drive must balance)
    n_contacts: jax.Array  # debris-segment pairs in contact
    n_evaluations: jax.Array  # contact-law evaluations this step


def _fresh_where(mask, st: ImpactMohrCoulombState, gap_n):
    z = jnp.zeros_like(gap_n)
    return ImpactMohrCoulombState(
        gap_n_prev=jnp.where(mask, st.gap_n_prev, z),
        gap_t_prev=jnp.where(mask, st.gap_t_prev, z),
        slip_t=jnp.where(mask, st.slip_t, z),
    )


def _bond_forces(model, state):
    """CZM forces of the bond node pairs: (force on a, force on b, points, new bond state)."""
    a, b = model.bond_a, model.bond_b
    base = b < 0
    bi = jnp.maximum(b, 0)
    pos, ang, vel, om = state.position, state.angle, state.velocity, state.omega
    ra = rotate(model.bond_ra, ang[a])
    rb = rotate(model.bond_rb, ang[bi])
    Pa = pos[a] + ra
    Pb = jnp.where(
        base[:, None],
        model.bond_rb,
        pos[bi] + rb + jnp.stack([model.bond_shift, 0.0 * model.bond_shift], -1),
    )
    n = rotate(model.bond_n0, ang[a])
    t = rotate(model.bond_t0, ang[a])
    g = Pb - Pa
    gap_n = jnp.sum(g * n, -1)
    gap_t = jnp.sum(g * t, -1)
    live = state.active[a] & jnp.where(base, True, state.active[bi])
    va = vel[a] + perp_velocity(om[a], ra)
    vb = jnp.where(base[:, None], 0.0, vel[bi] + perp_velocity(om[bi], rb))
    dv = vb - va
    law = functools.partial(czm_fatigue, fatigue=model.fatigue)  # no fatigue: branch not traced
    pn, pt, new = jax.vmap(law, in_axes=(None, 0, 0, 0, None))(
        model.laws.bond, state.bonds, gap_n, gap_t, model.relaxation
    )
    # viscous dashpot in parallel while the bond holds (and in compression)
    eta = model.bond_damping
    holding = (state.bonds.damage < 1.0) | (gap_n < 0)
    pn = pn + jnp.where(holding, eta * jnp.sum(dv * n, -1), 0.0)
    pt = pt + jnp.where(holding, eta * jnp.sum(dv * t, -1), 0.0)
    trib = jnp.where(live, model.bond_trib, 0.0)
    f = (pn[:, None] * n + pt[:, None] * t) * trib[:, None]  # on a, towards b when tensile
    new = jax.tree_util.tree_map(
        lambda x_new, x_old: jnp.where(live, x_new, x_old), new, state.bonds
    )
    return f, ra, rb, base, bi, new


def _debris_segment_forces(model, state, nlist, contacts):
    """Impact Mohr-Coulomb forces of the debris nodes on the segments of their list."""
    L = model.length
    pos, ang, vel, om = state.position, state.angle, state.velocity, state.omega
    P = node_positions(model, pos, ang)  # (nc, 2)
    nb = model.node_body
    seg = nlist.segment  # (nc, K)
    s = jnp.maximum(seg, 0)
    sb = model.seg_body[s]
    A, B, bA, bB = segment_world(model, pos, ang, s)
    d = min_image(P[:, None, :] - A, L)  # P - A, minimum image
    ab = B - A
    ln = jnp.sqrt(jnp.sum(ab * ab, -1))
    tt = ab / jnp.maximum(ln, 1e-300)[..., None]
    nn = jnp.stack([tt[..., 1], -tt[..., 0]], -1)
    gap_n = jnp.sum(d * nn, -1)
    inbox = (
        (cross(bA, d) >= 0) & (cross(bB, d - ab) < 0) & (gap_n > -0.5 * ln) & (gap_n < model.skin)
    )
    engaged = (seg >= 0) & state.active[sb] & inbox
    # relative velocity of P against the material point of the segment under it
    # the projection Q = P - gap_n n, from the image of the segment body's centroid nearest P
    r_seg = d - gap_n[..., None] * nn + rotate(model.seg_a[s], ang[sb])
    v_seg = vel[sb] + perp_velocity(om[sb], r_seg)
    r_node = rotate(model.node_local, ang[nb])
    v_node = vel[nb] + perp_velocity(om[nb], r_node)
    v_rel = v_node[:, None, :] - v_seg
    gap_t = contacts.gap_t_prev + model.dt * jnp.sum(v_rel * tt, -1)
    kind = model.kind[sb]
    dm, dd = model.laws.debris_matrix, model.debris_debris_per_side
    params = jax.tree_util.tree_map(lambda x, y: jnp.where(kind == 0, x, y), dm, dd)
    law = jax.vmap(
        jax.vmap(impact_mohr_coulomb, in_axes=(0, 0, 0, 0, None)), in_axes=(0, 0, 0, 0, None)
    )
    pn, pt, new = law(params, contacts, gap_n, gap_t, model.relaxation)
    trib = jnp.where(engaged, model.node_trib[:, None], 0.0)
    f_seg = (pn[..., None] * nn + pt[..., None] * tt) * trib[..., None]  # on the segment's body
    new = _fresh_where(engaged, new, gap_n)
    n_contact = jnp.sum(engaged & (gap_n < 0))
    return f_seg, r_node, r_seg, sb, new, n_contact


def _wall_forces(model, state):
    """Impact Mohr-Coulomb forces between the debris nodes and the workpiece plane."""
    pos, ang, vel, om = state.position, state.angle, state.velocity, state.omega
    P = node_positions(model, pos, ang)
    nb = model.node_body
    r = rotate(model.node_local, ang[nb])
    yw = state.workpiece[1]
    gap_n = yw - P[:, 1]  # outward normal of the workpiece: -y
    v_node = vel[nb] + perp_velocity(om[nb], r)
    v_rel_t = v_node[:, 0] - model.velocity  # tangent t = +x
    engaged = gap_n < model.skin
    gap_t = state.wall.gap_t_prev + model.dt * v_rel_t
    pn, pt, new = jax.vmap(impact_mohr_coulomb, in_axes=(None, 0, 0, 0, None))(
        model.laws.debris_workpiece, state.wall, gap_n, gap_t, model.relaxation
    )
    trib = jnp.where(engaged, model.node_trib, 0.0)
    # force on the workpiece: (p_n n + p_t t) trib with n = (0, -1), t = (1, 0)
    f_w = jnp.stack([pt * trib, -pn * trib], -1)
    new = _fresh_where(engaged, new, gap_n)
    return f_w, r, new


def forces(model, state, nlist, contacts):
    """Total force (n, 2) N/m and torque (n,) N on the bodies, workpiece force, new histories."""
    n = model.n_bodies
    F = model.external_force
    T = jnp.zeros(n, F.dtype)
    bonds, new_contacts, wall = state.bonds, contacts, state.wall
    wp_force = jnp.zeros(2, F.dtype)
    n_contacts = jnp.asarray(0)
    n_eval = 0
    if model.has_bonds:
        f, ra, rb, base, bi, bonds = _bond_forces(model, state)
        F = F.at[model.bond_a].add(f)
        T = T.at[model.bond_a].add(cross(ra, f))
        fb = jnp.where(base[:, None], 0.0, -f)
        F = F.at[bi].add(fb)
        T = T.at[bi].add(cross(rb, fb))
        n_eval += model.n_bond_nodes
    if model.has_debris:
        f_seg, r_node, r_seg, sb, new_contacts, n_contacts = _debris_segment_forces(
            model, state, nlist, contacts
        )
        F = F.at[sb.reshape(-1)].add(f_seg.reshape(-1, 2))
        T = T.at[sb.reshape(-1)].add(cross(r_seg, f_seg).reshape(-1))
        f_node = -jnp.sum(f_seg, axis=1)
        F = F.at[model.node_body].add(f_node)
        T = T.at[model.node_body].add(cross(r_node, f_node))
        n_eval += model.n_nodes * model.capacity
        if model.has_workpiece:
            f_w, r, wall = _wall_forces(model, state)
            F = F.at[model.node_body].add(-f_w)
            T = T.at[model.node_body].add(cross(r, -f_w))
            wp_force = jnp.sum(f_w, axis=0)
            n_eval += model.n_nodes
    return F, T, wp_force, bonds, new_contacts, wall, n_contacts, n_eval


def meso_step(model, state):
    """Advance ``state`` by one step ``model.dt``. **Returns:** ``(new_state, StepInfo)``."""
    dt = model.dt
    L = model.length
    nlist, contacts = state.nlist, state.contacts
    if model.has_debris:
        nlist, contacts = jax.lax.cond(
            needs_rebuild(model, state),
            lambda: build_neighbour_list(model, state, state.nlist, state.contacts),
            lambda: (state.nlist, state.contacts),
        )
    F, T, wp_force, bonds, contacts, wall, n_contacts, n_eval = forces(
        model, state, nlist, contacts
    )
    free = state.active & ~model.driven
    vel = jnp.where(free[:, None], state.velocity + dt * F * model.inv_mass[:, None], 0.0)
    vel = jnp.where(model.driven[:, None], model.driven_velocity, vel)
    om = jnp.where(free, state.omega + dt * T * model.inv_inertia, 0.0)
    pos = state.position + dt * vel
    ang = state.angle + dt * om
    is_debris = model.kind == 1
    pos = pos.at[:, 0].set(jnp.where(is_debris, jnp.mod(pos[:, 0], L), pos[:, 0]))
    wx, wy, wvy = state.workpiece[0], state.workpiece[1], state.workpiece[2]
    work = state.work
    if model.has_workpiece:
        f_load = -model.pressure * L
        wvy = wvy + dt * (wp_force[1] + f_load) / model.workpiece_mass
        wy = wy + dt * wvy
        wx = wx + dt * model.velocity
        # the drive supplies -F_x at velocity v; the pressure load works on the vertical motion
        work = work + dt * (-wp_force[0] * model.velocity + f_load * wvy)
    # ejection (C.19): a matrix grain whose bonds are all broken, displaced by l_de
    active = state.active
    ejected_at = state.ejected_at
    if model.has_bonds:
        nm = model.n_matrix
        Dn = bonds.damage
        low = jnp.full((model.n_bodies,), 1.0).at[model.bond_a].min(Dn)
        low = low.at[jnp.where(model.bond_b >= 0, model.bond_b, model.bond_a)].min(
            jnp.where(model.bond_b >= 0, Dn, 1.0)
        )
        d = min_image(pos - model.ref_position, L)
        moved = jnp.sqrt(jnp.sum(d * d, -1)) >= model.ejection_length
        eject = (
            active & (model.kind == 0) & (low >= 1.0) & moved & (jnp.arange(model.n_bodies) < nm)
        )
        active = active & ~eject
        ejected_at = jnp.where(eject, state.time + dt, ejected_at)
        vel = jnp.where(active[:, None], vel, 0.0)
        om = jnp.where(active, om, 0.0)
    nonfinite = (
        state.nonfinite
        | ~jnp.all(jnp.isfinite(pos))
        | ~jnp.all(jnp.isfinite(vel))
        | ~jnp.isfinite(wy)
    )
    new = eqx.tree_at(
        lambda s: (
            s.step,
            s.time,
            s.position,
            s.angle,
            s.velocity,
            s.omega,
            s.workpiece,
            s.bonds,
            s.contacts,
            s.wall,
            s.nlist,
            s.active,
            s.ejected_at,
            s.work,
            s.nonfinite,
        ),
        state,
        (
            state.step + 1,
            state.time + dt,
            pos,
            ang,
            vel,
            om,
            jnp.stack([wx, wy, wvy]),
            bonds,
            contacts,
            wall,
            nlist,
            active,
            ejected_at,
            work,
            nonfinite,
        ),
    )
    return new, StepInfo(
        workpiece_force=wp_force,
        body_force=F,
        n_contacts=n_contacts,
        n_evaluations=jnp.asarray(n_eval),
    )

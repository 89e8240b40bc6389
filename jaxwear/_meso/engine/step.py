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

Two plane-like contacts need no detection: the debris nodes against the workpiece (a plane, or
the segment of a profiled workpiece under each node, :func:`_wall_terms`) and the contour
vertices of loose matrix grains against the base plane ``y = 0`` (:func:`_base_terms`).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp

from ..contact.czm import czm_fatigue
from ..contact.mohr_coulomb import ImpactMohrCoulombState, impact_mohr_coulomb
from .detection import build_neighbour_list, needs_rebuild
from .indenter import indenter_terms
from .kinematics import min_image, rotate_xy
from .model import bond_law, bond_law_axes

__all__ = ["meso_step", "advance", "forces"]


class StepInfo(eqx.Module):
    """Per-step outputs that are not part of the state (all per unit depth)."""

    workpiece_force: jax.Array  # (2,) N/m contact force of the debris on the workpiece
    body_force: jax.Array  # (n, 2) N/m total force on each body (external included; for a
    # driven body, the force its drive must balance)
    n_contacts: jax.Array  # debris-segment pairs in contact
    n_contact_updates: jax.Array  # contact updates this step (int; see :func:`forces`)


def _fresh_where(mask, st: ImpactMohrCoulombState, gap_n):
    z = jnp.zeros_like(gap_n)
    return ImpactMohrCoulombState(
        gap_n_prev=jnp.where(mask, st.gap_n_prev, z),
        gap_t_prev=jnp.where(mask, st.gap_t_prev, z),
        slip_t=jnp.where(mask, st.slip_t, z),
    )


class _Frames(eqx.Module):
    """Per-body quantities that every node, segment and node pair of a body shares, computed
    once a step (``n`` bodies) and gathered, instead of once per node pair or (node, slot).

    - `c`, `s` (n,): cosine and sine of each body's angle.
    """

    c: jax.Array
    s: jax.Array


def _frames(state):
    return _Frames(c=jnp.cos(state.angle), s=jnp.sin(state.angle))


def _ejected(model, pos, damage, active):
    """The matrix grains ejected now (C.19): displaced by l_de from their reference centroid
    and not held, a grain being held while one of its intact bonds (D < 1) ties it to the base
    or to an active grain not displaced by l_de. A grain whose bonds are all broken is ejected
    once displaced, as is every grain of a cluster torn out whole (its grains still bonded to
    one another, all displaced): counting such a cluster as matrix would leave it in the wear
    level however far it flies. The test is local (one bond away), not a search of the bond
    graph: in a chain pried up, a displaced grain bonded only to a displaced grain that is
    itself held goes."""
    d = min_image(pos - model.ref_position, model.length)
    if model.ejection_vertical:
        moved = jnp.abs(d[:, 1]) >= model.ejection_length
    else:
        moved = jnp.sqrt(jnp.sum(d * d, -1)) >= model.ejection_length
    anchor = active & ~moved
    intact = damage < 1.0
    has_b = model.bond_b >= 0
    b = jnp.where(has_b, model.bond_b, model.bond_a)
    held_a = intact & jnp.where(has_b, anchor[b], True)  # by grain b, or by the base
    held_b = intact & has_b & anchor[model.bond_a]
    held = jnp.zeros(model.n_bodies, bool).at[model.bond_a].max(held_a).at[b].max(held_b)
    idx = jnp.arange(model.n_bodies)
    return active & (model.kind == 0) & ~held & moved & (idx < model.n_matrix)


def _presence(model, pos):
    """(n,) weight of each body's interactions under a smooth deactivation: for a matrix grain
    ``sigmoid((l_de - |dy|) / w)``, ``dy`` its vertical displacement from its reference and ``w``
    the model's ``ejection_width`` (``|dy|`` smoothed over 1e-3 w); 1 for the other bodies."""
    w = model.ejection_width
    dy = pos[:, 1] - model.ref_position[:, 1]
    ady = jnp.sqrt(dy * dy + (1e-3 * w) ** 2)
    alpha = jax.nn.sigmoid((model.ejection_length - ady) / w)
    idx = jnp.arange(model.n_bodies)
    return jnp.where((idx < model.n_matrix) & (model.kind == 0), alpha, 1.0)


def _loose(model, state):
    """(n,) bool: no base bond with ``D < 1`` (all broken, or none): the grains that rest on
    the base through the vertex contact of :func:`_base_terms` instead of their bonds."""
    base = model.bond_b < 0
    low = jnp.ones(model.n_bodies).at[model.bond_a].min(jnp.where(base, state.bonds.damage, 1.0))
    return low >= 1.0


def _bond_terms(model, state, fr, loose=None):
    """CZM forces of the bond node pairs, component by component.

    **Returns:** ``(fx, fy, ta, fbx, fby, tb, bi, base, (rax, ray), (rbx, rby), new)``: the force
    (N/m) on grain a (towards b when tensile) and its torque (N) about a's centroid, the force
    and torque on grain ``bi`` (zero for the base), the node offsets from the two centroids (m)
    and the new bond state. Structure of arrays: every quantity is an (nb,) array, written out
    without small reductions over a trailing axis of 2, so that the step is a few fused passes
    over the node pairs with one cosine and sine per grain.
    """
    a, b = model.bond_a, model.bond_b
    base = b < 0
    bi = jnp.maximum(b, 0)
    pos, vel, om = state.position, state.velocity, state.omega
    ca, sa, cb, sb = fr.c[a], fr.s[a], fr.c[bi], fr.s[bi]
    rax, ray = rotate_xy(model.bond_ra[:, 0], model.bond_ra[:, 1], ca, sa)
    rbx, rby = rotate_xy(model.bond_rb[:, 0], model.bond_rb[:, 1], cb, sb)
    nx, ny = rotate_xy(model.bond_n0[:, 0], model.bond_n0[:, 1], ca, sa)
    tx, ty = rotate_xy(model.bond_t0[:, 0], model.bond_t0[:, 1], ca, sa)
    pbx = jnp.where(base, model.bond_rb[:, 0], pos[bi, 0] + rbx + model.bond_shift)
    pby = jnp.where(base, model.bond_rb[:, 1], pos[bi, 1] + rby + 0.0 * model.bond_shift)
    gx = pbx - (pos[a, 0] + rax)
    gy = pby - (pos[a, 1] + ray)
    gap_n = gx * nx + gy * ny
    gap_t = gx * tx + gy * ty
    live = state.active[a] & jnp.where(base, True, state.active[bi])
    oa, ob = om[a], om[bi]
    dvx = jnp.where(base, 0.0, vel[bi, 0] - ob * rby) - (vel[a, 0] - oa * ray)
    dvy = jnp.where(base, 0.0, vel[bi, 1] + ob * rbx) - (vel[a, 1] + oa * rax)
    law = functools.partial(czm_fatigue, fatigue=model.fatigue)  # no fatigue: branch not traced
    pn, pt, new = jax.vmap(law, in_axes=(bond_law_axes(model), 0, 0, 0, None))(
        bond_law(model), state.bonds, gap_n, gap_t, model.relaxation
    )
    # viscous dashpot in parallel while the bond holds (and in compression)
    eta = model.bond_damping
    holding = (state.bonds.damage < 1.0) | (gap_n < 0)
    if loose is not None:
        # a loose grain's broken base bonds carry no compression: the base contact does
        drop = base & loose[a]
        pn = jnp.where(drop, jnp.maximum(pn, 0.0), pn)
        holding = holding & ~drop
    pn = pn + jnp.where(holding, eta * (dvx * nx + dvy * ny), 0.0)
    pt = pt + jnp.where(holding, eta * (dvx * tx + dvy * ty), 0.0)
    trib = jnp.where(live, model.bond_trib, 0.0)
    fx = (pn * nx + pt * tx) * trib  # on a, towards b when tensile
    fy = (pn * ny + pt * ty) * trib
    new = jax.tree_util.tree_map(
        lambda x_new, x_old: jnp.where(live, x_new, x_old), new, state.bonds
    )
    fbx = jnp.where(base, 0.0, -fx)
    fby = jnp.where(base, 0.0, -fy)
    ta = rax * fy - ray * fx
    tb = rbx * fby - rby * fbx
    return fx, fy, ta, fbx, fby, tb, bi, base, (rax, ray), (rbx, rby), new


def _bond_forces(model, state):
    """CZM forces of the bond node pairs: (force on a, force on b, points, new bond state)."""
    fx, fy, _, _, _, _, bi, base, ra, rb, new = _bond_terms(model, state, _frames(state))
    st = lambda xy: jnp.stack(xy, -1)  # noqa: E731
    return st((fx, fy)), st(ra), st(rb), base, bi, new


class _Nodes(eqx.Module):
    """World kinematics of the debris contour nodes (nc,): offsets from their grain's centroid
    `rx`, `ry` (m), positions `px`, `py` (m), velocities `vx`, `vy` (m/s)."""

    rx: jax.Array
    ry: jax.Array
    px: jax.Array
    py: jax.Array
    vx: jax.Array
    vy: jax.Array


def _nodes(model, state, fr):
    nb = model.node_body
    pos, vel, om = state.position, state.velocity, state.omega
    rx, ry = rotate_xy(model.node_local[:, 0], model.node_local[:, 1], fr.c[nb], fr.s[nb])
    return _Nodes(
        rx=rx,
        ry=ry,
        px=pos[nb, 0] + rx,
        py=pos[nb, 1] + ry,
        vx=vel[nb, 0] - om[nb] * ry,
        vy=vel[nb, 1] + om[nb] * rx,
    )


class _Segments(eqx.Module):
    """World geometry of every segment (ns,), placed once a step: end point A, direction A -> B,
    length, unit tangent, the bisectors at A and B closing its detection box, and A's offset
    from its body's centroid (m, or dimensionless for the unit vectors)."""

    Ax: jax.Array
    Ay: jax.Array
    abx: jax.Array
    aby: jax.Array
    ln: jax.Array
    ttx: jax.Array
    tty: jax.Array
    bAx: jax.Array
    bAy: jax.Array
    bBx: jax.Array
    bBy: jax.Array
    sax: jax.Array
    say: jax.Array


def _segments(model, state, fr):
    bs = model.seg_body
    cs, ss = fr.c[bs], fr.s[bs]
    pos_s = state.position[bs]
    sax, say = rotate_xy(model.seg_a[:, 0], model.seg_a[:, 1], cs, ss)
    sbx, sby = rotate_xy(model.seg_b[:, 0], model.seg_b[:, 1], cs, ss)
    Ax, Ay = pos_s[:, 0] + sax, pos_s[:, 1] + say
    abx, aby = (pos_s[:, 0] + sbx) - Ax, (pos_s[:, 1] + sby) - Ay
    ln = jnp.sqrt(abx * abx + aby * aby)
    ln_pos = jnp.maximum(ln, 1e-300)
    bAx, bAy = rotate_xy(model.seg_bis_a[:, 0], model.seg_bis_a[:, 1], cs, ss)
    bBx, bBy = rotate_xy(model.seg_bis_b[:, 0], model.seg_bis_b[:, 1], cs, ss)
    return _Segments(
        Ax=Ax, Ay=Ay, abx=abx, aby=aby, ln=ln, ttx=abx / ln_pos, tty=aby / ln_pos,
        bAx=bAx, bAy=bAy, bBx=bBx, bBy=bBy, sax=sax, say=say,
    )


def _pair_terms(model, state, nodes, geo, i, seg, contacts):
    """Impact Mohr-Coulomb forces of the (node ``i``, segment ``seg``) pairs (any number of them,
    ``seg = -1`` an empty slot) on the placed segments ``geo``. **Returns:** as
    :func:`_debris_segment_terms`."""
    L = model.length
    vel, om = state.velocity, state.omega
    s = jnp.maximum(seg, 0)
    sb = model.seg_body[s]
    g = lambda x: x[s]  # noqa: E731
    ttx_, tty_, ln_ = g(geo.ttx), g(geo.tty), g(geo.ln)
    nnx, nny = tty_, -ttx_
    dx = nodes.px[i] - g(geo.Ax)
    dx = dx - L * jnp.round(dx / L)  # P - A, minimum image
    dy = nodes.py[i] - g(geo.Ay)
    gap_n = dx * nnx + dy * nny
    abx_, aby_ = g(geo.abx), g(geo.aby)
    bAx_, bAy_, bBx_, bBy_ = g(geo.bAx), g(geo.bAy), g(geo.bBx), g(geo.bBy)
    inbox = (
        (bAx_ * dy - bAy_ * dx >= 0)
        & (bBx_ * (dy - aby_) - bBy_ * (dx - abx_) < 0)
        & (gap_n > -0.5 * ln_)
        & (gap_n < model.skin)
    )
    engaged = (seg >= 0) & state.active[sb] & inbox
    # relative velocity of P against the material point of the segment under it
    # the projection Q = P - gap_n n, from the image of the segment body's centroid nearest P
    rsx = dx - gap_n * nnx + g(geo.sax)
    rsy = dy - gap_n * nny + g(geo.say)
    om_s = om[sb]
    vrx = nodes.vx[i] - (vel[sb, 0] - om_s * rsy)
    vry = nodes.vy[i] - (vel[sb, 1] + om_s * rsx)
    gap_t = contacts.gap_t_prev + model.dt * (vrx * ttx_ + vry * tty_)
    kind = model.kind[sb]
    dm, dd = model.laws.debris_matrix, model.debris_debris_per_side
    params = jax.tree_util.tree_map(lambda x, y: jnp.where(kind == 0, x, y), dm, dd)
    law = jax.vmap(impact_mohr_coulomb, in_axes=(0, 0, 0, 0, None))
    pn, pt, new = law(params, contacts, gap_n, gap_t, model.relaxation)
    trib = jnp.where(engaged, model.node_trib[i], 0.0)
    fx = (pn * nnx + pt * ttx_) * trib  # on the segment's body
    fy = (pn * nny + pt * tty_) * trib
    new = _fresh_where(engaged, new, gap_n)
    n_contact = jnp.sum(engaged & (gap_n < 0))
    n_acting = jnp.sum(engaged & ((gap_n < 0) | (pn != 0) | (pt != 0)), dtype=jnp.int32)
    return fx, fy, rsx * fy - rsy * fx, sb, i, new, n_contact, n_acting


def _debris_segment_terms(model, state, nodes, fr, nlist, contacts):
    """Impact Mohr-Coulomb forces of the debris nodes on the segments of their list.

    Each segment is placed once a step (world end point A, direction, length, normal, the
    bisectors closing its detection box, its offset from its body's centroid: ``ns`` segments),
    and the flat (npair,) pair list gathers them and its nodes, instead of rotating each
    pair's segment on its own; only the pairs found within the skin at the last build are
    evaluated.

    **Returns:** ``(fx, fy, t, sb, i, new, n_contact, n_acting)``: force (N/m) and torque (N)
    of each pair on the segment's body ``sb``, the pair's node ``i``, the new contact
    histories, the number of pairs in contact (``gap_n < 0``) and the number of pairs that act
    (in contact, or in the law's interaction range: a non-zero traction, see :func:`forces`).
    """
    geo = _segments(model, state, fr)
    return _pair_terms(model, state, nodes, geo, nlist.node, nlist.segment, contacts)


def pair_blocks(model) -> list[tuple[int, int]]:
    """The static blocks ``[(lo, hi), ...]`` of the flat pair list that the step evaluates one
    by one, each only when it holds a pair (``model.pair_block`` pairs a block, equal blocks;
    one block, the whole list, when ``pair_block = 0``)."""
    from .detection import pair_capacity

    npair = pair_capacity(model)
    if model.pair_block <= 0 or npair <= model.pair_block:
        return [(0, npair)]
    nblk = -(-npair // int(model.pair_block))
    bs = -(-npair // nblk)
    return [(lo, min(npair, lo + bs)) for lo in range(0, npair, bs)]


def _debris_segment_forces(model, state, nodes, fr, nlist, contacts, Fx, Fy, T):
    """The debris-segment forces added onto ``Fx``, ``Fy``, ``T`` (n,), block by block of the
    pair list (:func:`pair_blocks`): a block without a pair (``segment = -1`` throughout: the
    build packs the pairs at the front of the list, so most blocks are empty) is skipped by
    ``lax.cond``, and its histories are the fresh (zero) ones the evaluation would give. The
    reduced RVE fills 15-25 % of the list: the step evaluates the filled blocks only. Under
    ``vmap`` the ``lax.cond`` becomes a ``select`` that evaluates every block.

    **Returns:** ``(Fx, Fy, T, new contacts, n_contact, n_acting)``.
    """
    geo = _segments(model, state, fr)
    nb = model.node_body

    def run(F, seg, i, sub):
        Fx, Fy, T = F
        fx, fy, ts, sb, _, new, nc, na = _pair_terms(model, state, nodes, geo, i, seg, sub)
        # each pair pushes the segment's body and, opposite, its node's body
        pb = nb[i]
        Fx = Fx.at[sb].add(fx).at[pb].add(-fx)
        Fy = Fy.at[sb].add(fy).at[pb].add(-fy)
        T = T.at[sb].add(ts).at[pb].add(nodes.ry[i] * fx - nodes.rx[i] * fy)
        return (Fx, Fy, T), new, nc.astype(jnp.int32), na

    def skip(F, seg, i, sub):
        fresh = jax.tree_util.tree_map(jnp.zeros_like, sub)
        return F, fresh, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32)

    blocks = pair_blocks(model)
    if len(blocks) == 1:
        (Fx, Fy, T), new, nc, na = run((Fx, Fy, T), nlist.segment, nlist.node, contacts)
        return Fx, Fy, T, new, nc, na
    npair = nlist.segment.shape[0]
    nblk, bs = len(blocks), blocks[0][1] - blocks[0][0]
    pad = nblk * bs - npair  # the last block is completed with empty slots

    def split(x, fill):
        return jnp.concatenate([x, jnp.full((pad,), fill, x.dtype)]).reshape(nblk, bs)

    def one_block(F, xs):
        seg, i, sub = xs
        F, new, nc, na = jax.lax.cond(jnp.any(seg >= 0), run, skip, F, seg, i, sub)
        return F, (new, nc, na)

    # one compiled copy of the pair kernel, looped over the blocks
    xs = (
        split(nlist.segment, -1),
        split(nlist.node, 0),
        jax.tree_util.tree_map(lambda x: split(x, 0), contacts),
    )
    (Fx, Fy, T), (new, nc, na) = jax.lax.scan(one_block, (Fx, Fy, T), xs)
    new = jax.tree_util.tree_map(lambda x: x.reshape(-1)[:npair], new)
    return Fx, Fy, T, new, jnp.sum(nc), jnp.sum(na)


def _wall_terms(model, state, nodes):
    """Impact Mohr-Coulomb forces between the debris nodes and the workpiece surface: the force
    (N/m) on the workpiece (x, y components), the new wall histories and the number of nodes
    that act on it (in contact or with a non-zero traction, see :func:`forces`).

    Plane: gap ``y_w - p_y`` along the normal ``n = (0, -1)``, tangent ``t = (1, 0)``, slip rate
    ``v_x - v_t``. Profiled workpiece (`has_profile`): the segment under the node's x (periodic
    index ``floor(((p_x - x_w) mod L) / dx)``), of slope ``s``: ``t = (1, s) / r``,
    ``n = (s, -1) / r`` (out of the workpiece, downwards), ``r = sqrt(1 + s^2)``; the gap is the
    node's distance from the segment's line along n (> 0 below the surface, apart), the slip
    rate ``(v - (v_t, v_wy)) . t``. A flat profile gives the plane's numbers bit for bit."""
    yw = state.workpiece[1]
    if model.has_profile:
        L = model.length
        n_w = model.profile_z.shape[0]
        dx = L / n_w
        u = nodes.px - state.workpiece[0]
        u = u - L * jnp.floor(u / L)
        k = jnp.clip(jnp.floor(u / dx).astype(jnp.int32), 0, n_w - 1)
        s = model.profile_slope[k]
        r = jnp.sqrt(1.0 + s * s)
        y_line = yw + model.profile_z[k] + s * (u - k * dx)
        gap_n = (y_line - nodes.py) / r
        v_rel_t = ((nodes.vx - model.velocity) + (nodes.vy - state.workpiece[2]) * s) / r
    else:
        gap_n = yw - nodes.py  # outward normal of the workpiece: -y
        v_rel_t = nodes.vx - model.velocity  # tangent t = +x
    engaged = gap_n < model.skin
    gap_t = state.wall.gap_t_prev + model.dt * v_rel_t
    pn, pt, new = jax.vmap(impact_mohr_coulomb, in_axes=(None, 0, 0, 0, None))(
        model.laws.debris_workpiece, state.wall, gap_n, gap_t, model.relaxation
    )
    trib = jnp.where(engaged, model.node_trib, 0.0)
    new = _fresh_where(engaged, new, gap_n)
    n_acting = jnp.sum(engaged & ((gap_n < 0) | (pn != 0) | (pt != 0)), dtype=jnp.int32)
    if model.has_profile:
        # force on the workpiece: (p_n n + p_t t) trib
        return (pn * s + pt) / r * trib, (pt * s - pn) / r * trib, new, n_acting
    # force on the workpiece: (p_n n + p_t t) trib with n = (0, -1), t = (1, 0)
    return pt * trib, -pn * trib, new, n_acting


def _base_terms(model, state, fr, loose):
    """Impact Mohr-Coulomb forces between the base plane ``y = 0`` (outward normal +y, tangent
    +x) and the contour vertices of the loose matrix grains and of the debris (their contour
    nodes; a debris grain has no bond, so :func:`_loose` holds for it): the force (N/m) on
    each vertex's grain, its torque (N), the new base histories and the number of engaged
    vertices. A vertex is engaged while it is below the plane and its grain is loose and active;
    intact grains feel nothing."""
    vb = model.vertex_body
    pos, vel, om = state.position, state.velocity, state.omega
    rx, ry = rotate_xy(model.vertex_local[:, 0], model.vertex_local[:, 1], fr.c[vb], fr.s[vb])
    gap_n = pos[vb, 1] + ry
    v_t = vel[vb, 0] - om[vb] * ry
    engaged = loose[vb] & state.active[vb] & (gap_n < 0)
    gap_t = state.base.gap_t_prev + model.dt * v_t
    pn, pt, new = jax.vmap(impact_mohr_coulomb, in_axes=(None, 0, 0, 0, None))(
        model.base_law, state.base, gap_n, gap_t, model.relaxation
    )
    trib = jnp.where(engaged, model.vertex_trib, 0.0)
    fx, fy = -pt * trib, -pn * trib  # on the vertex: -(p_n n + p_t t) with n = +y, t = +x
    n_acting = jnp.sum(engaged, dtype=jnp.int32)
    return fx, fy, rx * fy - ry * fx, _fresh_where(engaged, new, gap_n), n_acting


def forces(model, state, nlist, contacts):
    """Total force (n, 2) N/m and torque (n,) N on the bodies, workpiece force, new histories
    (bonds, node-segment contacts, wall, base).

    Every body's cosine and sine are computed once; forces and torques are assembled component
    by component (scatter-adds of (nb,) and (npair,) arrays onto (n,) ones).

    The last output, ``n_updates`` (int32), counts the *contact updates* of the step, the pairs
    that carry load, as a DEM code counts its contacts:

    - a bond node pair whose two grains are active and whose bond is not fully broken
      (``D < 1``) or that transmits a non-zero force (a broken pair in compression acts as a
      penalty); a broken pair that is open and carries nothing is not counted;
    - a (debris node, segment) pair of the neighbour list inside the segment's detection box
      and *in contact*: overlapping (``gap_n < 0``) or inside the law's interaction range,
      i.e. with a non-zero normal or tangential traction (the impact Mohr-Coulomb law acts at
      ``gap_n <= p_cut / k`` only, so with ``p_cut = 0`` its range is ``gap_n < 0``); empty
      slots and candidates within the skin but apart are not counted;
    - a debris node against the workpiece under the same rule, and a loose grain's contour
      vertex below the base plane.
    """
    n = model.n_bodies
    Fx, Fy = model.external_force[:, 0], model.external_force[:, 1]
    T = jnp.zeros(n, Fx.dtype)
    bonds, new_contacts, wall, base, tip = state.bonds, contacts, state.wall, state.base, state.tip
    wp_force = jnp.zeros(2, Fx.dtype)
    n_contacts = jnp.asarray(0)
    n_updates = jnp.asarray(0, jnp.int32)
    fr = _frames(state)
    loose = _loose(model, state) if model.has_base_contact else None
    alpha = _presence(model, state.position) if model.smooth_ejection else None
    if model.has_bonds:
        fx, fy, ta, fbx, fby, tb, bi, _, _, _, bonds = _bond_terms(model, state, fr, loose)
        a = model.bond_a
        if alpha is not None:  # a pair acts with both its grains' weights (action = reaction)
            wab = alpha[a] * jnp.where(model.bond_b < 0, 1.0, alpha[bi])
            fx, fy, ta, fbx, fby, tb = (x * wab for x in (fx, fy, ta, fbx, fby, tb))
        Fx = Fx.at[a].add(fx).at[bi].add(fbx)
        Fy = Fy.at[a].add(fy).at[bi].add(fby)
        T = T.at[a].add(ta).at[bi].add(tb)
        live = state.active[a] & jnp.where(model.bond_b < 0, True, state.active[bi])
        carries = live & ((bonds.damage < 1.0) | (fx != 0) | (fy != 0))
        n_updates = n_updates + jnp.sum(carries, dtype=jnp.int32)
    if model.has_base_contact:
        fx, fy, tv, base, n_base = _base_terms(model, state, fr, loose)
        vb = model.vertex_body
        if alpha is not None:
            fx, fy, tv = fx * alpha[vb], fy * alpha[vb], tv * alpha[vb]
        Fx = Fx.at[vb].add(fx)
        Fy = Fy.at[vb].add(fy)
        T = T.at[vb].add(tv)
        n_updates = n_updates + n_base
    if model.has_indenter:
        fx, fy, tq, tb, tip, wp_force, n_tip = indenter_terms(model, state, fr)
        if alpha is not None:
            fx, fy, tq = fx * alpha[tb], fy * alpha[tb], tq * alpha[tb]
            wp_force = jnp.stack([-jnp.sum(fx), -jnp.sum(fy)])
        Fx = Fx.at[tb].add(fx)
        Fy = Fy.at[tb].add(fy)
        T = T.at[tb].add(tq)
        n_updates = n_updates + n_tip
    if model.has_debris:
        nodes = _nodes(model, state, fr)
        nb = model.node_body
        Fx, Fy, T, new_contacts, n_contacts, n_seg = _debris_segment_forces(
            model, state, nodes, fr, nlist, contacts, Fx, Fy, T
        )
        n_updates = n_updates + n_seg
        if model.has_workpiece:
            fwx, fwy, wall, n_wall = _wall_terms(model, state, nodes)
            Fx = Fx.at[nb].add(-fwx)
            Fy = Fy.at[nb].add(-fwy)
            T = T.at[nb].add(nodes.rx * -fwy - nodes.ry * -fwx)
            wp_force = jnp.stack([jnp.sum(fwx), jnp.sum(fwy)])
            n_updates = n_updates + n_wall
    F = jnp.stack([Fx, Fy], -1)
    return F, T, wp_force, bonds, new_contacts, wall, base, tip, n_contacts, n_updates


def meso_step(model, state):
    """Advance ``state`` by one step ``model.dt``. **Returns:** ``(new_state, StepInfo)``."""
    nlist, contacts = state.nlist, state.contacts
    if model.has_debris:
        nlist, contacts = jax.lax.cond(
            needs_rebuild(model, state),
            lambda: build_neighbour_list(model, state, state.nlist, state.contacts),
            lambda: (state.nlist, state.contacts),
        )
    return advance(model, state, nlist, contacts)


def advance(model, state, nlist, contacts):
    """The step of :func:`meso_step` after its rebuild decision: forces on the list `nlist`
    (with its contact histories `contacts`), then the update of velocities, poses, workpiece,
    ejections. :func:`meso_step` is ``advance`` after a ``lax.cond`` rebuild; a batch of
    scenes (``batch.meso_batch_step``) takes that decision for the whole batch instead, outside
    its ``vmap``. **Returns:** ``(new_state, StepInfo)``."""
    dt = model.dt
    L = model.length
    F, T, wp_force, bonds, contacts, wall, base, tip, n_contacts, n_updates = forces(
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
    if model.has_workpiece or model.has_indenter:
        ramp = model.load_ramp
        f_load = -model.pressure * L * jnp.where(
            ramp > 0, jnp.minimum(state.time / jnp.where(ramp > 0, ramp, 1.0), 1.0), 1.0
        )
        f_y = wp_force[1] + f_load
        if model.has_indenter:
            f_y = f_y - model.indenter_damping * wvy
        wvy = wvy + dt * f_y / model.workpiece_mass
        wy = wy + dt * wvy
        wx = wx + dt * model.velocity
        # the drive supplies -F_x at velocity v; the pressure load works on the vertical motion
        work = work + dt * (-wp_force[0] * model.velocity + f_load * wvy)
    # ejection (C.19): a matrix grain displaced by l_de that no intact bond holds to the matrix
    active = state.active
    ejected_at = state.ejected_at
    if model.has_bonds and not model.smooth_ejection:
        eject = _ejected(model, pos, bonds.damage, active)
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
            s.base,
            s.tip,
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
            base,
            tip,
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
        n_contact_updates=n_updates,
    )

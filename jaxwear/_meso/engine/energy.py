"""Energy budget of a mesoscale run: where the workpiece's work goes (a diagnostic).

From the states before and after each step, the contact kernels (``czm_fatigue``,
``impact_mohr_coulomb``, unchanged) are evaluated again at each state's poses, with its
histories, exactly as the step evaluates them, and each contact's energy is booked:

- **elastic energy** of a contact at an evaluation (J/m, traction x tributary length):
  ``trib (p_n g_n + p_t g_t) / 2`` for a bond node pair that is not broken (its branches pass
  through the origin: the secant law, the softening envelope and the compression penalty, the
  series spring included: ``p g / 2 = k_e u_e^2 / 2 + k_i delta^2 / 2``), ``trib (p_n^2 + p_t^2)
  / (2 k_c)`` for a broken one (case B: penalty ``k_c``, slip); ``trib (p_n g_n + p_t u_t) / 2``
  for an impact Mohr-Coulomb contact (``u_t = p_t / k_t`` its elastic tangential gap, i.e.
  ``gap_t - slip_t``; with ``p_cut = 0``, which is asked);
- **dissipation** of a contact between two consecutive evaluations: the work the law takes
  along the gaps' path, by the trapezoidal rule on its own tractions
  ``trib [(p_n' + p_n)(g_n - g_n') + (p_t' + p_t)(g_t - g_t')] / 2`` (exact on every linear
  branch), less its change of elastic energy. For a bond node pair that is the damage
  (cohesive and fatigue) and the broken pair's slip; for an impact contact the normal part is
  the impact damping (the drop ``(1 - zeta) k g^2 / 2`` when it turns from loading to
  unloading; zero at ``zeta = 1`` up to the rule's error at a kink) and the tangential part
  friction (``cap x slip``) and the tangential impact damping;
- the bond **dashpot**'s work: its traction of the step times the gaps' change over the step
  (the work it does on the bodies, all of it dissipated);
- **handover**: the elastic energy of a contact that stops (its node leaves the segment's
  detection box, or a rebuild drops its pair) less that of a contact that starts already
  loaded (a node crossing into the next segment's box at a corner): energy the detection
  removes or adds, not a law's;
- **ejection**: the kinetic energy of a grain when it is ejected (its velocity is set to 0).

The budget closes as ``load work + external work = kinetic + elastic + sum of dissipations +
handover + ejection + residual`` (changes since the start), the load work being the step's own
``MesoState.work`` (the drive that keeps v_t plus the pressure on the workpiece's vertical
motion) and the kinetic energy that of the bodies and the workpiece's vertical motion. The
residual is the explicit scheme's: the bodies move under the tractions of the step's start
(left-point rule, ``dt^2 |F|^2 / (2 m)`` per step between work and kinetic energy) while the laws
are booked by the trapezoidal rule, a difference of ``k dg^2 / 2`` per contact and step; both are
O(dt) over a fixed time and average out over an oscillation (docs/mesoscale_engine.md §3).

Nothing here changes a run: the diagnostic evaluates the laws a second time (about twice the
cost of the step). Exact switches only (no ``SmoothRelaxation``), no driven bodies (their drive's
work is not in ``MesoState.work``).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..contact.base import ExactRelaxation
from ..contact.czm import czm_fatigue
from ..contact.mohr_coulomb import impact_mohr_coulomb
from .kinematics import min_image, rotate_xy
from .model import bond_law, bond_law_axes
from .step import meso_step

__all__ = [
    "EnergyBudget",
    "EnergyCarry",
    "energy_start",
    "energy_step",
    "energy_rollout",
    "check_energy_model",
    "czm_elastic_energy",
]


class _Rec(eqx.Module):
    """One family of contacts at one evaluation: force-bearing tractions `pn`, `pt` (Pa; 0 where
    not engaged), gaps `gn`, `gt` (m), elastic energies `en`, `et` (J/m), tributary length
    `trib` (m), `on` (engaged), and for bonds the dashpot's tractions `dn`, `dt` (Pa)."""

    pn: jax.Array
    pt: jax.Array
    gn: jax.Array
    gt: jax.Array
    en: jax.Array
    et: jax.Array
    trib: jax.Array
    on: jax.Array
    dn: jax.Array
    dt: jax.Array


class _Eval(eqx.Module):
    """The contact records of one evaluation and the histories the laws return (to compare
    with the step's) and the pair list they were evaluated on."""

    bonds: _Rec
    pairs: _Rec
    pair_kind: jax.Array  # (npair,) 0: debris-matrix, 1: debris-debris
    wall: _Rec
    base: _Rec
    nlist: object
    new_bonds: object
    new_contacts: object
    new_wall: object
    new_base: object


class EnergyBudget(eqx.Module):
    """Energies since the start of a budget, J/m (per unit depth; every field a scalar).

    - `load_work`: work of the workpiece's imposed loads (drive and pressure), ``MesoState.work``;
      `external_work`: of the bodies' constant external forces.
    - `kinetic0`, `kinetic`: kinetic energy (bodies, the workpiece's vertical motion) at the
      start and now; `elastic0`, `elastic`: elastic energy of bonds and contacts.
    - `bond`: bond node pairs' dissipation (damage, cohesive and fatigue; broken pairs' slip);
      `dashpot`: the bond dashpots'.
    - `normal_matrix`, `normal_debris`, `normal_wall`, `normal_base`: normal (impact
      damping) dissipation of the debris-matrix, debris-debris, debris-workpiece and
      matrix-base contacts; `tangential_*`: their tangential dissipation (friction and the
      tangential impact damping).
    - `handover`: elastic energy removed (> 0) or added (< 0) by contacts that stop or start
      loaded; `ejected`: kinetic energy of the grains when ejected.
    - `scheme_kinetic`: the integrator's share, ``sum m |dv|^2 / 2`` over the steps (bodies,
      the workpiece's vertical motion): symplectic Euler's ``m (v1^2 - v0^2) / 2 = F . dx -
      m |dv|^2 / 2``; `scheme_laws`: the laws' share, ``sum trib (p - p')(g - g') / 2``, the
      trapezoidal rule of the booking less the left-point rule by which the bodies moved.
      Both O(dt) over a fixed time; the `residual` is their difference (:attr:`closure`).
    """

    load_work: jax.Array
    external_work: jax.Array
    kinetic0: jax.Array
    kinetic: jax.Array
    elastic0: jax.Array
    elastic: jax.Array
    bond: jax.Array
    dashpot: jax.Array
    normal_matrix: jax.Array
    normal_debris: jax.Array
    normal_wall: jax.Array
    normal_base: jax.Array
    tangential_matrix: jax.Array
    tangential_debris: jax.Array
    tangential_wall: jax.Array
    tangential_base: jax.Array
    handover: jax.Array
    ejected: jax.Array
    scheme_kinetic: jax.Array
    scheme_laws: jax.Array

    @property
    def impact(self):
        """Normal (impact damping) dissipation of all debris and base contacts, J/m."""
        return self.normal_matrix + self.normal_debris + self.normal_wall + self.normal_base

    @property
    def friction(self):
        """Tangential dissipation (friction, tangential impact damping) of all contacts, J/m."""
        return (
            self.tangential_matrix + self.tangential_debris + self.tangential_wall
            + self.tangential_base
        )

    @property
    def dissipated(self):
        """All dissipations, J/m: bonds, dashpots, impact damping, friction."""
        return self.bond + self.dashpot + self.impact + self.friction

    @property
    def residual(self):
        """``load + external work - (Δkinetic + Δelastic + dissipated + handover + ejected)``,
        J/m: the explicit scheme's O(dt) error (module docstring)."""
        supplied = self.load_work + self.external_work
        booked = (self.kinetic - self.kinetic0) + (self.elastic - self.elastic0)
        return supplied - booked - self.dissipated - self.handover - self.ejected

    @property
    def closure(self):
        """``residual - (scheme_kinetic - scheme_laws)``, J/m: what the scheme's two known
        O(dt) terms leave; the linearised rotation of the contact points over a step (the
        bodies' work uses ``dx + dtheta x r``, the laws the gaps' change), O(dt^2)."""
        return self.residual - (self.scheme_kinetic - self.scheme_laws)

    def as_dict(self) -> dict:
        """Host floats of every field and of `impact`, `friction`, `dissipated`, `residual`,
        `closure`."""
        d = {f: float(getattr(self, f)) for f in self.__dataclass_fields__}
        for p in ("impact", "friction", "dissipated", "residual", "closure"):
            d[p] = float(getattr(self, p))
        return d


class EnergyCarry(eqx.Module):
    """What the budget carries from step to step: the last evaluation, the sums, and the
    state they are at."""

    last: _Eval
    budget: EnergyBudget
    state: object


# ---------------------------------------------------------------- re-evaluation of the laws


def _rec(pn, pt, gn, gt, en, et, trib, on, dn=None, dt=None):
    z = jnp.zeros_like(pn)
    return _Rec(pn=pn, pt=pt, gn=gn, gt=gt, en=en, et=et, trib=trib, on=on,
                dn=z if dn is None else dn, dt=z if dt is None else dt)


def _fresh_where(mask, st, like):
    z = jnp.zeros_like(like)
    return jax.tree_util.tree_map(lambda x: jnp.where(mask, x, z), st)


def _impact_rec(params, hist, gap_n, gap_t, trib, on, vmap_params):
    law = jax.vmap(impact_mohr_coulomb, in_axes=(0 if vmap_params else None, 0, 0, 0))
    pn, pt, new = law(params, hist, gap_n, gap_t)
    pn = jnp.where(on, pn, 0.0)
    pt = jnp.where(on, pt, 0.0)
    tr = jnp.where(on, trib, 0.0)
    en = 0.5 * tr * pn * gap_n
    et = 0.5 * tr * pt * (gap_t - new.slip_t)  # u_t = gap_t - slip = p_t / k_t
    return _rec(pn, pt, gap_n, gap_t, en, et, tr, on), _fresh_where(on, new, gap_n)


def _bonds(model, s, cs):
    c, sn = cs
    a, b = model.bond_a, model.bond_b
    base = b < 0
    bi = jnp.maximum(b, 0)
    pos, vel, om = s.position, s.velocity, s.omega
    rax, ray = rotate_xy(model.bond_ra[:, 0], model.bond_ra[:, 1], c[a], sn[a])
    rbx, rby = rotate_xy(model.bond_rb[:, 0], model.bond_rb[:, 1], c[bi], sn[bi])
    nx, ny = rotate_xy(model.bond_n0[:, 0], model.bond_n0[:, 1], c[a], sn[a])
    tx, ty = rotate_xy(model.bond_t0[:, 0], model.bond_t0[:, 1], c[a], sn[a])
    pbx = jnp.where(base, model.bond_rb[:, 0], pos[bi, 0] + rbx + model.bond_shift)
    pby = jnp.where(base, model.bond_rb[:, 1], pos[bi, 1] + rby)
    gx, gy = pbx - (pos[a, 0] + rax), pby - (pos[a, 1] + ray)
    gap_n, gap_t = gx * nx + gy * ny, gx * tx + gy * ty
    live = s.active[a] & jnp.where(base, True, s.active[bi])
    dvx = jnp.where(base, 0.0, vel[bi, 0] - om[bi] * rby) - (vel[a, 0] - om[a] * ray)
    dvy = jnp.where(base, 0.0, vel[bi, 1] + om[bi] * rbx) - (vel[a, 1] + om[a] * rax)
    law = functools.partial(czm_fatigue, fatigue=model.fatigue)
    bond = bond_law(model)
    axes = (bond_law_axes(model), 0, 0, 0)
    pn, pt, new = jax.vmap(law, in_axes=axes)(bond, s.bonds, gap_n, gap_t)
    holding = (s.bonds.damage < 1.0) | (gap_n < 0)
    if model.has_base_contact:
        low = jnp.ones(model.n_bodies).at[a].min(jnp.where(base, s.bonds.damage, 1.0))
        drop = base & (low >= 1.0)[a]
        pn = jnp.where(drop, jnp.maximum(pn, 0.0), pn)
        holding = holding & ~drop
    eta = model.bond_damping
    dn = jnp.where(live & holding, eta * (dvx * nx + dvy * ny), 0.0)
    dt_ = jnp.where(live & holding, eta * (dvx * tx + dvy * ty), 0.0)
    pn, pt = jnp.where(live, pn, 0.0), jnp.where(live, pt, 0.0)
    tr = jnp.where(live, model.bond_trib, 0.0)
    en, et = czm_elastic_energy(bond, s.bonds.damage, pn, pt, gap_n, gap_t, tr)
    new = jax.tree_util.tree_map(lambda x, y: jnp.where(live, x, y), new, s.bonds)
    return _rec(pn, pt, gap_n, gap_t, en, et, tr, live, dn, dt_), new


def czm_elastic_energy(bond, damage_before, p_n, p_t, gap_n, gap_t, trib):
    """Elastic energy (J/m: normal, tangential) of bond node pairs whose law returned the
    tractions `p_n`, `p_t` (Pa) at the total gaps `gap_n`, `gap_t` (m), from the damage
    `damage_before` of the step (-), tributary length `trib` (m): ``trib p g / 2`` while not
    broken (every branch of the law, the series spring included, passes through the origin),
    ``trib p^2 / (2 k_c)`` once broken (case B: the penalty ``k_c`` in series, with slip)."""
    broken = damage_before >= 1.0
    k_c = bond.series_stiffness
    en = 0.5 * trib * jnp.where(broken, p_n * p_n / k_c, p_n * gap_n)
    et = 0.5 * trib * jnp.where(broken, p_t * p_t / k_c, p_t * gap_t)
    return en, et


def _nodes(model, s, cs):
    c, sn = cs
    nb = model.node_body
    rx, ry = rotate_xy(model.node_local[:, 0], model.node_local[:, 1], c[nb], sn[nb])
    px, py = s.position[nb, 0] + rx, s.position[nb, 1] + ry
    vx = s.velocity[nb, 0] - s.omega[nb] * ry
    vy = s.velocity[nb, 1] + s.omega[nb] * rx
    return px, py, vx, vy


def _pairs(model, s, cs, nodes, nlist, contacts):
    c, sn = cs
    L = model.length
    px, py, vx, vy = nodes
    bs = model.seg_body
    cb, sb_ = c[bs], sn[bs]
    sax, say = rotate_xy(model.seg_a[:, 0], model.seg_a[:, 1], cb, sb_)
    sbx, sby = rotate_xy(model.seg_b[:, 0], model.seg_b[:, 1], cb, sb_)
    Ax, Ay = s.position[bs, 0] + sax, s.position[bs, 1] + say
    abx, aby = s.position[bs, 0] + sbx - Ax, s.position[bs, 1] + sby - Ay
    ln = jnp.sqrt(abx * abx + aby * aby)
    tx, ty = abx / jnp.maximum(ln, 1e-300), aby / jnp.maximum(ln, 1e-300)
    bAx, bAy = rotate_xy(model.seg_bis_a[:, 0], model.seg_bis_a[:, 1], cb, sb_)
    bBx, bBy = rotate_xy(model.seg_bis_b[:, 0], model.seg_bis_b[:, 1], cb, sb_)
    seg = nlist.segment
    i = nlist.node
    k = jnp.maximum(seg, 0)
    body = bs[k]
    nnx, nny = ty[k], -tx[k]
    dx = px[i] - Ax[k]
    dx = dx - L * jnp.round(dx / L)
    dy = py[i] - Ay[k]
    gap_n = dx * nnx + dy * nny
    inbox = (
        (bAx[k] * dy - bAy[k] * dx >= 0)
        & (bBx[k] * (dy - aby[k]) - bBy[k] * (dx - abx[k]) < 0)
        & (gap_n > -0.5 * ln[k])
        & (gap_n < model.skin)
    )
    on = (seg >= 0) & s.active[body] & inbox
    rsx = dx - gap_n * nnx + sax[k]
    rsy = dy - gap_n * nny + say[k]
    om = s.omega[body]
    vrx = vx[i] - (s.velocity[body, 0] - om * rsy)
    vry = vy[i] - (s.velocity[body, 1] + om * rsx)
    gap_t = contacts.gap_t_prev + model.dt * (vrx * tx[k] + vry * ty[k])
    kind = model.kind[body]
    dm, dd = model.laws.debris_matrix, model.debris_debris_per_side
    params = jax.tree_util.tree_map(lambda x, y: jnp.where(kind == 0, x, y), dm, dd)
    rec, new = _impact_rec(params, contacts, gap_n, gap_t, model.node_trib[i], on, True)
    return rec, new, kind


def _wall(model, s, nodes):
    px, py, vx, vy = nodes
    yw = s.workpiece[1]
    if model.has_profile:
        L = model.length
        n_w = model.profile_z.shape[0]
        dxw = L / n_w
        u = px - s.workpiece[0]
        u = u - L * jnp.floor(u / L)
        k = jnp.clip(jnp.floor(u / dxw).astype(jnp.int32), 0, n_w - 1)
        sl = model.profile_slope[k]
        r = jnp.sqrt(1.0 + sl * sl)
        gap_n = (yw + model.profile_z[k] + sl * (u - k * dxw) - py) / r
        v_t = ((vx - model.velocity) + (vy - s.workpiece[2]) * sl) / r
    else:
        gap_n = yw - py
        v_t = vx - model.velocity
    on = gap_n < model.skin
    gap_t = s.wall.gap_t_prev + model.dt * v_t
    return _impact_rec(model.laws.debris_workpiece, s.wall, gap_n, gap_t, model.node_trib, on,
                       False)


def _base(model, s, cs):
    c, sn = cs
    vb = model.vertex_body
    rx, ry = rotate_xy(model.vertex_local[:, 0], model.vertex_local[:, 1], c[vb], sn[vb])
    gap_n = s.position[vb, 1] + ry
    base = model.bond_b < 0
    low = jnp.ones(model.n_bodies).at[model.bond_a].min(jnp.where(base, s.bonds.damage, 1.0))
    on = (low >= 1.0)[vb] & s.active[vb] & (gap_n < 0)
    gap_t = s.base.gap_t_prev + model.dt * (s.velocity[vb, 0] - s.omega[vb] * ry)
    return _impact_rec(model.base_law, s.base, gap_n, gap_t, model.vertex_trib, on, False)


def _empty(n):
    z = jnp.zeros(n)
    return _rec(z, z, z, z, z, z, z, jnp.zeros(n, bool))


def _evaluate(model, s, nlist) -> _Eval:
    """The laws at ``s``'s poses with its histories, as :func:`meso_step` evaluates them on the
    pair list `nlist` it used (``new.nlist`` of the step from ``s``: rebuilt or not), the
    histories carried onto it as a rebuild carries them."""
    cs = (jnp.cos(s.angle), jnp.sin(s.angle))
    ns = int(model.seg_body.shape[0])
    contacts = _move(s.contacts, s.nlist, nlist, ns)[0]
    npair = int(nlist.segment.shape[0])
    if model.has_bonds:
        bonds, new_bonds = _bonds(model, s, cs)
    else:
        bonds, new_bonds = _empty(model.n_bond_nodes), s.bonds
    pairs, new_contacts, kind = _empty(npair), contacts, jnp.zeros(npair, jnp.int32)
    wall, new_wall = _empty(model.n_nodes), s.wall
    if model.has_debris:
        nodes = _nodes(model, s, cs)
        pairs, new_contacts, kind = _pairs(model, s, cs, nodes, nlist, contacts)
        if model.has_workpiece:
            wall, new_wall = _wall(model, s, nodes)
    nv = int(model.vertex_body.shape[0])
    base, new_base = _empty(nv), s.base
    if model.has_base_contact:
        base, new_base = _base(model, s, cs)
    return _Eval(bonds=bonds, pairs=pairs, pair_kind=kind, wall=wall, base=base, nlist=nlist,
                 new_bonds=new_bonds, new_contacts=new_contacts, new_wall=new_wall,
                 new_base=new_base)


def _move(tree, old_list, new_list, ns):
    """Per-pair arrays `tree` (on `old_list`'s pairs) moved onto `new_list`'s, as a rebuild
    carries the contact histories (a pair matched by its key ``node x ns + segment``; a pair
    absent before gets zeros). **Returns:** ``(moved, kept)``, `kept` (npair,) bool: the old
    pairs that `new_list` keeps."""
    big = jnp.iinfo(jnp.int64).max

    def key(nl):
        return jnp.where(nl.segment >= 0, nl.node.astype(jnp.int64) * ns + nl.segment, big)

    ok, nk = key(old_list), key(new_list)
    order = jnp.argsort(ok)
    sk = ok[order]
    n = ok.shape[0]
    j = jnp.clip(jnp.searchsorted(sk, nk), 0, n - 1)
    has = (sk[j] == nk) & (new_list.segment >= 0)
    src = order[j]
    moved = jax.tree_util.tree_map(lambda x: jnp.where(has, x[src], jnp.zeros_like(x)), tree)
    kept = jnp.zeros(n, bool).at[jnp.where(has, src, n)].set(True, mode="drop")
    return moved, kept


def _transition(p: _Rec, c: _Rec):
    """Normal and tangential dissipation (J/m) between two evaluations of one family, the
    handover energy and the dashpot's work (see the module's docstring)."""
    cont = p.on & c.on
    leave = p.on & ~c.on
    enter = ~p.on & c.on
    wn = 0.5 * p.trib * (p.pn + c.pn) * (c.gn - p.gn)
    wt = 0.5 * p.trib * (p.pt + c.pt) * (c.gt - p.gt)
    dn = jnp.where(cont, wn - (c.en - p.en), jnp.where(leave, wn, 0.0))
    dt = jnp.where(cont, wt - (c.et - p.et), jnp.where(leave, wt, 0.0))
    hand = jnp.where(leave, p.en + p.et, 0.0) - jnp.where(enter, c.en + c.et, 0.0)
    dash = p.trib * (p.dn * (c.gn - p.gn) + p.dt * (c.gt - p.gt))
    dash = jnp.where(p.on, dash, 0.0)
    # trapezoidal booking less the left-point work the bodies did (cont. and leaving)
    sch = 0.5 * p.trib * ((c.pn - p.pn) * (c.gn - p.gn) + (c.pt - p.pt) * (c.gt - p.gt))
    sch = jnp.where(p.on, sch, 0.0)
    return jnp.sum(dn), jnp.sum(dt), jnp.sum(hand), jnp.sum(dash), jnp.sum(sch)


def _elastic(ev: _Eval):
    return sum(jnp.sum(r.en + r.et) for r in (ev.bonds, ev.pairs, ev.wall, ev.base))


def _kinetic(model, s):
    m, J = model.mass, model.inertia
    k = jnp.where(s.active, m * jnp.sum(s.velocity**2, 1) + J * s.omega**2, 0.0)
    return 0.5 * jnp.sum(k) + 0.5 * model.workpiece_mass * s.workpiece[2] ** 2


def check_energy_model(model) -> None:
    """Refuse (``ValueError``) a model the budget cannot book: smooth switches, driven bodies
    (their drive's work is not in ``MesoState.work``), impact laws with a tensile cut-off."""
    if not isinstance(model.relaxation, ExactRelaxation):
        raise ValueError(
            f"relaxation = {type(model.relaxation).__name__}: the energy budget needs the exact "
            "contact switches (jaxwear.EXACT)"
        )
    n_driven = int(np.sum(np.asarray(model.driven)))
    if n_driven:
        raise ValueError(
            f"{n_driven} driven bodies: the energy budget does not book a drive's work "
            "(valid: none driven)"
        )
    for name in ("debris_matrix", "debris_debris", "debris_workpiece"):
        p_cut = float(np.max(np.asarray(getattr(model.laws, name).p_cut)))
        if p_cut != 0.0:
            raise ValueError(
                f"laws.{name}.p_cut = {p_cut:.6g} Pa: the energy budget books impact laws "
                "without a tensile cut-off only (valid: 0 Pa)"
            )
    if float(np.max(np.asarray(model.base_law.p_cut))) != 0.0:
        raise ValueError("base_law.p_cut must be 0 Pa for the energy budget")


def energy_start(model, state):
    """Start a budget at ``state``: its first step (the laws' first evaluation needs the pair
    list that step uses). **Returns:** ``(new_state, carry)``; the carry's budget is at
    ``state`` (every sum zero)."""
    new, _ = meso_step(model, state)
    ev = _evaluate(model, state, new.nlist)
    z = jnp.asarray(0.0, jnp.float64)
    kin, el = _kinetic(model, state), _elastic(ev)
    b = EnergyBudget(
        load_work=z, external_work=z, kinetic0=kin, kinetic=kin, elastic0=el, elastic=el,
        bond=z, dashpot=z, normal_matrix=z, normal_debris=z, normal_wall=z, normal_base=z,
        tangential_matrix=z, tangential_debris=z, tangential_wall=z, tangential_base=z,
        handover=z, ejected=z, scheme_kinetic=z, scheme_laws=z,
    )
    return new, EnergyCarry(last=ev, budget=b, state=state)


def _mismatch(ev: _Eval, new):
    mis = jnp.max(jnp.abs(new.bonds.damage - ev.new_bonds.damage), initial=0.0)
    for x, y in ((new.contacts, ev.new_contacts), (new.wall, ev.new_wall),
                 (new.base, ev.new_base)):
        for u, v in zip(jax.tree_util.tree_leaves(x), jax.tree_util.tree_leaves(y), strict=True):
            mis = jnp.maximum(mis, jnp.max(jnp.abs(u - v), initial=0.0))
    return mis


def energy_step(model, state, carry: EnergyCarry):
    """One :func:`jaxwear.meso_step` from ``state`` and the booking of ``state``'s evaluation
    against the previous one (the budget lags the run by one step: after it, the carry's
    budget is at ``state``).

    **Returns:** ``(new_state, new_carry, mismatch)``, `mismatch` the largest difference
    between the histories the step returned and those of the re-evaluated laws (bond damage,
    -; contact gaps and slips, m): zero to rounding when the diagnostic evaluates what the step
    did.
    """
    new, _ = meso_step(model, state)
    p, b, old = carry.last, carry.budget, carry.state
    ev = _evaluate(model, state, new.nlist)
    mis = _mismatch(ev, new)
    # the last evaluation's pair records, onto this evaluation's pair list
    ns = int(model.seg_body.shape[0])
    pairs_prev, kept = _move(p.pairs, p.nlist, ev.nlist, ns)
    dropped = jnp.sum(jnp.where(p.pairs.on & ~kept, p.pairs.en + p.pairs.et, 0.0))
    bn, bt, bh, dash, bs = _transition(p.bonds, ev.bonds)
    is_m = ev.pair_kind == 0

    def only(r, mask):
        return jax.tree_util.tree_map(lambda x: jnp.where(mask, x, jnp.zeros_like(x)), r)

    mn, mt, mh, _, ms = _transition(only(pairs_prev, is_m), only(ev.pairs, is_m))
    dn, dt, dh, _, ds = _transition(only(pairs_prev, ~is_m), only(ev.pairs, ~is_m))
    wn, wt, wh, _, ws = _transition(p.wall, ev.wall)
    vn, vt, vh, _, vs = _transition(p.base, ev.base)
    d = min_image(state.position - old.position, model.length)
    ext = jnp.sum(jnp.where(old.active[:, None], model.external_force * d, 0.0))
    gone = old.active & ~state.active
    m, J = model.mass, model.inertia
    # the ejected grains' kinetic energy, at their velocity of the step before it is set to 0
    ke_gone = 0.5 * jnp.sum(
        jnp.where(gone, m * jnp.sum(old.velocity**2, 1) + J * old.omega**2, 0.0)
    )
    # symplectic Euler's kinetic-energy term, m |dv|^2 / 2 (bodies active before and after)
    both = old.active & state.active & ~model.driven
    dv, dw = state.velocity - old.velocity, state.omega - old.omega
    s_kin = 0.5 * jnp.sum(jnp.where(both, m * jnp.sum(dv * dv, 1) + J * dw * dw, 0.0))
    s_kin = s_kin + 0.5 * model.workpiece_mass * (state.workpiece[2] - old.workpiece[2]) ** 2
    nb = EnergyBudget(
        load_work=b.load_work + (state.work - old.work),
        external_work=b.external_work + ext,
        kinetic0=b.kinetic0,
        kinetic=_kinetic(model, state),
        elastic0=b.elastic0,
        elastic=_elastic(ev),
        bond=b.bond + bn + bt,
        dashpot=b.dashpot + dash,
        normal_matrix=b.normal_matrix + mn,
        normal_debris=b.normal_debris + dn,
        normal_wall=b.normal_wall + wn,
        normal_base=b.normal_base + vn,
        tangential_matrix=b.tangential_matrix + mt,
        tangential_debris=b.tangential_debris + dt,
        tangential_wall=b.tangential_wall + wt,
        tangential_base=b.tangential_base + vt,
        handover=b.handover + bh + mh + dh + wh + vh + dropped,
        ejected=b.ejected + ke_gone,
        scheme_kinetic=b.scheme_kinetic + s_kin,
        scheme_laws=b.scheme_laws + bs + ms + ds + ws + vs,
    )
    return new, EnergyCarry(last=ev, budget=nb, state=state), mis


@eqx.filter_jit
def energy_rollout(model, state, carry: EnergyCarry, n: int):
    """`n` steps from ``state`` with their energy booking (one compiled ``lax.scan``).

    **Returns:** ``(state, carry, (residual, closure), mismatch)``: the final state and carry
    (its budget one step behind the state, :func:`energy_step`), the budget's residual and
    closure after each step, (n,) J/m each, and the largest history mismatch of the run."""

    def body(c, _):
        s, ec, worst = c
        s, ec, mis = energy_step(model, s, ec)
        return (s, ec, jnp.maximum(worst, mis)), (ec.budget.residual, ec.budget.closure)

    (state, carry, worst), resid = jax.lax.scan(
        body, (state, carry, jnp.asarray(0.0, jnp.float64)), None, length=n
    )
    return state, carry, resid, worst

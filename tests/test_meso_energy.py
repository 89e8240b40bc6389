"""The explicit scheme: a free bonded pair spinning (angular momentum, energy), and the fatigue
damage's convergence in the step."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw
from jaxwear._meso.engine.geometry import square_grid_microstructure
from jaxwear._meso.engine.model import LawSet, build_meso_model
from jaxwear._meso.engine.run import meso_simulate
from jaxwear._meso.engine.state import initial_state
from jaxwear._meso.engine.step import meso_step

K0 = 1e18  # Pa/m, Tab. C-5's interface
K_E = 8.36e14  # Pa/m, the scene's grain spring (E_m/100)


@eqx.filter_jit
def _spin(model, state, n):
    def body(s, _):
        s = meso_step(model, s)[0]
        return s, (s.position, s.angle, s.velocity, s.omega)

    return jax.lax.scan(body, state, None, length=n)[1]


def test_free_spinning_pair_conserves_angular_momentum_and_energy():
    # two square grains (a = 2 um) bonded along their common side, nothing else, set spinning
    # about their centre of mass at w0 = 2e7 rad/s: the centrifugal load (~4 MPa) keeps the bond
    # elastic (p << p_lim), where a node pair's force is k_s trib g, parallel to the pair's gap
    # g = P_b - P_a (normal and tangential stiffness equal). Such central pair forces have no net
    # torque, and symplectic Euler (v first, then x with the new v) conserves
    # L = sum m x x v + J w exactly: L_{n+1} - L_n = dt sum (x_n x F_n + T_n) = 0, so L is kept
    # to rounding (1e-13 over 4000 steps asked; ~1e-16 per step). The energy
    # E = kinetic + sum k_s trib |g|^2 / 2 is that of a modified Hamiltonian, bounded but
    # not constant: its swing is O(dt w_max) of the spring energy exchanged (dt w_max = 0.4),
    # and no drift: the last quarter's mean equals the first quarter's to 1e-3 of the spring
    # energy, and the swing stays below the spring energy's own amplitude. No ejection: the
    # spinning pair's centroids leave their places while no base holds it (a cluster torn out).
    a = 2e-6
    micro = square_grid_microstructure(2, 1, a, periodic=False, base=False)
    bond = jw.CZMParams(k0=K0, p_lim=800e6, delta_res=2e-9, dD_f_n=0.0, k_e=K_E)
    model = build_meso_model(micro, None, laws=LawSet(bond=bond), matrix_density=8900.0,
                             ejection_length=math.inf)
    m = np.asarray(model.mass)
    J = np.asarray(model.inertia)
    x0 = np.asarray(model.ref_position)
    xc = (m[:, None] * x0).sum(0) / m.sum()
    w0 = 2e7
    r = x0 - xc
    v0 = w0 * np.c_[-r[:, 1], r[:, 0]]
    state = initial_state(model, velocity=v0)
    state = eqx.tree_at(lambda s: s.omega, state, np.full(2, w0))
    n = 4000
    pos, ang, vel, om = (np.asarray(x) for x in _spin(model, state, n))
    assert ang[-1, 0] > 2.0  # turned by more than 2 rad (dt w0 = 6.3e-4 a step)

    def ang_mom(p, v, w):
        return (m * (p[..., 0] * v[..., 1] - p[..., 1] * v[..., 0])).sum(-1) + (J * w).sum(-1)

    L0 = ang_mom(x0, v0, np.full(2, w0))
    L = ang_mom(pos, vel, om)
    np.testing.assert_allclose(L, L0, rtol=1e-13)

    k_s = float(bond.series_stiffness)
    ra, rb = np.asarray(model.bond_ra), np.asarray(model.bond_rb)
    ia, ib = np.asarray(model.bond_a), np.asarray(model.bond_b)
    trib = np.asarray(model.bond_trib)

    def rot(r, t):
        c, s = np.cos(t)[..., None], np.sin(t)[..., None]
        return np.stack([c[..., 0] * r[..., 0] - s[..., 0] * r[..., 1],
                         s[..., 0] * r[..., 0] + c[..., 0] * r[..., 1]], -1)

    pa = pos[:, ia] + rot(ra[None], ang[:, ia])
    pb = pos[:, ib] + rot(rb[None], ang[:, ib])
    e_spring = 0.5 * k_s * (trib * ((pb - pa) ** 2).sum(-1)).sum(-1)
    e_kin = 0.5 * (m * (vel**2).sum(-1)).sum(-1) + 0.5 * (J * om**2).sum(-1)
    E = e_kin + e_spring
    E0 = 0.5 * (m * (v0**2).sum(-1)).sum() + 0.5 * (J * w0**2).sum()
    swing = e_spring.max() - e_spring.min()
    assert swing > 1e-9 * E0  # the bond does stretch and exchange energy
    q = n // 4
    np.testing.assert_allclose(E[-q:].mean(), E[:q].mean(), atol=1e-3 * swing)
    assert np.abs(E - E0).max() < swing


@pytest.mark.slow  # 15-25 s: three runs of 200, 400, 800 steps
def test_fatigue_damage_converges_at_first_order_in_the_step():
    # one grain held, its bonded neighbour launched at 100 m/s: the bond (Tab. C-5's interface in
    # series with the scene's spring) oscillates elastically at up to ~390 MPa, above p_f, and
    # fatigues (C.17, dD_f = 1e-10 1/Pa: D ~ 0.09 after 7 periods). Over the same time at dt,
    # dt/2, dt/4 the damage's differences shrink at the scheme's order: symplectic Euler's
    # trajectory is first order, and so is the per-step fatigue sum. Measured order 1.07 (and
    # 1.07 again at dt/8); [0.8, 1.3] asked, and D at dt/2 within 10 % of D at dt/4 (6 %).
    micro = square_grid_microstructure(2, 1, 2e-6, periodic=False, base=False)
    bond = jw.CZMParams(k0=K0, p_lim=800e6, delta_res=2e-9, p_f=10e6, dD_f_n=1e-10, k_e=K_E)
    base = build_meso_model(micro, None, laws=LawSet(bond=bond), driven=np.array([True, False]))
    dt0 = float(base.dt)
    v0 = np.array([[0.0, 0.0], [100.0, 0.0]])
    damage = []
    for k in (1, 2, 4):
        model = eqx.tree_at(lambda m: m.dt, base, jnp.asarray(dt0 / k))
        run = meso_simulate(model, initial_state(model, velocity=v0), 200 * k, save_every=100)
        damage.append(np.asarray(run.state.bonds.damage))
    assert damage[2].min() > 0.05  # the bond did fatigue
    e1 = np.abs(damage[0] - damage[1]).sum()
    e2 = np.abs(damage[1] - damage[2]).sum()
    assert 0.8 <= np.log2(e1 / e2) <= 1.3
    np.testing.assert_allclose(damage[1], damage[2], rtol=0.1)


def _stored_and_kinetic(model, s, k_s, k_dm, k_dw):
    """Kinetic energy (bodies and workpiece) and the elastic energy of the intact bonds
    (``k_s trib |g|^2 / 2``) and of the penalty contacts (``k trib min(g, 0)^2 / 2``), J/m."""
    act = s.active
    m, J = model.mass, model.inertia
    kin = 0.5 * jnp.sum(jnp.where(act, m * jnp.sum(s.velocity**2, 1) + J * s.omega**2, 0.0))
    kin = kin + 0.5 * model.workpiece_mass * s.workpiece[2] ** 2
    a, b = model.bond_a, model.bond_b
    base = b < 0
    bi = jnp.maximum(b, 0)

    def rot(r, th):
        c, sn = jnp.cos(th), jnp.sin(th)
        return jnp.stack([c * r[:, 0] - sn * r[:, 1], sn * r[:, 0] + c * r[:, 1]], -1)

    pa = s.position[a] + rot(model.bond_ra, s.angle[a])
    shift = jnp.stack([model.bond_shift, 0 * model.bond_shift], -1)
    pb = jnp.where(
        base[:, None], model.bond_rb, s.position[bi] + rot(model.bond_rb, s.angle[bi]) + shift
    )
    e_bond = 0.5 * k_s * jnp.sum(model.bond_trib * jnp.sum((pb - pa) ** 2, 1))
    sb = model.seg_body[jnp.maximum(s.nlist.segment, 0)]
    k_seg = jnp.where(model.kind[sb] == 0, k_dm, k_dm / 2)  # debris-debris: per-side halves
    # the compact pair list: pair i joins node nlist.node[i] and segment nlist.segment[i]
    # (segment -1: an empty slot)
    live = s.nlist.segment >= 0
    g = jnp.where(live, jnp.minimum(s.contacts.gap_n_prev, 0.0), 0.0)
    e_c = 0.5 * jnp.sum(k_seg * model.node_trib[jnp.maximum(s.nlist.node, 0)] * g**2)
    e_w = 0.5 * k_dw * jnp.sum(model.node_trib * jnp.minimum(s.wall.gap_n_prev, 0.0) ** 2)
    return kin, e_bond + e_c + e_w


@pytest.mark.slow  # 3-4 min on a loaded machine: one compile of 3000 steps of the small scene
def test_small_scene_energy_balance_without_dissipation():
    # the shared small scene with every dissipation off (mu = 0, zeta = 1: elastic penalty
    # contacts; bonds of Tab. C-5's interface in series with a spring, too strong to damage; no
    # dashpot), the workpiece launched down at 5 m/s onto the debris under 3.4 MPa: the load's
    # work plus the initial kinetic energy equals kinetic + elastic energy at every step, up to
    # the scheme's O(dt) offset. For the workpiece under its constant load f (mass M,
    # a = f / M), symplectic Euler's work f dt sum v_k exceeds its kinetic-energy gain by
    # f a dt^2 n / 2 = M a^2 t dt / 2 (1.25e-5 of the initial energy here); the residual is
    # asked within 1.5x that offset (measured 1.00x), and the contacts' elastic energy (5e-5 of
    # it) shows they were loaded: an impact law that dissipated would break the balance.
    from _meso_scene import K0, small_matrix_and_layer

    micro, lay = small_matrix_and_layer()
    el = jw.ImpactMohrCoulombParams(k0=K0, mu=0.0, zeta=1.0)
    bond = jw.CZMParams(
        k0=1e18, p_lim=1e11, delta_res=2.5e-7, dD_f_n=0.0, k_e=1.0 / (1.0 / K0 - 1e-18)
    )
    laws = LawSet(bond=bond, debris_matrix=el, debris_debris=el, debris_workpiece=el)
    model = build_meso_model(
        micro, lay, laws=laws, workpiece_mass=1e-5, fatigue=False, pressure=3.4e6, velocity=0.0
    )
    state = initial_state(model)
    state = eqx.tree_at(lambda s: s.workpiece, state, state.workpiece.at[2].set(-5.0))
    k_s = float(bond.series_stiffness)

    @eqx.filter_jit
    def run(model, s):
        def body(s, _):
            s = meso_step(model, s)[0]
            return s, (s.work,) + _stored_and_kinetic(model, s, k_s, K0, K0)

        return jax.lax.scan(body, s, None, length=3000)

    s, (work, kin, stored) = run(model, state)
    e0 = float(_stored_and_kinetic(model, state, k_s, K0, K0)[0])
    assert not bool(s.nlist.overflow)
    resid = np.asarray(work) + e0 - np.asarray(kin) - np.asarray(stored)
    f = float(model.pressure) * model.length
    offset = 0.5 * f**2 / float(model.workpiece_mass) * 3000 * float(model.dt) ** 2
    assert np.asarray(stored).max() > 1e-5 * e0  # contacts were loaded
    assert np.abs(resid).max() < 1.5 * offset


# ---------------------------------------------------------------- the energy budget's booking


def _impact_step(params, hist, gn, gt, trib):
    from jaxwear._meso.engine import energy as en

    one = lambda x: jnp.reshape(x, (1,))  # noqa: E731
    return en._impact_rec(params, hist, one(gn), one(gt), one(trib), jnp.ones(1, bool), False)


def _bond_step(params, hist, gn, gt, trib):
    from jaxwear._meso.contact.czm import czm_fatigue
    from jaxwear._meso.engine import energy as en

    pn, pt, new = czm_fatigue(params, hist, gn, gt, fatigue=False)
    e_n, e_t = en.czm_elastic_energy(params, hist.damage, pn, pt, gn, gt, trib)
    one = lambda x: jnp.reshape(x, (1,))  # noqa: E731
    rec = en._rec(one(pn), one(pt), one(gn), one(gt), one(e_n), one(e_t), one(trib),
                  jnp.ones(1, bool))
    return rec, new


@eqx.filter_jit
def _run_path(law_step, params, hist0, gaps_n, gaps_t, trib):
    """Drive one contact along a path of gaps and book each evaluation against the previous
    one as :mod:`energy` books a step's. **Returns:** (normal dissipation, tangential
    dissipation, final elastic energy, trapezoidal work), J/m."""
    from jaxwear._meso.engine import energy as en

    def body(c, g):
        hist, prev, dn, dt_, w = c
        rec, hist = law_step(params, hist, g[0], g[1], trib)
        a, b, _, _, _ = en._transition(prev, rec)
        w = w + 0.5 * trib * jnp.sum((prev.pn + rec.pn) * (rec.gn - prev.gn)
                                     + (prev.pt + rec.pt) * (rec.gt - prev.gt))
        return (hist, rec, dn + a, dt_ + b, w), None

    rec0, hist = law_step(params, hist0, gaps_n[0], gaps_t[0], trib)
    z = jnp.asarray(0.0)
    (_, last, dn, dt_, w), _ = jax.lax.scan(
        body, (hist, rec0, z, z, z), jnp.stack([gaps_n[1:], gaps_t[1:]], -1)
    )
    return dn, dt_, jnp.sum(last.en + last.et), w


def _path(*a):
    return tuple(float(x) for x in _run_path(*a))


def test_budget_books_the_impact_laws_closed_forms():
    from jaxwear._meso.contact.mohr_coulomb import impact_mohr_coulomb_initial_state

    k0, trib, g = 1e15, 1e-7, 2e-9
    h0 = impact_mohr_coulomb_initial_state((1,))
    # load to an overlap g and unload at zeta: the cycle dissipates (1 - zeta) k0 g^2 / 2 of
    # the stored energy (C.10-C.11). 2000 gap increments: the trapezoidal rule's error sits at
    # the turning point, one increment's share (5e-4 relative at 2g/2000 per increment)
    for zeta in (0.1, 1.0):
        path = jnp.concatenate([jnp.linspace(0.0, -g, 1001), jnp.linspace(-g, 0.0, 1001)[1:]])
        params = jw.ImpactMohrCoulombParams(k0=k0, mu=0.3, zeta=zeta)
        dn, dt_, e, w = _path(_impact_step, params, h0, path, jnp.zeros_like(path), trib)
        want = (1 - zeta) * 0.5 * k0 * g**2 * trib
        assert abs(dn - want) <= 1e-3 * 0.5 * k0 * g**2 * trib
        assert e == 0.0 and dt_ == 0.0
        # the law's work over the cycle (trapezoidal) is its dissipation: nothing is left stored
        assert abs(w - dn) <= 1e-12 * 0.5 * k0 * g**2 * trib
    # pressed at p = k0 g and slid by S: Coulomb's mu p (S - mu p / k0) is friction, the
    # elastic tangential part (mu p)^2 / (2 k0) is stored; 2000 increments, exact on a branch
    params = jw.ImpactMohrCoulombParams(k0=k0, mu=0.3, zeta=1.0)
    S = 20 * g
    gn = jnp.concatenate([jnp.linspace(0.0, -g, 101), jnp.full(1900, -g)])
    gt = jnp.concatenate([jnp.zeros(101), jnp.linspace(0.0, S, 1901)[1:]])  # 2001 as above
    dn, dt_, e, w = _path(_impact_step, params, h0, gn, gt, trib)
    p = k0 * g
    np.testing.assert_allclose(dt_, 0.3 * p * (S - 0.3 * p / k0) * trib, rtol=1e-3)
    np.testing.assert_allclose(e, (0.5 * p * g + 0.5 * (0.3 * p) ** 2 / k0) * trib, rtol=1e-3)
    assert abs(dn) <= 1e-12 * e


def test_budget_books_the_bond_fracture_energy():
    # a bond node pair pulled apart on a stable softening (k_e > s: the interface's slope
    # s = 6.7e17 Pa/m under k_e = 2e18) dissipates the interface's G_c = p_lim delta_res / 2
    # (0.8 J/m^2, Tab. C-5; docs/contact_laws.md), and stores nothing once broken; and a
    # snap-back (the scene's spring k_e = 8.36e14 << s) releases the pair's elastic energy at
    # the peak, p_lim^2 / (2 k_s). 6000 increments to 1.5 delta_res: the booking's error is
    # the trapezoidal rule's at the law's kinks (1e-3 asked)
    from jaxwear._meso.contact.czm import czm_initial_state

    trib = 1e-7
    for k_e, d_end, want in (
        (2e18, 3e-9, 0.5 * 800e6 * 2e-9),
        (K_E, 1.5e-6, None),
    ):
        bond = jw.CZMParams(k0=K0, p_lim=800e6, delta_res=2e-9, dD_f_n=0.0, k_e=k_e)
        k_s = float(bond.series_stiffness)
        want = 0.5 * 800e6**2 / k_s if want is None else want
        path = jnp.linspace(0.0, d_end, 6001)
        dn, dt_, e, w = _path(_bond_step, bond, czm_initial_state(), path,
                              jnp.zeros_like(path), trib)
        np.testing.assert_allclose(dn, want * trib, rtol=1e-3)
        assert e == 0.0 and dt_ == 0.0


@pytest.mark.slow  # one compilation of step and budget: 11-16 min at load 35-45 (2 cores)
def test_small_scene_energy_balance_with_dissipation():
    # the shared small scene with everything on: bonds of p_lim 50 MPa that fatigue (p_f 1 MPa,
    # dD_f 10 MPa^-1) with their dashpot (ratio 0.1), debris-matrix Mohr-Coulomb (mu 0.3,
    # zeta 1), debris-debris and debris-workpiece impact laws (mu 0.3, zeta 0.1), the
    # workpiece sliding at 50 m/s under 3.4 MPa; the debris thrown at the matrix (50 m/s down,
    # 10 m/s rms) and the workpiece after them. Over 600 steps the step's load work equals the
    # changes of kinetic and elastic energy plus every mechanism's dissipation (energy.py)
    # up to a residual that must be the explicit scheme's:
    # - first order: it halves with the step over the same time (0.4..0.6 asked; measured
    #   0.500 with dD_f = 1 MPa^-1);
    # - it is the scheme's two known O(dt) terms (the integrator's m |dv|^2 / 2, the laws'
    #   trapezoidal-minus-left-point share) up to a closure below 5 % of it (measured 2 %: the
    #   contacts' tangential gap advances with the velocity before the step, the bodies with
    #   the one after it);
    # - every mechanism booked but the bonds' exceeds twice the closure, so leaving one out,
    #   or a force the step applied and the budget did not book, breaks it;
    # - the zeta = 1 law (debris-matrix) dissipates less than 1 % of the zeta = 0.1 law's
    #   impact damping (only the trapezoidal rule's error at its kinks).
    # The re-evaluated laws return the step's histories exactly (the budget books what the
    # step did).
    from _meso_scene import K0 as K_SCENE
    from _meso_scene import small_laws, small_matrix_and_layer

    from jaxwear._meso.engine import energy as en

    micro, lay = small_matrix_and_layer()
    bond = jw.CZMParams(k0=K_SCENE, p_lim=50e6, delta_res=2.5 * 50e6 / K_SCENE, p_f=1e6,
                        dD_f_n=1e-5)
    laws = eqx.tree_at(lambda law: law.bond, small_laws(), bond)
    model = build_meso_model(micro, lay, laws=laws, bond_damping_ratio=0.1, workpiece_mass=1e-7)
    en.check_energy_model(model)
    rng = np.random.default_rng(0)
    v = np.zeros((model.n_bodies, 2))
    v[model.n_matrix:] = rng.normal(0.0, 10.0, (model.n_debris, 2)) + [0.0, -50.0]
    n = 600

    def run(model, k):
        s = initial_state(model, velocity=v)
        s = eqx.tree_at(lambda s: s.workpiece, s, s.workpiece.at[2].set(-50.0))
        s, c = en.energy_start(model, s)
        worst, closure = 0.0, []
        for _ in range(k):  # the same compiled n steps, k times
            s, c, (_, cl), mis = en.energy_rollout(model, s, c, n)
            worst = max(worst, float(mis))
            closure.append(np.asarray(cl))
        return c.budget.as_dict(), np.abs(np.concatenate(closure)).max(), worst, s

    b1, cl1, mis1, s1 = run(model, 1)
    b2, cl2, mis2, _ = run(eqx.tree_at(lambda m: m.dt, model, model.dt / 2), 2)
    assert not bool(s1.nlist.overflow)
    # the diagnostic re-evaluates the laws in a program of its own: its histories equal the
    # step's to rounding (damage <= 1 to a few ulps; gaps and slips of <= 1e-7 m far below), where
    # a law evaluated otherwise differs by a step's increment (~1e-5 in damage, ~1e-10 m)
    assert max(mis1, mis2) <= 1e-15
    assert 0.4 <= b2["residual"] / b1["residual"] <= 0.6
    for b, cl in ((b1, cl1), (b2, cl2)):
        assert cl < 0.05 * abs(b["residual"])
        mech = {k: b[k] for k in ("dashpot", "normal_debris", "tangential_matrix",
                                  "tangential_debris", "tangential_wall")}
        assert min(mech.values()) > 2 * cl, (mech, cl)
        # the bonds' damage (max D ~ 0.1) is booked but below the closure here (6.0e-10
        # against 6.3e-10 J/m): its booking is tested against G_c above, not by this balance
        assert b["bond"] > 0
        assert abs(b["normal_matrix"]) < 0.01 * b["normal_debris"]

"""CZM-fatigue law: Annex III case by case, C.14, C.17, C.18, monotone damage, vmap = loop."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw
from jaxwear._meso.contact.base import drive_contact
from jaxwear._meso.contact.czm import (
    CZMParams,
    czm_fatigue,
    czm_fatigue_contacts,
    czm_initial_state,
)

K0 = 1e18  # Pa/m, Tab. C-5 (1e6 MPa/um)
P_LIM = 800e6  # Pa
D_RES = 2e-9  # m
D_LIM = P_LIM / K0  # 8e-10 m = 0.0008 um (DESIGN.md section 4)


# --------------------------------------------------------------------------------------------
# Independent reference: Annex III pseudo-code written literally with Python if/else on floats.
# Decisions documented in docs/contact_laws.md and reproduced here: the previous normal pressure
# is its tensile part; equality with a limit counts as elastic (A1); D is bounded by 1; the
# tractions of a monotonic step are capped by the current strength; the tangential fatigue
# threshold is p_f; broken bonds (B) are a penalty contact with cut-off p_res, shear cap NT p_res.
# --------------------------------------------------------------------------------------------
def annex3(prm, state, gn, gt):
    k0, plim, dres, pres, pf, dDn, dDt, nt = prm
    D, pn_prev, pt_prev, slip = state
    dlim = plim / k0
    dtlim, dtres = nt * dlim, nt * dres

    def strengths(D):
        pn_max = plim * (1 - D) + pres * D
        gmax = dlim * (1 - D) + dres * D
        return pn_max / gmax, pn_max, nt * pn_max

    def tractions(D):
        k, pn_max, pt_max = strengths(D)
        pn = min(k * gn, pn_max) if gn > 0 else k0 * gn
        pt = max(-pt_max, min(k * gt, pt_max))
        return pn, pt

    if D < 1:  # CASE A
        gn_max = dlim * (1 - D) + dres * D
        gt_max = nt * gn_max
        if gn <= gn_max and abs(gt) <= gt_max:  # A1
            _, pn_max, pt_max = strengths(D)
            pn, pt = tractions(D)
            if pn > pf and pn > pn_prev:
                D = D + (pn - pf) / (pn_max - pf) * dDn * (pn - pn_prev)
            if abs(pt) > pf and abs(pt) > pt_prev:
                D = D + (abs(pt) - pf) / (pt_max - pf) * dDt * (abs(pt) - pt_prev)
            D = min(D, 1.0)
        else:
            if gn > gn_max and abs(gt) <= gt_max:  # A2
                case = "A2"
            elif gn <= gn_max and abs(gt) > gt_max:  # A3
                case = "A3"
            else:  # A4: the more damaging direction
                case = "A2" if gn / gn_max > abs(gt) / gt_max else "A3"
            if case == "A2":
                D_new = (gn - dlim) / (dres - dlim)
            else:
                D_new = (abs(gt) - dtlim) / (dtres - dtlim)
            D = min(max(D_new, D), 1.0)
            pn, pt = tractions(D)
    else:  # CASE B
        pn = min(k0 * gn, pres) if gn > 0 else k0 * gn
        cap = nt * pres
        pt = max(-cap, min(k0 * (gt - slip), cap))
        slip = gt - pt / k0
    return pn, pt, (D, max(pn, 0.0), abs(pt), slip)


def _prm_tuple(p):
    return tuple(
        float(x)
        for x in (p.k0, p.p_lim, p.delta_res, p.p_res, p.p_f, p.dD_f_n, p.dD_f_t, p.nt_ratio)
    )


def _ramp(a, b, n):
    return np.linspace(a, b, n + 1)[1:]


def _drive(p, gn, gt=None):
    gn = jnp.asarray(gn)
    gt = jnp.zeros_like(gn) if gt is None else jnp.asarray(gt)
    return drive_contact(czm_fatigue, p, czm_initial_state(), gn, gt)


def test_tab_c5_units():
    p = CZMParams()
    # DESIGN.md section 4: delta_lim = 0.0008 um for p_lim = 800 MPa and k0 = 1e18 Pa/m
    assert float(p.delta_lim) == pytest.approx(8e-10, rel=1e-15)
    assert float(p.fracture_energy_n) == pytest.approx(0.5 * 800e6 * 2e-9, rel=1e-15)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(p_lim=-1.0), "p_lim"),
        (dict(k0=0.0), "k0"),
        (dict(delta_res=5e-10), "delta_res"),  # below delta_lim = 8e-10 m
        (dict(p_res=-1.0), "p_res"),
        (dict(dD_f_n=-1e-9), "dD_f_n"),
        (dict(nt_ratio=0.0), "nt_ratio"),
        (dict(p_f=float("nan")), "p_f"),
    ],
)
def test_bad_parameters_are_refused(kwargs, name):
    with pytest.raises(ValueError, match=name):
        CZMParams(**kwargs)


@pytest.mark.parametrize("p_res", [0.0, 200e6])
def test_monotonic_opening_normal(p_res):
    p = CZMParams(p_res=p_res, dD_f_n=0.0)
    # grid through 0, delta_lim and delta_res: the trapezoid rule is exact on the linear pieces
    g = np.concatenate([_ramp(0, D_LIM, 400), _ramp(D_LIM, D_RES, 600), _ramp(D_RES, 3e-9, 50)])
    pn, pt, st = _drive(p, g)
    pn, D = np.asarray(pn), np.asarray(st.damage)
    _i_lim, i_res = 399, 999
    assert pn.max() == pytest.approx(P_LIM, rel=1e-14)
    assert g[np.argmax(pn)] == pytest.approx(D_LIM, rel=1e-14)
    assert pn[i_res] == pytest.approx(p_res, abs=1e-6 * P_LIM)  # p_res at delta_res
    np.testing.assert_allclose(pn[i_res:], p_res, atol=1e-6 * P_LIM)  # residual plateau
    # softening line from (delta_lim, p_lim) to (delta_res, p_res); damage C.18
    soft = (g > D_LIM) & (g <= D_RES)
    D_c18 = (g[soft] - D_LIM) / (D_RES - D_LIM)
    np.testing.assert_allclose(D[soft], D_c18, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(pn[soft], P_LIM * (1 - D_c18) + p_res * D_c18, rtol=1e-12)
    gg = np.concatenate([[0.0], g[: i_res + 1]])
    ff = np.concatenate([[0.0], pn[: i_res + 1]])
    area = np.trapezoid(ff, gg)
    g_c = P_LIM * D_RES / 2 + p_res * (D_RES - D_LIM) / 2  # C.14 (+ the residual trapezoid)
    assert area == pytest.approx(g_c, rel=1e-12)
    if p_res == 0.0:
        assert area == pytest.approx(float(p.fracture_energy_n), rel=1e-12)
        assert D[-1] == 1.0 and np.all(pn[i_res:] == 0.0)
    np.testing.assert_array_equal(np.asarray(pt), 0.0)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_monotonic_opening_tangential(sign):
    nt = 0.5
    p = CZMParams(dD_f_n=0.0, nt_ratio=nt)
    g = np.concatenate([_ramp(0, nt * D_LIM, 400), _ramp(nt * D_LIM, nt * D_RES, 600)])
    pn, pt, st = _drive(p, np.zeros_like(g), sign * g)
    pt = sign * np.asarray(pt)
    assert pt.max() == pytest.approx(nt * P_LIM, rel=1e-14)
    assert g[np.argmax(pt)] == pytest.approx(nt * D_LIM, rel=1e-14)
    assert abs(pt[-1]) < 1e-6 * P_LIM and float(st.damage[-1]) == 1.0
    area = np.trapezoid(np.concatenate([[0.0], pt]), np.concatenate([[0.0], g]))
    assert area == pytest.approx(float(p.fracture_energy_t), rel=1e-12)  # NT^2 p_lim d_res / 2
    np.testing.assert_array_equal(np.asarray(pn), 0.0)


def test_unload_reload_follow_damaged_stiffness():
    p = CZMParams(dD_f_n=0.0)
    g1 = 1.3e-9
    D1 = (g1 - D_LIM) / (D_RES - D_LIM)  # C.18
    k1 = P_LIM * (1 - D1) / (D_LIM * (1 - D1) + D_RES * D1)
    up = _ramp(0, g1, 100)
    down = _ramp(g1, -0.5e-9, 90)  # through zero into compression
    back = _ramp(-0.5e-9, g1, 90)
    beyond = _ramp(g1, 1.8e-9, 50)
    g = np.concatenate([up, down, back, beyond])
    pn, _, st = _drive(p, g)
    pn, D = np.asarray(pn), np.asarray(st.damage)
    sl = slice(100, 280)  # unload + reload
    gs = g[sl]
    expect = np.where(gs > 0, k1 * gs, K0 * gs)  # damaged secant stiffness; compression by k0
    np.testing.assert_allclose(pn[sl], expect, rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(D[sl], D1, rtol=1e-14)
    Db = (beyond - D_LIM) / (D_RES - D_LIM)
    np.testing.assert_allclose(pn[280:], P_LIM * (1 - Db), rtol=1e-12)  # softening resumes


def _c17_recurrence(p_lim, p_f, dD_f, gaps, k0=K0, d_res=D_RES):
    """Eq. C.17 on a gap-controlled history below the current limit (independent loop)."""
    d_lim = p_lim / k0
    D, p_prev, out = 0.0, 0.0, []
    for g in gaps:
        p_max = p_lim * (1 - D)
        p = p_max / (d_lim * (1 - D) + d_res * D) * g
        if p > p_f and p > p_prev:
            D = D + (p - p_f) / (p_max - p_f) * dD_f * (p - p_prev)
        p_prev = max(p, 0.0)
        out.append(D)
    return np.array(out)


def test_single_fatigue_increment_by_hand():
    p = CZMParams()  # p_f = 10 MPa, dD_f = 1e-9 1/Pa (0.001 1/MPa)
    _, _, st = czm_fatigue(p, czm_initial_state(), 0.5 * D_LIM, 0.0)
    # p = 400 MPa from 0: dD = (400 - 10)/(800 - 10) * 1e-9 * 400e6
    assert float(st.damage) == pytest.approx(390 / 790 * 0.4, rel=1e-14)


def test_cyclic_fatigue_follows_c17_and_not_below_p_f():
    p_f, dD_f = 10e6, 2e-10
    p = CZMParams(p_f=p_f, dD_f_n=dD_f)
    amp = 0.6 * D_LIM  # 480 MPa at D = 0, below p_lim
    cycle = np.concatenate([_ramp(0, amp, 40), _ramp(amp, 0, 40)])
    g = np.tile(cycle, 25)
    _, _, st = _drive(p, g)
    D = np.asarray(st.damage)
    D_ref = _c17_recurrence(P_LIM, p_f, dD_f, g)
    np.testing.assert_allclose(D, D_ref, rtol=1e-13, atol=1e-16)
    assert 0.05 < D[-1] < 1.0  # damage has grown, the bond still holds
    unload = np.tile(np.r_[np.zeros(40, bool), np.ones(40, bool)], 25)
    np.testing.assert_array_equal(np.diff(D)[unload[1:]], 0.0)  # no damage while unloading
    # below the threshold: cycles to 0.9 p_f never damage
    low = np.tile(np.concatenate([_ramp(0, 0.9 * p_f / K0, 20), _ramp(0.9 * p_f / K0, 0, 20)]), 5)
    _, _, st = _drive(p, low)
    np.testing.assert_array_equal(np.asarray(st.damage), 0.0)


def test_fatigue_increment_of_a_fine_ramp_tends_to_the_integral():
    # a fine ramp 0 -> p_a at fixed D sums C.17 to dD_f (p_a - p_f)^2 / (2 (p_lim - p_f));
    # damage changes k slightly during the ramp, so take dD_f small (1e-13 1/Pa: dD ~ 1e-5) and
    # compare to the first-order right Riemann sum error 1/n.
    p_f, dD_f, p_a, n = 10e6, 1e-13, 400e6, 2000
    p = CZMParams(p_f=p_f, dD_f_n=dD_f)
    _, _, st = _drive(p, _ramp(0, p_a / K0, n))
    expect = dD_f * (p_a - p_f) ** 2 / (2 * (P_LIM - p_f))
    assert float(st.damage[-1]) == pytest.approx(expect, rel=2.0 / n)


def _random_histories(rng, n_contacts, n_steps):
    """Random walks in (gap_n, gap_t) that visit compression, A1, A2, A3, A4 and B."""
    dn = rng.normal(0.0, 0.25e-9, (n_contacts, n_steps))
    dt = rng.normal(0.0, 0.25e-9, (n_contacts, n_steps))
    gn = np.cumsum(dn, axis=1) + 0.2e-9
    gt = np.cumsum(dt, axis=1)
    return gn, gt


CASES = [
    dict(p_res=0.0, nt_ratio=1.0, dD_f_n=1e-9, dD_f_t=1e-9),
    dict(p_res=150e6, nt_ratio=0.7, dD_f_n=2e-9, dD_f_t=5e-10, p_f=50e6),
]


@pytest.mark.parametrize("kw", CASES)
def test_vmap_equals_loop_and_annex3_reference(kw):
    p = CZMParams(**kw)
    rng = np.random.default_rng(0)
    n_c, n_s = 48, 40
    gn, gt = _random_histories(rng, n_c, n_s)
    step_b = jax.jit(czm_fatigue_contacts)
    step_1 = jax.jit(czm_fatigue)
    st_b = czm_initial_state(n_c)
    st_r = [(0.0, 0.0, 0.0, 0.0)] * n_c
    prm = _prm_tuple(p)
    # natural scale of each output (pn, pt, D, pn_prev, pt_prev, slip): the vectorised and the
    # scalar compiled code may round differently (fused multiply-add), so "equal" means equal to
    # 1e-15 of that scale (a few ulp) from the same input state.
    scale = np.array([P_LIM, P_LIM, 1.0, P_LIM, P_LIM, D_RES])
    for s in range(n_s):
        out_b = step_b(p, st_b, jnp.asarray(gn[:, s]), jnp.asarray(gt[:, s]))
        leaves_b = np.array([np.asarray(x) for x in jax.tree_util.tree_leaves(out_b)])
        for c in range(n_c):
            st_c = jax.tree_util.tree_map(lambda x, c=c: x[c], st_b)
            out_1 = step_1(p, st_c, gn[c, s], gt[c, s])
            leaves_1 = np.array([float(x) for x in jax.tree_util.tree_leaves(out_1)])
            np.testing.assert_array_less(np.abs(leaves_b[:, c] - leaves_1), 1e-15 * scale)
            # kernel == literal pseudo-code, each on its own history: float64 rounding of the
            # same operations in another order, amplified by at most a few steps of history
            pnr, ptr, st_r[c] = annex3(prm, st_r[c], gn[c, s], gt[c, s])
            ref = np.array([pnr, ptr, *st_r[c]])
            np.testing.assert_array_less(np.abs(leaves_b[:, c] - ref), 1e-12 * scale)
        st_b = out_b[2]
    D_final = np.array([r[0] for r in st_r])
    assert np.any(D_final >= 1.0) and np.any((D_final > 0) & (D_final < 1))


def test_annex3_cases_are_all_visited():
    """The random histories of the reference test do exercise A1, A2, A3, A4 and B."""
    p = CZMParams(**CASES[1])
    k0, plim, dres, pres, pf, dDn, dDt, nt = _prm_tuple(p)
    dlim = plim / k0
    gn, gt = _random_histories(np.random.default_rng(0), 48, 40)
    st = [(0.0, 0.0, 0.0, 0.0)] * 48
    counts = dict(A1=0, A2=0, A3=0, A4=0, B=0)
    for s in range(40):
        for c in range(48):
            D = st[c][0]
            if D >= 1:
                counts["B"] += 1
            else:
                gmax = dlim * (1 - D) + dres * D
                en, et = gn[c, s] > gmax, abs(gt[c, s]) > nt * gmax
                counts["A4" if en and et else "A2" if en else "A3" if et else "A1"] += 1
            st[c] = annex3(_prm_tuple(p), st[c], gn[c, s], gt[c, s])[2]
    assert all(v > 0 for v in counts.values()), counts


def test_damage_monotone_and_bounded():
    p = CZMParams(p_res=50e6, dD_f_n=1e-9, dD_f_t=1e-9, nt_ratio=0.8)
    gn, gt = (0.4 * h for h in _random_histories(np.random.default_rng(7), 2000, 120))
    law = jax.vmap(lambda a, b: drive_contact(czm_fatigue, p, czm_initial_state(), a, b))
    _, _, st = jax.jit(law)(jnp.asarray(gn), jnp.asarray(gt))
    D = np.asarray(st.damage)
    assert np.all(np.diff(D, axis=1) >= 0.0)
    assert D.min() >= 0.0 and D.max() <= 1.0
    # the histories do visit intact, partly damaged and broken states
    assert np.mean((D > 0) & (D < 1)) > 0.1 and np.mean(D == 1) > 0.05


def test_per_contact_parameters_and_state_size():
    n = 5
    p = CZMParams(p_lim=jnp.linspace(400e6, 800e6, n), dD_f_n=0.0)
    g = jnp.full((n,), 0.45e-9)
    pn, _, st = czm_fatigue_contacts(p, czm_initial_state(n), g, jnp.zeros(n))
    expect = np.minimum(K0 * 0.45e-9, np.linspace(400e6, 800e6, n))  # elastic or softening
    ok = K0 * 0.45e-9 <= np.linspace(400e6, 800e6, n)
    np.testing.assert_allclose(np.asarray(pn)[ok], expect[ok], rtol=1e-14)
    assert sum(x.nbytes for x in jax.tree_util.tree_leaves(st)) == 32 * n  # 32 bytes a contact
    assert math.isclose(float(jnp.sum(st.damage[ok])), 0.0)


def test_two_sided_detection_carries_half_each():
    # DESIGN.md section 4: an interface detected from both sides carries half the strength on
    # each; the two half-contacts together must give back the one-sided bond exactly.
    p = CZMParams(p_res=150e6, dD_f_n=2e-9, dD_f_t=5e-10, nt_ratio=0.7, p_f=50e6)
    half = p.per_side(2)
    gn, gt = _random_histories(np.random.default_rng(11), 1, 60)
    a = drive_contact(czm_fatigue, p, czm_initial_state(), gn[0], gt[0])
    b = drive_contact(czm_fatigue, half, czm_initial_state(), gn[0], gt[0])
    # halving every pressure and doubling the rates is exact in binary floating point
    np.testing.assert_allclose(np.asarray(a[0]), 2 * np.asarray(b[0]), rtol=1e-14, atol=1e-6)
    np.testing.assert_allclose(np.asarray(a[1]), 2 * np.asarray(b[1]), rtol=1e-14, atol=1e-6)
    np.testing.assert_allclose(
        np.asarray(a[2].damage), np.asarray(b[2].damage), rtol=1e-14, atol=1e-15
    )
    assert float(half.fracture_energy_n) == pytest.approx(0.5 * float(p.fracture_energy_n))
    with pytest.raises(ValueError, match="sides"):
        p.per_side(0)


def test_params_build_under_jit_with_constant_strengths():
    # Only p_f is traced; the delta_res > delta_lim check must run on the constants alone.
    out = jax.jit(lambda pf: jw.CZMParams(p_f=pf).p_f)(1e7)
    assert float(out) == 1e7


def test_drive_contact_compiles_once_per_law_and_length():
    traced = []

    def law(*args):
        traced.append(1)  # runs only while the scan body is traced, i.e. on compilation
        return jw.czm_fatigue(*args)

    gaps = jnp.linspace(0.0, 2e-9, 50)
    for p_lim in (8e8, 7e8, 9e8):  # new values, same shapes: no new trace
        pn, _, _ = jw.drive_contact(
            law,
            jw.CZMParams(p_lim=p_lim, dD_f_n=0.0),
            jw.czm_initial_state(),
            gaps,
            jnp.zeros_like(gaps),
        )
        assert float(jnp.max(pn)) == pytest.approx(p_lim, rel=0.02)
    assert len(traced) == 1

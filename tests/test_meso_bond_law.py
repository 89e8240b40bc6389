"""The bond law with the matrix's compliance: the Tab. C-5 interface in series with the grains'
elastic spring, condensed per node pair (closed forms per branch, G_c, snap-back, the engine)."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw
from jaxwear._meso.contact.base import drive_contact
from jaxwear._meso.contact.czm import (
    CZMParams,
    CZMState,
    czm_fatigue,
    czm_initial_state,
    czm_interface_opening,
)
from jaxwear._meso.engine.elastic import compression_test

K0 = 1e18  # Pa/m, Tab. C-5
P_LIM = 800e6  # Pa
D_RES = 2e-9  # m
D_LIM = P_LIM / K0  # 8e-10 m
G_C = 0.5 * P_LIM * D_RES  # 0.8 J/m^2 (C.14)
# the grains' spring of the scene default: the pair stiffness k_s = E_m/100 / (1.06 d_m) with
# E_m/100 = 2.11e9 Pa, d_m = 2.3 um, less the interface's own compliance 1 / k0
K_S = 2.11e9 / (1.06 * 2.3e-6)
K_E = 1.0 / (1.0 / K_S - 1.0 / K0)


def _one(p, gn, gt=0.0, state=None):
    state = czm_initial_state() if state is None else state
    pn, pt, st = czm_fatigue(p, state, gn, gt)
    return float(pn), float(pt), st


def test_series_stiffness_and_refusals():
    p = CZMParams(k_e=K_E)
    np.testing.assert_allclose(float(p.series_stiffness), K_S, rtol=1e-12)
    np.testing.assert_allclose(float(p.k_e), K_E, rtol=1e-12)
    assert float(CZMParams().series_stiffness) == K0  # k_e = inf: the interface alone, exactly
    np.testing.assert_allclose(float(p.fracture_energy_n), 0.8, rtol=1e-12)  # Tab. C-5
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="k_e"):
            CZMParams(k_e=bad)


def test_intact_and_compressed_branches_are_the_series_springs():
    # below the peak and in compression the pair is two linear springs in series:
    # p = g / (1/k_e + 1/k0), the interface opening p / k0 (hand solution)
    p = CZMParams(k_e=K_E, dD_f_n=0.0)
    g_peak = P_LIM * (1.0 / K_E + 1.0 / K0)
    for g in (0.5 * g_peak, 0.999 * g_peak, -1e-7):
        pn, pt, st = _one(p, g)
        ref = g / (1.0 / K_E + 1.0 / K0)
        np.testing.assert_allclose(pn, ref, rtol=1e-13)
        assert float(st.damage) == 0.0 and pt == 0.0
        dn, _ = czm_interface_opening(p, g, 0.0, pn, 0.0)
        # delta = g - p / k_e: a 1e-3 difference of ~1 um numbers, 13 digits left
        np.testing.assert_allclose(float(dn), ref / K0, rtol=1e-9)


def test_stiff_interface_in_a_soft_spring_snaps_back_at_the_peak():
    # s = (p_lim - p_res)/(delta_res - delta_lim) = 5.8e17 Pa/m > k_e = 8.65e14 Pa/m: the
    # softening branch has no stable equilibrium, so the bond breaks in the step in which the
    # pair's gap passes g_peak = p_lim (1/k_e + 1/k0); then the residual cohesion p_res holds
    p_res = 100e6
    p = CZMParams(k_e=K_E, p_res=p_res, dD_f_n=0.0)
    assert float(p.softening_slope) * float(p.compliance) > 1.0
    g_peak = P_LIM * (1.0 / K_E + 1.0 / K0)
    pn, _, st = _one(p, g_peak * (1 - 1e-9))
    assert float(st.damage) == 0.0
    np.testing.assert_allclose(pn, P_LIM, rtol=1e-8)
    pn, _, st = _one(p, g_peak * (1 + 1e-9))
    assert float(st.damage) == 1.0
    np.testing.assert_allclose(pn, p_res, rtol=1e-14)  # fully damaged: the residual cohesion


def _stable_softening_reference(k_e, g, nt=1.0, p_res=0.0):
    """Hand solution of k_e (g - y) = nt T(y / nt), T the softening line (normal: nt = 1)."""
    s = (P_LIM - p_res) / (D_RES - D_LIM)
    y = (k_e * abs(g) - nt * P_LIM - nt * s * D_LIM) / (k_e - s)
    D = (y / nt - D_LIM) / (D_RES - D_LIM)
    return math.copysign(k_e * (abs(g) - y), g), D


@pytest.mark.parametrize("mode", ["normal", "tangential"])
def test_stable_softening_branch_by_hand(mode):
    # k_e = 1e19 > s = 6.7e17: a stable softening equilibrium; the interface's governing opening
    # (normal, or tangential through NT) is picked mid-branch and the pair's gap built around it
    k_e, nt = 1e19, 0.8
    p = CZMParams(k_e=k_e, nt_ratio=nt, dD_f_n=0.0)
    s = P_LIM / (D_RES - D_LIM)
    x = 1.4e-9  # interface opening (governing measure), between delta_lim and delta_res
    g = x + (P_LIM - s * (x - D_LIM)) / k_e
    if mode == "normal":
        pn, pt, st = _one(p, g)
        ref, D = _stable_softening_reference(k_e, g)
        np.testing.assert_allclose(pn, ref, rtol=1e-10)
    else:
        gt = -nt * g  # the tangential measure |g_t| / NT equals the normal case's g
        pn, pt, st = _one(p, 0.0, gt)
        ref, D = _stable_softening_reference(k_e, gt, nt=nt)
        np.testing.assert_allclose(pt, ref, rtol=1e-10)
        assert pt < 0  # the sign of the tangential gap
    np.testing.assert_allclose(float(st.damage), D, rtol=1e-10)
    np.testing.assert_allclose(float(st.damage), (x - D_LIM) / (D_RES - D_LIM), rtol=1e-9)


def test_fatigue_increment_with_the_spring():
    # two elastic steps; C.17 increments from the tractions of the start-of-step damage: the first
    # with the intact pair (k_s), the second with the secant k(D1) = p_max(D1) / g_max(D1) of the
    # interface in series with k_e (hand solution)
    p_f, dD_f = 10e6, 1e-10
    p = CZMParams(k_e=K_E, p_f=p_f, dD_f_n=dD_f)
    g1, g2 = 0.3e-6, 0.6e-6
    _, _, st = _one(p, g1)
    _, _, st = _one(p, g2, state=st)
    p1 = K_S * g1
    D1 = dD_f * (p1 - p_f) / (P_LIM - p_f) * p1
    p_max1 = P_LIM * (1 - D1)
    k1 = p_max1 / (D_LIM * (1 - D1) + D_RES * D1)
    p2 = g2 / (1.0 / K_E + 1.0 / k1)
    D2 = D1 + dD_f * (p2 - p_f) / (p_max1 - p_f) * (p2 - p1)
    assert 0.005 < D1 < D2 < 0.1  # both increments matter
    np.testing.assert_allclose(float(st.damage), D2, rtol=1e-12)
    np.testing.assert_allclose(float(st.p_n_prev), p2, rtol=1e-12)


def test_broken_bond_residual_cohesion_and_slip_in_series():
    # D = 1: penalty k0 in series with k_e (k_s), tensile cut-off p_res, shear cap NT p_res;
    # the slip is the total tangential gap less both springs' stretch p_t / k_s
    p_res, nt = 100e6, 0.5
    p = CZMParams(k_e=K_E, p_res=p_res, nt_ratio=nt, dD_f_n=0.0)
    broken = CZMState(*(jnp.asarray(v, jnp.float64) for v in (1.0, 0.0, 0.0, 0.0)))
    pn, pt, st = _one(p, 1e-6, 1e-6, broken)
    np.testing.assert_allclose(pn, p_res, rtol=1e-14)
    np.testing.assert_allclose(pt, nt * p_res, rtol=1e-14)
    np.testing.assert_allclose(float(st.slip_t), 1e-6 - nt * p_res / K_S, rtol=1e-12)
    pn, pt, st2 = _one(p, 1e-8, 0.9e-6, st)  # small opening, back-slide below the cap
    np.testing.assert_allclose(pn, K_S * 1e-8, rtol=1e-12)
    np.testing.assert_allclose(pt, K_S * (0.9e-6 - float(st.slip_t)), rtol=1e-9)
    pn, _, _ = _one(p, -1e-7, 0.0, broken)
    np.testing.assert_allclose(pn, -K_S * 1e-7, rtol=1e-13)


def test_series_kernel_gradients_are_finite_and_right():
    # d p / d g is the series stiffness on the intact branch, 0 once broken (p_res = 0); the
    # gradient in k_e at the snap and at k_e = inf (compliance 0) stays finite
    p = CZMParams(k_e=K_E, dD_f_n=0.0)
    g_peak = P_LIM * (1.0 / K_E + 1.0 / K0)
    dp = jax.grad(lambda g: czm_fatigue(p, czm_initial_state(), g, 0.3 * g)[0])
    np.testing.assert_allclose(float(dp(0.5 * g_peak)), K_S, rtol=1e-12)
    assert float(dp(1.5 * g_peak)) == 0.0
    dk = jax.grad(
        lambda c, g: czm_fatigue(
            eqx.tree_at(lambda q: q.compliance, p, c), czm_initial_state(), g, 0.0
        )[0]
    )
    for c, g in ((1.0 / K_E, 0.5 * g_peak), (1.0 / K_E, 1.5 * g_peak), (0.0, 0.5 * D_LIM)):
        v = float(dk(jnp.asarray(c), g))
        assert np.isfinite(v)
    # dp/dc_e = -k0^2 g / (1 + k0 c)^2 on the intact branch (hand derivative)
    c = 1.0 / K_E
    np.testing.assert_allclose(
        float(dk(jnp.asarray(c), 0.5 * g_peak)), -(K0**2) * 0.5 * g_peak / (1 + K0 * c) ** 2,
        rtol=1e-9,
    )


def _pull(p, g_end, n):
    g = jnp.linspace(0.0, g_end, n + 1)
    pn, _, st = drive_contact(czm_fatigue, p, czm_initial_state(), g, jnp.zeros_like(g))
    return np.asarray(g), np.asarray(pn), np.asarray(st.damage)


def test_pulled_pair_dissipates_g_c_on_a_stable_branch():
    # k_e = 1e19 > s: the pair follows the law's whole triangle; pulled to full separation it
    # takes the work G_c = p_lim delta_res / 2 = 0.8 J/m^2 (C.14), and the interface's traction
    # integrated over the interface's own opening delta = g - p / k_e is G_c too. Trapezoids of a
    # piecewise linear curve: exact but for the two kink cells, each < p_lim dg / 2 (dg =
    # 3.3e-9/4000 m: 3e-4 J/m^2 each, 1e-3 relative for both)
    p = CZMParams(k_e=1e19, dD_f_n=0.0)
    g, pn, D = _pull(p, D_RES * (1 + 1e19 ** -1 * P_LIM / D_RES) + 1e-9, 4000)
    assert D[-1] == 1.0 and pn[-1] == 0.0
    np.testing.assert_allclose(np.trapezoid(pn, g), G_C, rtol=1e-3)
    dn = g - pn / 1e19
    np.testing.assert_allclose(np.trapezoid(pn, dn), G_C, rtol=1e-3)
    np.testing.assert_allclose(pn.max(), P_LIM, rtol=1e-3)


def test_pulled_pair_with_the_matrix_spring_breaks_at_its_peak():
    # the scene's spring k_e (E_m/100): the pair loads along k_s up to p_lim at
    # g_peak = p_lim (1/k_e + 1/k0) = 0.925 um, then snaps (D 0 -> 1 in one step): the work of
    # the pulling is p_lim^2 / (2 k_s) = 370 J/m^2, the interface's G_c = 0.8 J/m^2 of it, the
    # rest the grains' elastic energy released at the snap. Rectangle cells of dg = 1.2 g_peak /
    # 3000: the peak and the break are found to one cell, the work to 1 / 2500 relative
    p = CZMParams(k_e=K_E, dD_f_n=0.0)
    g_peak = P_LIM * (1.0 / K_E + 1.0 / K0)
    g, pn, D = _pull(p, 1.2 * g_peak, 3000)
    dg = g[1] - g[0]
    i = int(np.argmax(D >= 1.0))
    assert abs(g[i] - g_peak) <= dg and np.all(D[:i] == 0.0) and np.all(pn[i:] == 0.0)
    np.testing.assert_allclose(pn.max(), P_LIM, rtol=2 * dg / g_peak)
    np.testing.assert_allclose(np.trapezoid(pn, g), P_LIM**2 / (2 * K_S), rtol=2 * dg / g_peak)
    # the interface's opening at the peak is delta_lim (its 0.8 J/m^2 triangle starts there)
    dn = g[i - 1] - pn[i - 1] / K_E
    np.testing.assert_allclose(dn, D_LIM, rtol=2 * dg / g_peak)


@pytest.mark.slow  # 30 s: the default scene's strip and the stiffness of its ~180 dof
def test_scene_strip_modulus_is_e_m_over_100():
    # the scene's default strip (40 x 8 um, d_m 2.3 um) with Tab. C-5's interface and the
    # spring that the scene derives from E_m/100 = 2.11e9 Pa: E_eff within 5 % (the constant
    # c = 1.06 spreads 1.01-1.11 over strips); nu ~ 0 since k_t = k_n for both springs
    micro = jw.generate_microstructure(
        1, length=40e-6, thickness=8e-6, ks_tolerance=0.1, node_spacing=0.25e-6
    )
    dm = float(np.mean(np.asarray(micro.diameter)))
    k_s = 2.11e9 / (1.06 * dm)
    r = compression_test(micro, K0, k_e=1.0 / (1.0 / k_s - 1.0 / K0))
    np.testing.assert_allclose(r.youngs_modulus, 2.11e9, rtol=0.05)
    assert abs(r.poisson_ratio) < 0.05

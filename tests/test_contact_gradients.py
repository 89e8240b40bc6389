"""Gradients of the contact laws against central finite differences; smooth relaxation limit."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwear._meso.contact.base import ExactRelaxation, SmoothRelaxation, drive_contact
from jaxwear._meso.contact.czm import CZMParams, czm_fatigue, czm_initial_state
from jaxwear._meso.contact.mohr_coulomb import (
    ImpactMohrCoulombParams,
    MohrCoulombParams,
    impact_mohr_coulomb,
    impact_mohr_coulomb_initial_state,
    mohr_coulomb,
    mohr_coulomb_initial_state,
)

from _fd import central_difference_field

H = 1e-6  # relative FD step: truncation ~H^2 = 1e-12, rounding ~1e-16 / H = 1e-10
RTOL = 1e-6


def _check(f, params, names):
    g = jax.jit(jax.grad(f))(params)
    f = jax.jit(f)  # the FD evaluations reuse one compilation
    for n in names:
        ad, fd = float(getattr(g, n)), float(central_difference_field(f, params, n, H))
        assert ad == pytest.approx(fd, rel=RTOL, abs=1e-12 * abs(fd) + 1e-300), n
        assert ad != 0.0, n  # the check is not vacuous


def test_softening_traction_gradients():
    p = CZMParams(p_res=120e6, dD_f_n=0.0, nt_ratio=0.8)

    def f(q):  # one monotonic step into softening (case A4, tangential more damaging), then unload
        pn, pt, st = drive_contact(
            czm_fatigue,
            q,
            czm_initial_state(),
            jnp.array([1.3e-9, 0.9e-9]),
            jnp.array([1.2e-9, 0.4e-9]),
        )
        return pn[1] + 0.7 * pt[1] + 1e8 * st.damage[1]

    _check(f, p, ["p_lim", "delta_res", "p_res", "k0", "nt_ratio"])


def test_fatigue_damage_gradients():
    p = CZMParams(p_f=40e6, dD_f_n=3e-10, dD_f_t=1e-10, nt_ratio=0.9)
    rng = np.random.default_rng(5)
    gn = jnp.asarray(np.abs(rng.normal(0, 0.3e-9, 60)))  # below delta_lim: fatigue only
    gt = jnp.asarray(rng.normal(0, 0.25e-9, 60))

    def f(q):
        _, _, st = drive_contact(czm_fatigue, q, czm_initial_state(), gn, gt)
        return st.damage[-1]

    assert 0.0 < float(f(p)) < 1.0
    _check(f, p, ["p_f", "dD_f_n", "dD_f_t", "p_lim", "delta_res"])


def test_broken_bond_residual_gradient():
    p = CZMParams(p_res=200e6, dD_f_n=0.0, nt_ratio=0.6)

    def f(q):  # break in tension, then shear the broken bond past its cap
        pn, pt, _ = drive_contact(
            czm_fatigue,
            q,
            czm_initial_state(),
            jnp.array([3e-9, 3e-9, 1e-9]),
            jnp.array([0.0, 1e-9, 2e-9]),
        )
        return pn[2] + pt[2]

    _check(f, p, ["p_res", "nt_ratio"])


@pytest.mark.parametrize("impact", [False, True])
def test_mohr_coulomb_gradients(impact):
    if impact:
        p, law, st = (
            ImpactMohrCoulombParams(gamma=50e6),
            impact_mohr_coulomb,
            impact_mohr_coulomb_initial_state(),
        )
    else:
        p, law, st = MohrCoulombParams(gamma=50e6), mohr_coulomb, mohr_coulomb_initial_state()

    def f(q):  # compress, then slide on the Coulomb cap Gamma + mu |p_n|
        _, pt, _ = drive_contact(law, q, st, jnp.array([-1e-9, -1e-9]), jnp.array([1e-9, 2e-9]))
        return pt[1]

    _check(f, p, ["gamma", "mu"])
    g = jax.grad(f)(p)
    assert float(g.gamma) == pytest.approx(1.0, rel=1e-14)  # d(Gamma + mu |p_n|)/dGamma
    assert float(g.mu) == pytest.approx(1e9, rel=1e-14)  # |p_n|


def test_vmap_of_grad_equals_loop():
    p = CZMParams(p_res=50e6, dD_f_n=5e-10)
    gaps = jnp.linspace(0.2e-9, 1.6e-9, 8)

    def f(q, g):
        pn, _, st = czm_fatigue(q, czm_initial_state(), g, 0.3 * g)
        return pn + 1e8 * st.damage

    batched = jax.jit(jax.vmap(jax.grad(f), in_axes=(None, 0)))(p, gaps)
    grad_1 = jax.jit(jax.grad(f))
    for i, g in enumerate(gaps):
        one = grad_1(p, g)
        for a, b in zip(
            jax.tree_util.tree_leaves(batched), jax.tree_util.tree_leaves(one), strict=False
        ):
            np.testing.assert_allclose(float(a[i]), float(b), rtol=1e-14, atol=1e-300)


def _relaxation_errors(temps):
    """Max error smooth vs exact: traction-separation (/p_lim) and fatigue damage."""
    p_ts = CZMParams(p_res=100e6, dD_f_n=0.0)
    g = jnp.linspace(0, 2.6e-9, 261)[1:]
    p_fat = CZMParams(p_f=50e6, dD_f_n=2e-10)  # cycles to 600 MPa
    cyc = np.concatenate([np.linspace(0, 0.6e-9, 21)[1:], np.linspace(0.6e-9, 0, 21)[1:]])
    gf = jnp.asarray(np.tile(cyc, 10))

    def run(rel):
        pn, _, _ = drive_contact(czm_fatigue, p_ts, czm_initial_state(), g, 0 * g, rel)
        _, _, st = drive_contact(czm_fatigue, p_fat, czm_initial_state(), gf, 0 * gf, rel)
        return pn, st.damage

    pn0, d0 = run(ExactRelaxation())
    out = []
    for t in temps:
        pn, d = jax.jit(run)(SmoothRelaxation(t))
        out.append((float(jnp.max(jnp.abs(pn - pn0))) / 800e6, float(jnp.max(jnp.abs(d - d0)))))
    return np.array(out), float(d0[-1])


def test_smooth_relaxation_converges_to_exact_law():
    temps = [1e-2, 1e-3, 1e-4, 1e-5]
    err, d_end = _relaxation_errors(temps)
    assert d_end > 0.05
    # first order in the temperature: the log-sum-exp max is off by at most T scale log 2 and
    # the sigmoid blends by O(T) where a switch is near; each decade divides the error by ~10
    # (an error of exactly 0, the smooth law equal to the exact one in every bit, is a fall)
    ratios = err[:-1] / np.maximum(err[1:], np.finfo(float).tiny)
    assert np.all(ratios > 5.0), err
    assert np.all(err[-1] < 1e-4), err


def test_smooth_law_is_differentiable_where_exact_is_flat():
    # p_f above every pressure of the history: the exact damage is 0 and flat in p_f
    p = CZMParams(p_f=700e6, dD_f_n=2e-10)
    g = jnp.linspace(0, 0.6e-9, 20)

    def f(q, rel):
        _, _, st = drive_contact(czm_fatigue, q, czm_initial_state(), g, 0 * g, rel)
        return st.damage[-1]

    grad = eqx.filter_jit(jax.grad(f))
    assert float(grad(p, ExactRelaxation()).p_f) == 0.0
    gs = grad(p, SmoothRelaxation(0.1)).p_f
    assert float(gs) < 0.0 and np.isfinite(float(gs))  # lower threshold -> more damage

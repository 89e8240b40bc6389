"""Mohr-Coulomb and impact Mohr-Coulomb: Coulomb cap with cohesion and cut-off, C.10-C.13."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwear._meso.contact.base import drive_contact
from jaxwear._meso.contact.mohr_coulomb import (
    ImpactMohrCoulombParams,
    MohrCoulombParams,
    impact_mohr_coulomb,
    impact_mohr_coulomb_contacts,
    impact_mohr_coulomb_initial_state,
    mohr_coulomb,
    mohr_coulomb_contacts,
    mohr_coulomb_initial_state,
)

K0 = 1e18  # Pa/m (Tab. C-6: 1e6 MPa/um)


def _ramp(a, b, n):
    return np.linspace(a, b, n + 1)[1:]


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="mu"):
        MohrCoulombParams(mu=-0.1)
    with pytest.raises(ValueError, match="gamma"):
        MohrCoulombParams(gamma=-1.0)
    with pytest.raises(ValueError, match="zeta"):
        ImpactMohrCoulombParams(zeta=0.0)
    with pytest.raises(ValueError, match="zeta"):
        ImpactMohrCoulombParams(zeta=1.5)


def test_normal_penalty_and_tensile_cut_off():
    g = jnp.array([-2e-9, -1e-12, 0.0, 1e-10, 5e-9])
    st = mohr_coulomb_initial_state(5)
    pn, _, _ = mohr_coulomb_contacts(MohrCoulombParams(), st, g, jnp.zeros(5))
    np.testing.assert_array_equal(np.asarray(pn), np.minimum(K0 * np.asarray(g), 0.0))
    pn, _, _ = mohr_coulomb_contacts(MohrCoulombParams(p_cut=50e6), st, g, jnp.zeros(5))
    np.testing.assert_allclose(np.asarray(pn), np.minimum(K0 * np.asarray(g), 50e6), rtol=1e-15)


@pytest.mark.parametrize("mu, gamma", [(0.3, 0.0), (0.3, 20e6), (0.0, 4.5e9)])
def test_stick_slip_with_friction_and_cohesion(mu, gamma):
    gn0 = -1e-9  # overlap: p_n = -1 GPa
    cap = gamma + mu * K0 * 1e-9  # Gamma + mu |p_n|
    p = MohrCoulombParams(mu=mu, gamma=gamma)
    u_cap = cap / K0
    gt = np.concatenate([_ramp(0, 3 * u_cap, 300), _ramp(3 * u_cap, 1 * u_cap, 200)])
    pn, pt, st = drive_contact(
        mohr_coulomb, p, mohr_coulomb_initial_state(), np.full_like(gt, gn0), gt
    )
    pt = np.asarray(pt)
    np.testing.assert_allclose(np.asarray(pn), -K0 * 1e-9, rtol=1e-15)
    stick = gt[:300] <= u_cap
    np.testing.assert_allclose(pt[:300][stick], K0 * gt[:300][stick], rtol=1e-13)
    np.testing.assert_allclose(pt[:300][~stick], cap, rtol=1e-13)  # sliding on the cap
    slip_end = 3 * u_cap - u_cap  # slid 2 u_cap
    assert float(st.slip_t[299]) == pytest.approx(slip_end, rel=1e-12)
    back = gt[300:]
    np.testing.assert_allclose(
        pt[300:], np.maximum(K0 * (back - slip_end), -cap), rtol=1e-10, atol=1e-12 * cap
    )  # elastic unloading with k0, then reverse slip


def test_tension_lowers_the_shear_cap():
    p = MohrCoulombParams(mu=0.5, gamma=100e6, p_cut=80e6)
    _, pt, _ = mohr_coulomb(p, mohr_coulomb_initial_state(), 1e-9, 1e-6)
    assert float(pt) == pytest.approx(100e6 - 0.5 * 80e6, rel=1e-15)  # Gamma - mu p_cut
    p = MohrCoulombParams(mu=0.5, gamma=10e6, p_cut=80e6)
    _, pt, _ = mohr_coulomb(p, mohr_coulomb_initial_state(), 1e-9, 1e-6)
    assert float(pt) == 0.0  # the cap cannot become negative


def _cycle_energy(zeta, n, direction):
    """Work put in on loading and given back on unloading over one cycle to 1 nm."""
    p = ImpactMohrCoulombParams(zeta=zeta, mu=1e3)  # huge friction: tangential never slides
    d = np.concatenate([_ramp(0, 1e-9, n), _ramp(1e-9, 0, n)])
    if direction == "normal":
        gn, gt = -d, np.zeros_like(d)
    else:
        gn, gt = np.full_like(d, -1e-9), d
    pn, pt, _ = drive_contact(impact_mohr_coulomb, p, impact_mohr_coulomb_initial_state(), gn, gt)
    f = np.abs(np.asarray(pn if direction == "normal" else pt))
    x = np.concatenate([[0.0], d])
    f = np.concatenate([[0.0] if direction == "normal" else [0.0], f])
    stored = np.trapezoid(f[: n + 1], x[: n + 1])
    restored = -np.trapezoid(f[n:], x[n:])
    return stored, restored


@pytest.mark.parametrize("direction", ["normal", "tangential"])
@pytest.mark.parametrize("zeta", [0.1, 0.5])
def test_impact_cycle_dissipates_one_minus_zeta(zeta, direction):
    # closed form (C.10-C.12): E_r / E_t = k- / k+ = zeta. The trapezoid over the unloading
    # branch straddles the jump at the turning point (one step of width h = 1/n), an O(1/n)
    # error: check the error and that it halves when n doubles (first order).
    errs = []
    for n in (200, 400):
        stored, restored = _cycle_energy(zeta, n, direction)
        assert stored == pytest.approx(0.5 * K0 * 1e-18, rel=1e-12)  # k+ d*^2 / 2 (C.11)
        errs.append(abs((1 - restored / stored) - (1 - zeta)))
    assert errs[0] < 2.0 / 200
    assert errs[1] == pytest.approx(errs[0] / 2, rel=0.05)


def test_impact_rebound_velocity_is_sqrt_zeta():
    # a 1 kg/m^2 layer hits the contact at 1 m/s; symplectic Euler with dt = T/4000 of the
    # loading half-period; C.12: E_n = sqrt(k-/k+) is the coefficient of restitution.
    zeta, m, v0 = 0.1, 1.0, 1.0
    p = ImpactMohrCoulombParams(zeta=zeta)
    dt = np.pi * np.sqrt(m / K0) / 4000

    def step(c, _):
        g, v, st = c
        pn, _, st = impact_mohr_coulomb(p, st, g, 0.0)
        v = v - pn / m * dt  # the traction pushes the layer back (pn < 0 in overlap)
        return (g + v * dt, v, st), None

    c0 = (jnp.asarray(1e-12), jnp.asarray(-v0), impact_mohr_coulomb_initial_state())
    (g, v, _), _ = jax.lax.scan(step, c0, None, length=20000)
    assert float(g) > 0  # contact over
    # symplectic Euler keeps the energy of each linear branch to O((omega dt)^2) ~ 1e-6 (measured
    # 8.7e-8); the switch at the turning point adds O(omega dt) ~ 1e-3 at most in the peak overlap
    assert float(v) / v0 == pytest.approx(np.sqrt(zeta), rel=1e-4)


def test_zeta_one_is_plain_mohr_coulomb():
    rng = np.random.default_rng(3)
    gn = np.cumsum(rng.normal(0, 2e-10, 200)) - 5e-10
    gt = np.cumsum(rng.normal(0, 2e-10, 200))
    kw = dict(mu=0.3, gamma=30e6, p_cut=20e6)
    a = drive_contact(mohr_coulomb, MohrCoulombParams(**kw), mohr_coulomb_initial_state(), gn, gt)
    b = drive_contact(
        impact_mohr_coulomb,
        ImpactMohrCoulombParams(zeta=1.0, **kw),
        impact_mohr_coulomb_initial_state(),
        gn,
        gt,
    )
    np.testing.assert_array_equal(np.asarray(a[0]), np.asarray(b[0]))
    np.testing.assert_allclose(np.asarray(a[1]), np.asarray(b[1]), rtol=0, atol=1e-15 * 1e9)


@pytest.mark.parametrize("which", ["mc", "impact"])
def test_vmap_equals_loop(which):
    if which == "mc":
        law, batched, p = (
            mohr_coulomb,
            mohr_coulomb_contacts,
            MohrCoulombParams(gamma=10e6, p_cut=5e6),
        )
        init = mohr_coulomb_initial_state
    else:
        law, batched = impact_mohr_coulomb, impact_mohr_coulomb_contacts
        p, init = ImpactMohrCoulombParams(gamma=10e6, p_cut=5e6), impact_mohr_coulomb_initial_state
    rng = np.random.default_rng(1)
    n_c, n_s = 32, 30
    gn = np.cumsum(rng.normal(0, 3e-10, (n_c, n_s)), axis=1)
    gt = np.cumsum(rng.normal(0, 3e-10, (n_c, n_s)), axis=1)
    step_b, step_1 = jax.jit(batched), jax.jit(law)
    st_b = init(n_c)
    for s in range(n_s):
        out_b = step_b(p, st_b, jnp.asarray(gn[:, s]), jnp.asarray(gt[:, s]))
        lb = [np.asarray(x) for x in jax.tree_util.tree_leaves(out_b)]
        for c in range(n_c):
            out_1 = step_1(p, jax.tree_util.tree_map(lambda x, c=c: x[c], st_b), gn[c, s], gt[c, s])
            l1 = [float(x) for x in jax.tree_util.tree_leaves(out_1)]
            # pressures to 1e-15 of 1 GPa, gaps to 1e-15 of 1 nm (a few ulp; see CZM test)
            for a, b, sc in zip(lb, l1, [1e9, 1e9] + [1e-9] * (len(l1) - 2), strict=False):
                assert abs(a[c] - b) <= 1e-15 * sc
        st_b = out_b[2]

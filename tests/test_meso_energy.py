"""The explicit scheme: a free bonded pair spinning (angular momentum, energy), and the fatigue
damage's convergence in the step."""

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
    # energy, and the swing stays below the spring energy's own amplitude.
    a = 2e-6
    micro = square_grid_microstructure(2, 1, a, periodic=False, base=False)
    bond = jw.CZMParams(k0=K0, p_lim=800e6, delta_res=2e-9, dD_f_n=0.0, k_e=K_E)
    model = build_meso_model(micro, None, laws=LawSet(bond=bond), matrix_density=8900.0)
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

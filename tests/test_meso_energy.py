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

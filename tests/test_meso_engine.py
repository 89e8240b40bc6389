"""Mesoscale engine: closed-form checks of the step, detection, bonds, friction, wrap, ejection."""

import equinox as eqx
import jax
import numpy as np
import pytest

import jaxwear as jw
from jaxwear._meso.engine.geometry import (
    debris_from_polygons,
    rectangle_polygon,
    regular_polygon,
    square_grid_microstructure,
)
from jaxwear._meso.engine.model import LawSet, build_model
from jaxwear._meso.engine.run import meso_simulate
from jaxwear._meso.engine.state import initial_state
from jaxwear._meso.engine.step import meso_step

K0 = 1e15  # Pa/m: contact stiffness of these small scenes (a softer penalty, larger steps)


@eqx.filter_jit
def _trace(model, state, n):
    def body(s, _):
        s, info = meso_step(model, s)
        return s, (info.body_force, s.position, s.velocity, s.omega)

    return jax.lax.scan(body, state, None, length=n)


def _kinetic(model, state):
    m, inertia = np.asarray(model.mass), np.asarray(model.inertia)
    v, w = np.asarray(state.velocity), np.asarray(state.omega)
    return 0.5 * np.sum(m * np.sum(v * v, 1)) + 0.5 * np.sum(inertia * w * w)


def _frictionless(zeta=1.0, mu=0.0):
    p = jw.ImpactMohrCoulombParams(k0=K0, mu=mu, zeta=zeta)
    return LawSet(
        bond=jw.CZMParams(k0=K0, p_lim=800e6, delta_res=2.5 * 800e6 / K0),
        debris_matrix=p,
        debris_debris=p,
        debris_workpiece=p,
    )


# Two 64-gons of 6 um in a 40 um period, without workpiece: the scene of the elastic collision
# and of the periodic wrap; both runs go in chunks of CHUNK steps, so they share one compiled
# chunk (dt, set by dt_safety, is a value, not a compile-time setting).
TWO_GRAINS_L, TWO_GRAINS_D, TWO_GRAINS_Y = 40e-6, 6e-6, 15e-6
CHUNK = 100


def _two_grains(x0, x1, dt_safety):
    lay = debris_from_polygons(
        [regular_polygon(TWO_GRAINS_D), regular_polygon(TWO_GRAINS_D)],
        [[x0, TWO_GRAINS_Y], [x1, TWO_GRAINS_Y]],
        TWO_GRAINS_L,
    )
    return build_model(
        None, lay, laws=_frictionless(), workpiece=False, dt_safety=dt_safety,
        debris_density=2700.0,
    )


def test_elastic_collision_conserves_energy_and_momentum():
    # two equal 64-gons, head on, no friction, no damping (zeta = 1): the contact force derives
    # from a continuous penalty potential, so symplectic Euler returns the kinetic energy to
    # O((dt omega)^2) once the grains separate (dt omega = 0.1 here: 1e-3 is a safe bound);
    # the pair forces are equal and opposite, so momentum is exact to rounding. (Far from
    # x = 0 and L: the periodic images are 22 um apart.)
    model = _two_grains(12e-6, 20e-6, dt_safety=0.05)
    v0 = np.zeros((2, 2))
    v0[0, 0] = 2.0
    state = initial_state(model, velocity=v0)
    e0 = _kinetic(model, state)
    p0 = np.asarray(model.mass) @ v0
    gap = 8e-6 - TWO_GRAINS_D
    n = int(1.6 * gap / 2.0 / float(model.dt))  # time to close the gap, collide and separate
    n += int(2 * np.pi / (2 / float(model.dt) * 0.05) / float(model.dt))
    run = meso_simulate(model, state, CHUNK * (n // CHUNK + 1), save_every=CHUNK)
    s = run.state
    v = np.asarray(s.velocity)
    assert v[1, 0] > 1.9  # the collision happened: velocities exchanged
    np.testing.assert_allclose(_kinetic(model, s), e0, rtol=1e-3)
    np.testing.assert_allclose(
        np.asarray(model.mass) @ v, p0, rtol=0, atol=1e-12 * np.abs(p0).max()
    )


# the scene's grains' spring: pair stiffness E_m/100 / (1.06 d_m) less the interface's 1 / k0
K_E_SCENE = 1.0 / (1.06 * 2.3e-6 / 2.11e9 - 1.0 / 1e18)


@pytest.mark.parametrize("k_e", [np.inf, 1e19, K_E_SCENE])
def test_bonded_pair_breaks_at_peak_and_dissipates_fracture_energy(k_e):
    # two square grains side by side, one held, the other pulled away at a constant velocity:
    # every node pair opens by the same gap, so the force is p(gap) x bond length: its peak is
    # p_lim l. The Tab. C-5 interface alone (k_e = inf) or in series with a stiff spring
    # (k_e = 1e19 Pa/m > the softening slope s = 6.7e17 Pa/m: stable softening) takes the work
    # G_c l = p_lim delta_res l / 2 (C.14) to full separation. In series with the scene's matrix
    # spring (k_e = 8.66e14 Pa/m < s) the pair snaps back at its peak gap p_lim / k_s: the work
    # is p_lim^2 l / (2 k_s), G_c l of it in the interface, the rest the spring's energy
    # released at the snap. The gap grows by about 1/2000 of its scale per step: the
    # rectangle-rule work is exact to O(1/2000).
    a = 2e-6
    micro = square_grid_microstructure(2, 1, a, periodic=False, base=False)
    p_lim, d_res = 800e6, 2e-9
    k0 = 1e18
    bond = jw.CZMParams(k0=k0, p_lim=p_lim, delta_res=d_res, dD_f_n=0.0, k_e=k_e)
    laws = LawSet(bond=bond)
    k_s = float(bond.series_stiffness)
    stable = k_e > float(bond.softening_slope)
    scale = d_res + p_lim / k_e if stable else p_lim / k_s  # gap at full damage / at the peak
    v = 1.0
    dt = scale / 2000 / v
    model = build_model(
        micro,
        None,
        laws=laws,
        dt=dt,
        driven=np.array([True, True]),
        driven_velocity=np.array([[0.0, 0.0], [v, 0.0]]),
    )
    state = initial_state(model)
    n = 2600
    _, (force, pos, _, _) = _trace(model, state, n)
    fx = -np.asarray(force)[:, 1, 0]  # the drive balances the bond's pull on grain 1
    gap = np.arange(n) * v * dt  # gap at the start of each step (forces are computed there)
    np.testing.assert_allclose(fx.max(), p_lim * a, rtol=2e-3)
    np.testing.assert_allclose(gap[np.argmax(fx)], p_lim / k_s, atol=2 * v * dt)
    work = np.sum(fx * v * dt)
    expected = 0.5 * p_lim * d_res * a if stable else 0.5 * p_lim**2 / k_s * a
    np.testing.assert_allclose(work, expected, rtol=2e-3)
    assert abs(fx[-1]) < 1e-9 * p_lim * a  # fully broken, no residual cohesion


def test_block_sliding_on_plane_reaches_coulomb_force():
    # a rectangular debris block on the flat top of a held matrix grain, pressed down by N and
    # pushed sideways by T > mu N: once it slides, the friction force is exactly mu N
    # (Mohr-Coulomb with Gamma = 0, C.13); the normal bounce is damped by zeta = 0.3.
    L = 200e-6
    micro = square_grid_microstructure(1, 1, 100e-6, periodic=False, base=False)
    w, h = 4e-6, 2e-6
    lay = debris_from_polygons([rectangle_polygon(w, h, 16)], [[10e-6, 100e-6 + h / 2]], L)
    mu = 0.3
    laws = _frictionless(zeta=0.3, mu=mu)
    N, T = 50.0, 20.0  # N/m
    fext = np.array([[0.0, 0.0], [T, -N]])
    model = build_model(
        micro,
        lay,
        laws=laws,
        workpiece=False,
        length=L,
        driven=np.array([True, False]),
        external_force=fext,
        debris_density=2700.0,
        dt_safety=0.1,
    )
    state = initial_state(model)
    m = float(model.mass[1])
    t_end = np.sqrt(2 * 60e-6 / ((T - mu * N) / m))  # slides 60 um of the 100 um grain
    n = int(t_end / float(model.dt))
    _, (force, pos, vel, om) = _trace(model, state, n)
    contact = np.asarray(force)[:, 1] - fext[1]
    late = slice(n // 2, None)
    assert np.all(np.asarray(vel)[late, 1, 0] > 0)  # sliding
    np.testing.assert_allclose(np.mean(contact[late, 1]), N, rtol=1e-3)
    np.testing.assert_allclose(np.mean(contact[late, 0]), -mu * N, rtol=1e-3)
    # the acceleration matches (T - mu N) / m
    acc = np.diff(np.asarray(vel)[late, 1, 0]) / float(model.dt)
    np.testing.assert_allclose(np.mean(acc), (T - mu * N) / m, rtol=1e-3)


def test_periodic_wrap_carries_the_collision_across_x_equal_L():
    # grain 0 near x = L moving +x, grain 1 just across the boundary (x ~ 0) at rest: they meet
    # through the periodic image, velocities exchange (frictionless, elastic) and grain 0's
    # position stays wrapped in [0, L).
    L = TWO_GRAINS_L
    model = _two_grains(L - 4e-6, 4e-6, dt_safety=0.1)
    v0 = np.array([[3.0, 0.0], [0.0, 0.0]])
    state = initial_state(model, velocity=v0)
    n = int(6e-6 / 3.0 / float(model.dt))
    run = meso_simulate(model, state, CHUNK * (n // CHUNK + 1), save_every=CHUNK)
    v = np.asarray(run.state.velocity)
    x = np.asarray(run.state.position)[:, 0]
    assert v[1, 0] > 2.9 and abs(v[0, 0]) < 0.1
    assert np.all((x >= 0) & (x < L))


def test_ejection_by_mask_at_l_de():
    # a grain whose bonds are already broken (D = 1, p_res = 0) flies up at 1 m/s: it is
    # removed once displaced by l_de (to one step), a grain still bonded stays.
    a = 2e-6
    micro = square_grid_microstructure(2, 1, a, periodic=False, base=True)
    laws = LawSet(bond=jw.CZMParams(k0=K0, p_lim=800e6, delta_res=2.5 * 800e6 / K0, dD_f_n=0.0))
    model = build_model(micro, None, laws=laws, ejection_length=0.5e-6)
    nb = model.n_bond_nodes
    broken = np.zeros(nb)
    ba, bb = np.asarray(model.bond_a), np.asarray(model.bond_b)
    broken[(ba == 1) | (bb == 1)] = 1.0
    v0 = np.array([[0.0, 0.0], [0.0, 1.0]])
    state = initial_state(model, velocity=v0, initial_damage=broken)
    n = int(0.8e-6 / 1.0 / float(model.dt))
    run = meso_simulate(model, state, 8 * (n // 8 + 1), save_every=n // 8 + 1)
    s = run.state
    assert bool(s.active[0]) and not bool(s.active[1])
    np.testing.assert_allclose(float(s.ejected_at[1]), 0.5e-6 / 1.0, atol=1.5 * float(model.dt))
    assert np.isinf(float(s.ejected_at[0]))


def test_a_cluster_torn_out_whole_is_ejected_with_all_its_grains():
    # grains 1 and 2 keep the bond between them but none to grain 0 or the base, and fly up at
    # 1 m/s together: both are ejected once displaced by l_de (to one step); grain 0 stays.
    # Counted as matrix while they are bonded to each other, they would stay in the wear level
    # however far they flew.
    a = 2e-6
    micro = square_grid_microstructure(3, 1, a, periodic=False, base=True)
    laws = LawSet(bond=jw.CZMParams(k0=K0, p_lim=800e6, delta_res=2.5 * 800e6 / K0, dD_f_n=0.0))
    model = build_model(micro, None, laws=laws, ejection_length=0.5e-6)
    ba, bb = np.asarray(model.bond_a), np.asarray(model.bond_b)
    pair = ((ba == 1) & (bb == 2)) | ((ba == 2) & (bb == 1))
    assert pair.any()
    broken = np.where(np.isin(ba, (1, 2)) | np.isin(bb, (1, 2)), 1.0, 0.0)
    broken[pair] = 0.0
    v0 = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    state = initial_state(model, velocity=v0, initial_damage=broken)
    n = int(0.8e-6 / 1.0 / float(model.dt))
    run = meso_simulate(model, state, 8 * (n // 8 + 1), save_every=n // 8 + 1)
    s = run.state
    assert np.asarray(s.active).tolist() == [True, False, False]
    np.testing.assert_allclose(np.asarray(s.ejected_at)[1:], 0.5e-6 / 1.0,
                               atol=1.5 * float(model.dt))
    assert float(np.min(np.asarray(s.bonds.damage)[pair])) < 1.0  # the pair was still bonded


def test_neighbour_list_overflow_is_reported():
    # a node touching another grain has several candidate segments within the skin; a capacity
    # of one cannot hold them: the run raises, or with throw=False stops and says why.
    L = 100e-6
    d = 8e-6
    lay = debris_from_polygons(
        [regular_polygon(d), regular_polygon(d)], [[20e-6, 20e-6], [28.05e-6, 20e-6]], L
    )
    model = build_model(None, lay, laws=_frictionless(), workpiece=False, capacity=1)
    state = initial_state(model)
    assert bool(state.nlist.overflow) and int(state.nlist.max_candidates) > 1
    with pytest.raises(RuntimeError, match="overflow"):
        meso_simulate(model, state, 10)
    run = meso_simulate(model, state, 10, throw=False)
    assert not run.ok and "overflow" in run.message
    # the message names the capacity exceeded, its value, the most reached and a value to set;
    # the cell capacities, not exceeded, are not named
    most = int(state.nlist.max_candidates)
    assert f"[numerics] capacity = 1 < {most} candidate segments" in run.message
    assert f"(e.g. to {2 * most})" in run.message
    assert "cell_capacity" not in run.message
    # a debris grain below the base plane (fallen through a worn-through matrix) is named
    from jaxwear._meso.engine.run import _overflow_message

    low = eqx.tree_at(lambda s: s.position, state, state.position.at[1, 1].set(-3e-6))
    assert "debris grain(s) [1] lie below the base plane" in _overflow_message(model, low)
    assert "below the base" not in _overflow_message(model, state)
    ok = build_model(None, lay, laws=_frictionless(), workpiece=False, capacity=16)
    s = initial_state(ok)
    assert not bool(s.nlist.overflow)
    assert int(s.nlist.max_candidates) <= 16


def test_neighbour_list_matches_brute_force():
    # the cell-list candidates equal an all-pairs search (every node-segment pair of different
    # bodies within the skin, or with the node inside the segment's body and detection box), on
    # a random packing over a matrix.
    from _meso_scene import penetrating

    micro = jw.generate_microstructure(
        3, length=30e-6, thickness=6e-6, ks_tolerance=0.15, node_spacing=0.5e-6
    )
    lay = jw.generate_debris_layer(
        4,
        n_grains=10,
        length=30e-6,
        thickness=8e-6,
        bottom=6.05e-6,
        spectrum=jw.FourierSpectrum(n_nodes=32, cutoff=8),
    )
    model = build_model(micro, lay, capacity=32)
    state = initial_state(model)
    from jaxwear._meso.engine.kinematics import node_positions, segment_world

    P = np.asarray(node_positions(model, state.position, state.angle))
    A, B, _, _ = (np.asarray(x) for x in segment_world(model, state.position, state.angle))
    L = model.length
    d = P[:, None, :] - A[None]
    d[..., 0] -= L * np.round(d[..., 0] / L)
    ab = (B - A)[None]
    t = np.clip(np.sum(d * ab, -1) / np.sum(ab * ab, -1), 0, 1)
    dist = np.linalg.norm(d - t[..., None] * ab, axis=-1)
    sb = np.asarray(model.seg_body)
    inside = penetrating(model, state.position, state.angle)  # none deeper than the skin here
    ref = (
        ((dist < model.skin) | inside)
        & (sb[None, :] != np.asarray(model.node_body)[:, None])
        & np.asarray(model.seg_valid)[None]
    )
    got = np.zeros_like(ref)
    node, seg = np.asarray(state.nlist.node), np.asarray(state.nlist.segment)
    got[node[seg >= 0], seg[seg >= 0]] = True
    assert not bool(state.nlist.overflow)
    assert ref.sum() > 0
    np.testing.assert_array_equal(got, ref)


def test_scene_without_fatigue_traces_no_fatigue_branch():
    # fatigue=False: the step equals the full law with zero fatigue rates to the last bit (the
    # A1 increments are exactly zero then), and the fatigue increments are not in the program:
    # the traced step has fewer primitive operations (the two C.17 increments and their sum).
    a = 2e-6
    micro = square_grid_microstructure(3, 2, a, periodic=False, base=True)
    laws = LawSet(bond=jw.CZMParams(k0=K0, p_lim=800e6, delta_res=2.5 * 800e6 / K0, dD_f_n=0.0))
    kw = dict(laws=laws, dt=1e-11, external_force=np.tile([[2e3, -1e3]], (6, 1)))
    with_f = build_model(micro, None, fatigue=True, **kw)
    without = build_model(micro, None, fatigue=False, **kw)
    s1, s2 = initial_state(with_f), initial_state(without)
    t1 = _trace(with_f, s1, 200)
    t2 = _trace(without, s2, 200)
    for x, y in zip(jax.tree_util.tree_leaves(t1), jax.tree_util.tree_leaves(t2), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert np.max(np.abs(np.asarray(t1[1][1]))) > 0  # the forces did move the grains

    def n_eqns(model, state):
        jaxpr = jax.make_jaxpr(lambda s: meso_step(model, s))(state)
        return len(jaxpr.jaxpr.eqns) + sum(
            len(e.params["jaxpr"].jaxpr.eqns) for e in jaxpr.jaxpr.eqns if "jaxpr" in e.params
        )

    assert n_eqns(without, s2) < n_eqns(with_f, s1)


def test_nearest_first_equals_top_k_order():
    # the neighbour-list build compacts the kept candidates and ranks them instead of calling
    # lax.top_k over every candidate: the same segments in the same order (nearest first, ties
    # to the earlier candidate), -1 in the empty slots, for any kept set that fits the capacity
    import jax.numpy as jnp

    from jaxwear._meso.engine.detection import _nearest_first

    rng = np.random.default_rng(0)
    K, C = 8, 60
    for trial in range(50):
        cand = np.where(rng.random(C) < 0.2, -1, rng.integers(0, 500, C)).astype(np.int32)
        dist = rng.choice([0.1, 0.2, 0.3], C) if trial % 2 else rng.random(C)  # ties / none
        keep = (cand >= 0) & (rng.random(C) < 0.15)
        keep[np.flatnonzero(keep)[K:]] = False  # at most K kept (more is an overflow)
        score = jnp.where(keep, -dist, -jnp.inf)
        top, idx = jax.lax.top_k(score, K)
        ref = np.where(np.isfinite(np.asarray(top)), cand[np.asarray(idx)], -1)
        got, n_keep = _nearest_first(jnp.asarray(cand), jnp.asarray(dist), jnp.asarray(keep), K)
        np.testing.assert_array_equal(np.asarray(got), ref)
        assert int(n_keep) == int(keep.sum())

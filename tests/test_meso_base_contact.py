"""Mesoscale engine: the contact of loose matrix grains and of debris with the base plane y = 0."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _meso_scene import small_laws, small_matrix_and_layer

import jaxwear as jw
from jaxwear._meso.engine.geometry import square_grid_microstructure
from jaxwear._meso.engine.kinematics import rotate_xy
from jaxwear._meso.engine.model import LawSet, build_model
from jaxwear._meso.engine.state import initial_state
from jaxwear._meso.engine.step import meso_step

pytestmark = pytest.mark.xdist_group("meso_small_scene")  # see tests/test_meso_neighbours.py
K0 = 1e15  # Pa/m
A = 2e-6  # m, side of the square grains
P = 10e6  # Pa, pressure on the top of the grain


def _laws():
    return LawSet(bond=jw.CZMParams(k0=K0, p_lim=800e6, delta_res=2.5 * 800e6 / K0, dD_f_n=0.0))


@eqx.filter_jit
def _lowest_vertex(model, state, n):
    """Run n steps; per step the lowest contour vertex (m) of the last matrix grain."""

    def body(s, _):
        s, _ = meso_step(model, s)
        vb = model.vertex_body
        _, ry = rotate_xy(
            model.vertex_local[:, 0],
            model.vertex_local[:, 1],
            jnp.cos(s.angle[vb]),
            jnp.sin(s.angle[vb]),
        )
        y = jnp.where(vb == model.n_matrix - 1, s.position[vb, 1] + ry, jnp.inf)
        return s, jnp.min(y)

    return jax.lax.scan(body, state, None, length=n)


def test_loose_grain_pressed_on_the_base_penetrates_p_over_k0_at_most():
    # one square grain on the base, its base bonds broken (D = 1), the pressure p applied at
    # once: the two bottom vertices (tributary a each: half of the bottom and of a side) are a
    # spring of stiffness 2 a k0 under the load p a, so the penetration oscillates between 0
    # and twice the static p / (2 k0): it peaks at p / k0 (undamped, zeta = 1) and averages
    # p / (2 k0). The broken bonds carry no compression: the base contact alone holds it.
    micro = square_grid_microstructure(1, 1, A, periodic=False, base=True)
    kw = dict(laws=_laws(), external_force=np.array([[0.0, -P * A]]), dt_safety=0.05)
    model = build_model(micro, None, ejection_length=np.inf, **kw)
    assert model.has_base_contact  # default on: the scene has bonds to the base
    state = initial_state(model, initial_damage=np.ones(model.n_bond_nodes))
    period = 2 * np.pi * np.sqrt(float(model.mass[0]) / (2 * A * K0))
    n = int(4 * period / float(model.dt))
    _, low = _lowest_vertex(model, state, n)
    low = np.asarray(low)
    assert low.min() >= -(P / K0) * (1 + 2e-3)  # measured 1.0006 p / k0
    np.testing.assert_allclose(-low.min(), P / K0, rtol=2e-3)
    np.testing.assert_allclose(-low.mean(), P / (2 * K0), rtol=2e-2)


def test_grain_falling_on_the_base_after_the_one_under_it_left_is_stopped():
    # a column of two grains: the bottom one is gone (ejected), the top one, pressed by p a, falls
    # a height a onto the base. Without the base contact it falls through (its only bonds were
    # to the ejected grain); with it, its two bottom vertices (stiffness k = 2 a k0) stop it at
    # the depth of the energy balance F (a + d) = k d^2 / 2 (undamped law, zeta = 1).
    micro = square_grid_microstructure(1, 2, A, periodic=False, base=True)
    F = P * A
    k = 2 * A * K0
    d_max = (F + np.sqrt(F * F + 2 * k * F * A)) / k
    low = {}
    for on in (True, False):
        model = build_model(
            micro,
            None,
            laws=_laws(),
            external_force=np.array([[0.0, 0.0], [0.0, -F]]),
            ejection_length=np.inf,
            dt_safety=0.05,
            base_contact=on,
        )
        state = initial_state(model)
        state = eqx.tree_at(lambda s: s.active, state, jnp.array([False, True]))
        m = float(model.mass[1])
        n = int((np.sqrt(2 * A * m / F) + 2 * np.pi * np.sqrt(m / k)) / float(model.dt))
        low[on] = np.asarray(_lowest_vertex(model, state, n)[1])
    assert low[False].min() < -0.4 * A  # falls through the base (-0.5 a by then)
    np.testing.assert_allclose(-low[True].min(), d_max, rtol=1e-2)  # measured 2e-5
    assert low[True][-1] > -d_max  # and came back up


@eqx.filter_jit
def _lowest_debris_node(model, state, n, r):
    """Run n steps; per step the height (m) of the bottom node of body 1, a debris diamond of
    circumradius r on a vertex that does not turn."""

    def body(s, _):
        s, _ = meso_step(model, s)
        return s, s.position[1, 1] - r

    return jax.lax.scan(body, state, None, length=n)[1]


def test_debris_grain_falling_on_the_exposed_base_is_stopped():
    # the matrix is gone (its one grain inactive) and a debris diamond (a square polygon on a
    # vertex), pressed by F, falls a height h onto the base. Before the debris nodes joined the
    # base contact it fell through (the wear runs' debris below y = 0 once the matrix was worn
    # through); now its bottom node (tributary l, the side) stops it at the energy-balance depth
    # F (h + d) = k d^2 / 2, k = l k0 of the base law (undamped, zeta = 1).
    from jaxwear._meso.engine.geometry import debris_from_polygons, regular_polygon

    micro = square_grid_microstructure(1, 1, A, periodic=False, base=True)
    diamond = regular_polygon(0.8 * A, 4)  # vertices at angles 0, pi/2, pi, 3 pi/2
    r = float(np.max(np.hypot(*diamond.T)))
    h = 0.25 * A
    lay = debris_from_polygons([diamond], [[0.5 * A, r + h]], micro.length)
    F = P * A
    low = {}
    for on in (True, False):
        model = build_model(
            micro,
            lay,
            laws=_laws(),
            external_force=np.array([[0.0, 0.0], [0.0, -F]]),
            ejection_length=np.inf,
            dt_safety=0.05,
            base_contact=on,
            workpiece=False,
        )
        assert int(np.sum(np.asarray(model.vertex_body) == 1)) == 4  # the debris nodes
        state = eqx.tree_at(lambda s: s.active, initial_state(model), jnp.array([False, True]))
        side = float(np.hypot(*(diamond[1] - diamond[0])))
        k = side * float(model.base_law.k0)
        d_max = (F + np.sqrt(F * F + 2 * k * F * h)) / k
        m = float(model.mass[1])
        n = int((np.sqrt(2 * h * m / F) + 2 * np.pi * np.sqrt(m / k)) / float(model.dt))

        low[on] = np.asarray(_lowest_debris_node(model, state, n, r))
    assert low[False].min() < -2.0 * h  # falls through the base
    np.testing.assert_allclose(-low[True].min(), d_max, rtol=1e-2)
    assert low[True][-1] > -d_max  # and came back up


@pytest.mark.slow  # 16 s: 2 x 300 steps of a random scene
def test_intact_scene_is_unchanged_by_the_base_contact():
    # a random matrix with base bonds under a debris layer and the workpiece, every grain set
    # moving at random (up to 5 m/s, so that the bonds to the base are compressed and opened),
    # 300 steps with the base contact on and off: no grain is loose from the base (every
    # grain's base bonds hold), so the two runs agree to float64 rounding.
    micro, lay = small_matrix_and_layer()
    laws = small_laws()
    # capacity 24 and chunks of one step: the compiled chunk of the small scene's runs in
    # tests/test_meso_neighbours.py, test_meso_profile.py and test_meso_runs.py (the "on" run)
    kw = dict(laws=laws, bond_damping_ratio=0.1, workpiece_mass=1e-7, pressure=50e6, capacity=24)
    on = build_model(micro, lay, **kw)
    off = build_model(micro, lay, base_contact=False, **kw)
    assert on.has_base_contact and not off.has_base_contact
    from jaxwear._meso.engine.run import meso_simulate

    v0 = np.random.default_rng(0).uniform(-5.0, 5.0, (on.n_bodies, 2))
    r_on = meso_simulate(on, initial_state(on, velocity=v0), 300, save_every=1)
    r_off = meso_simulate(off, initial_state(off, velocity=v0), 300, save_every=100)
    D = np.asarray(r_on.state.bonds.damage)
    assert D.max() < 1.0  # nothing broken
    base = np.asarray(on.bond_b) < 0
    assert np.any(np.asarray(r_on.state.bonds.p_n_prev)[base] > 0) or np.any(D > 0)
    for x, y in (
        (r_on.state.position, r_off.state.position),
        (D, r_off.state.bonds.damage),
        (r_on.state.velocity, r_off.state.velocity),
    ):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-12, atol=0)


def _pulled_column(base_bond, n_periods=4.0, **law):
    """A column of two square grains on the base, the top one pulled up at once by 0.3 p_lim a
    (undamped): every bond oscillates in tension between 0 and 0.6 p_lim, so each rise adds
    fatigue damage (C.17) and none reaches the monotonic limit. **Returns:** (model, damage
    of the base bonds, damage of the inner bonds) after `n_periods` periods."""
    micro = square_grid_microstructure(1, 2, A, periodic=False, base=True)
    bond = jw.CZMParams(k0=K0, p_lim=800e6, delta_res=2.5 * 800e6 / K0, dD_f_n=1e-9, **law)
    F = 0.3 * 800e6 * A
    model = build_model(
        micro,
        None,
        laws=LawSet(bond=bond, base_bond=base_bond(bond)),
        external_force=np.array([[0.0, 0.0], [0.0, F]]),
        ejection_length=np.inf,
        dt_safety=0.05,
    )
    period = 2 * np.pi * np.sqrt(float(model.mass[1]) / (A * K0))
    n = int(n_periods * period / float(model.dt))

    @eqx.filter_jit
    def run(state):
        return jax.lax.scan(lambda s, _: (meso_step(model, s)[0], None), state, None, length=n)[0]

    D = np.asarray(run(initial_state(model)).bonds.damage)
    base = np.asarray(model.bond_b) < 0
    return model, D[base], D[~base]


def test_base_bonds_follow_their_own_law():
    # laws.base_bond = None: one law for every bond (the thesis's); both interfaces fatigue
    one, d_base, d_inner = _pulled_column(lambda b: None)
    assert not one.has_base_law
    assert d_base.min() > 1e-3 and d_inner.min() > 1e-3  # measured 0.27 and 0.18
    # the same law given as the base's: the per-pair path is the same law, to rounding
    same, s_base, s_inner = _pulled_column(lambda b: b)
    assert same.has_base_law
    np.testing.assert_allclose(s_base, d_base, rtol=1e-12, atol=0)
    np.testing.assert_allclose(s_inner, d_inner, rtol=1e-12, atol=0)
    # a base interface without fatigue: its bonds stay undamaged, to the bit, while the inner
    # ones still fatigue (measured 0.30 against 0.18 with one law: the base bonds keep their
    # stiffness, so the column's motion differs)
    _, n_base, n_inner = _pulled_column(
        lambda b: eqx.tree_at(lambda p: (p.dD_f_n, p.dD_f_t), b, (b.dD_f_n * 0, b.dD_f_t * 0))
    )
    assert np.all(n_base == 0.0)
    assert n_inner.min() > 1e-3


def test_base_law_with_another_stiffness_is_refused():
    def stiffer(b):
        return jw.CZMParams(k0=2 * K0, p_lim=800e6, delta_res=2.5 * 800e6 / K0, dD_f_n=0.0)

    with pytest.raises(ValueError, match=r"^laws.base_bond k0 \(Pa/m\) = 2e\+15 differs"):
        _pulled_column(stiffer, n_periods=0.0)

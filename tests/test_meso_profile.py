"""Mesoscale engine: the profiled (rough) workpiece, node-to-segment against its surface."""

import equinox as eqx
import jax
import numpy as np
import pytest
from _meso_scene import small_laws, small_matrix_and_layer

import jaxwear as jw
from jaxwear._meso.engine.geometry import debris_from_polygons, regular_polygon
from jaxwear._meso.engine.model import LawSet, build_model
from jaxwear._meso.engine.profile import check_profile, profile_height, sinusoid_profile
from jaxwear._meso.engine.run import meso_simulate
from jaxwear._meso.engine.state import initial_state
from jaxwear._meso.engine.step import meso_step

pytestmark = pytest.mark.xdist_group("meso_small_scene")  # see tests/test_meso_neighbours.py
K0 = 1e15  # Pa/m
L = 40e-6  # m


CHUNK = 3000  # steps per call of _chunk: both held-block runs share its one compilation


@eqx.filter_jit
def _chunk(model, state):
    def body(s, _):
        s, info = meso_step(model, s)
        return s, (info.workpiece_force, s.workpiece)

    return jax.lax.scan(body, state, None, length=CHUNK)


def _trace(model, state, n):
    """(workpiece force (n, 2) N/m, workpiece (n, 3)) after each of n steps (n: CHUNKs)."""
    assert n % CHUNK == 0
    out = []
    for _ in range(n // CHUNK):
        state, o = _chunk(model, state)
        out.append(o)
    return state, jax.tree_util.tree_map(lambda *x: np.concatenate(x), *out)


def _held_block(mu, velocity, h=2e-6, zeta=0.1):
    # a round block (64-gon, d = 4 um) held in place under a triangle-wave workpiece: z rises
    # from 0 at x = 0 to h at x = L / 2 (slope s = 2 h / L) and falls back; the block sits under
    # the middle of the rising segment, the workpiece (10x the block's mass) pressed by p = 1 MPa.
    p = jw.ImpactMohrCoulombParams(k0=K0, mu=mu, zeta=zeta)
    laws = LawSet(debris_matrix=p, debris_debris=p, debris_workpiece=p)
    lay = debris_from_polygons([regular_polygon(4e-6)], [[L / 4, 5e-6]], L)
    model = build_model(
        None,
        lay,
        laws=laws,
        pressure=1e6,
        velocity=velocity,
        debris_density=2700.0,
        workpiece_mass=10 * 2700.0 * float(lay.area[0]),
        driven=np.array([True]),
        workpiece_profile=np.array([0.0, h]),
    )
    return model, 2 * h / L


def test_normal_force_on_a_sloped_segment_is_along_its_normal():
    # frictionless: the force of the held block on the workpiece is p_n (-n) with the segment's
    # normal n = (s, -1) / sqrt(1 + s^2): f_x / f_y = -s at every step in contact, and the
    # pressure p L is carried once the workpiece has settled (zeta = 0.1 damps it).
    model, s = _held_block(mu=0.0, velocity=0.0)
    state = initial_state(model)
    _, (f, wp) = _trace(model, state, 6000)
    f, wp = np.asarray(f), np.asarray(wp)
    on = np.abs(f[:, 1]) > 1e-6 * 1e6 * L
    assert on.sum() > 1000
    np.testing.assert_allclose(f[on, 0] / f[on, 1], -s, rtol=1e-12)  # measured 6e-16
    np.testing.assert_allclose(np.mean(f[-2000:, 1]), 1e6 * L, rtol=1e-3)  # measured 3e-5


def test_dragged_block_reaches_the_mohr_coulomb_ratio_on_the_slope():
    # the workpiece slides at v_t = 1 m/s over the held block (the node slides down the
    # segment, -t, relative to it): every contact is at the Coulomb cap, |f . t| = mu |f . n|
    # in the segment's frame, so the drive's force on the workpiece is
    # f_x / f_y = -(s + mu) / (1 - mu s) (the debris resist the motion uphill of the flank).
    # zeta = 1 (plain Mohr-Coulomb): with zeta < 1 a rattling contact spends steps on the
    # unloading branch below the cap (docs/mesoscale_engine.md, section 7).
    mu = 0.3
    model, s = _held_block(mu=mu, velocity=1.0, zeta=1.0)
    state = initial_state(model)
    # the block's contact (at x = L / 4 + 2 um at most, the middle of the rising segment plus
    # its radius) stays on the rising segment (up to x = L / 2) for a slide of 0.25 L - 2 um;
    # it slides 0.11 L (dt = 1.47 ns)
    n = CHUNK
    assert n * float(model.dt) * 1.0 < 0.15 * L
    _, (f, wp) = _trace(model, state, n)
    f, wp = np.asarray(f), np.asarray(wp)
    late = slice(n // 4, None)
    fl = f[late]
    assert np.all(np.abs(fl[:, 1]) > 0)
    r = np.sqrt(1 + s * s)
    t, nn = np.array([1.0, s]) / r, np.array([s, -1.0]) / r
    ratio = np.abs(fl @ t) / np.abs(fl @ nn)
    assert np.all(ratio <= mu * (1 + 1e-12))  # the Coulomb cap holds
    cap = np.abs(ratio - mu) < 1e-9 * mu  # steps with every contact sliding
    # measured 0.79; the other steps have a node that has just touched and still builds its
    # elastic tangential gap
    assert cap.mean() > 0.7
    ref = -(s + mu) / (1 - mu * s)
    np.testing.assert_allclose(fl[cap, 0] / fl[cap, 1], ref, rtol=1e-9)  # measured 4e-16
    # the workpiece climbed the flank (it follows the surface, s v t, less its bounce)
    assert float(wp[-1, 1] - wp[0, 1]) > 0


def test_flat_profile_equals_the_plane():
    # every z_k = 0: the profile's gap, slip rate and force reduce to the plane's, bit for bit
    micro, lay = small_matrix_and_layer()
    L_small = float(micro.length)
    laws = small_laws()
    # capacity 24: the static settings of the small scene's runs in tests/test_meso_neighbours.py,
    # whose compiled chunk of one step the plane's run reuses
    kw = dict(laws=laws, bond_damping_ratio=0.1, workpiece_mass=1e-7, pressure=50e6, capacity=24)
    plane = build_model(micro, lay, **kw)
    flat = build_model(micro, lay, workpiece_profile=np.zeros(12), **kw)
    assert flat.has_profile and not plane.has_profile
    # the plane's run frame by frame (chunks of one step, one compilation as for any chunk
    # length; each frame's force is that of its step)
    r1 = meso_simulate(plane, initial_state(plane), 300, save_every=1)
    r2 = meso_simulate(flat, initial_state(flat), 300, save_every=100)
    # the workpiece came down on the debris (their force peaked at 0.064 p L, measured) and its
    # motion balances the impulses: M v_y,end = dt sum_k (F_y,k - p L) (symplectic Euler,
    # rounding only)
    fy = np.array([f.workpiece_force[1] for f in r1.frames])
    pl = float(plane.pressure) * L_small
    assert fy.max() > 0.02 * pl
    dt, m = float(plane.dt), float(plane.workpiece_mass)
    np.testing.assert_allclose(m * float(r1.state.workpiece[2]), dt * np.sum(fy - pl), rtol=1e-10)
    for x, y in zip(
        jax.tree_util.tree_leaves(r1.state), jax.tree_util.tree_leaves(r2.state), strict=True
    ):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-12, atol=0)


def test_profile_helpers_validate_and_interpolate():
    z = sinusoid_profile(1e-6, 10e-6, L, 32)
    assert z.shape == (128,)
    x = np.linspace(0, 2 * L, 97)
    zz = np.asarray(profile_height(z, L, x))
    # chord interpolation of a sinusoid: error at most A (1 - cos(pi / 32))
    np.testing.assert_allclose(zz, 1e-6 * np.sin(2 * np.pi * x / 10e-6), atol=1e-6 * 5e-3)
    with pytest.raises(ValueError, match="slope"):
        sinusoid_profile(2e-6, 10e-6, L)  # 2 pi A / lambda = 1.26 > 1
    with pytest.raises(ValueError, match="wavelength"):
        sinusoid_profile(0.5e-6, 7e-6, L)
    with pytest.raises(ValueError, match="amplitude"):
        sinusoid_profile(-1e-6, 10e-6, L)
    with pytest.raises(ValueError, match="n_w >= 2"):
        check_profile([0.0], L)
    lay = debris_from_polygons([regular_polygon(4e-6)], [[L / 4, 5e-6]], L)
    with pytest.raises(ValueError, match="no workpiece"):
        build_model(None, lay, workpiece=False, workpiece_profile=np.zeros(4))


def test_scene_option_builds_a_sinusoidal_workpiece():
    from jaxwear._meso.engine.scene import build_scene, load_scene

    small = {
        "matrix": {"length": 20e-6, "thickness": 4e-6, "node_spacing": 0.5e-6},
        "debris": {
            "n_grains": 3,
            "thickness": 6e-6,
            "mean_diameter": 4e-6,
            "std": 0.5e-6,
            "solid_fraction": 0.3,
        },
    }
    _, _, flat, _ = build_scene(load_scene(small))
    assert not flat.has_profile
    rough = dict(small, workpiece={"amplitude": 0.5e-6, "wavelength": 5e-6})
    _, _, model, _ = build_scene(load_scene(rough))
    assert model.has_profile and model.profile_z.shape == (4 * 32,)
    np.testing.assert_allclose(float(np.max(model.profile_z)), 0.5e-6, rtol=1e-12)
    with pytest.raises(ValueError, match=r"\[workpiece\] amplitude"):
        load_scene(dict(small, workpiece={"amplitude": 1e-6, "wavelength": 5e-6}))
    with pytest.raises(ValueError, match=r"\[workpiece\] wavelength"):
        load_scene(dict(small, workpiece={"amplitude": 0.1e-6, "wavelength": 3e-6}))

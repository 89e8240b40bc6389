"""The scratch test's rigid circular indenter (thesis C.3.2): the tip nodes, the touch height,
the normal contact against the energy balance of a drop, the purely cohesive tangential law."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

from jaxwear._meso.engine.geometry import square_grid_microstructure
from jaxwear._meso.engine.indenter import Indenter, tip_nodes
from jaxwear._meso.engine.model import build_model
from jaxwear._meso.engine.state import initial_state
from jaxwear._meso.engine.step import meso_step

A = 40e-6  # m, side of the one square grain (the x period too)
R = 100e-6  # m, indenter radius (thesis)
K0 = 1e15  # Pa/m, indenter contact stiffness
H = 0.1e-6  # m, tip node spacing


def _scene(load, cohesion=0.0, velocity=1e-3):
    """One square grain held fixed (driven at rest) and the indenter centred over its top at
    x = A / 2, just touching, at rest."""
    micro = square_grid_microstructure(1, 1, A, periodic=False, base=False)
    ind = Indenter(radius=R, load=load, velocity=velocity, mass=1e-4, k0=K0, cohesion=cohesion,
                   spacing=H)
    model = build_model(micro, None, indenter=ind, driven=np.array([True]),
                        driven_velocity=np.zeros((1, 2)), ejection_length=np.inf)
    s = initial_state(model)
    s = eqx.tree_at(lambda s: s.workpiece, s, jnp.array([A / 2, A, 0.0]))
    return model, s


def _run(model, state, n):
    @eqx.filter_jit
    def go(s):
        def body(s, _):
            s, info = meso_step(model, s)
            return s, (s.workpiece[1], info.workpiece_force)

        return jax.lax.scan(body, s, None, length=n)

    return go(state)


def test_tip_nodes_cover_each_contour_once():
    # a 2 x 1 um rectangle at spacing 0.3 um: 4 + 4 + 7 + 7 pieces... each edge cut in
    # ceil(l / h) equal pieces, the tributary lengths adding up to the perimeter
    p = np.array([[-1.0, -0.5], [1.0, -0.5], [1.0, 0.5], [-1.0, 0.5]]) * 1e-6
    body, local, trib = tip_nodes([p], [7], 0.3e-6)
    assert body.tolist() == [7] * (7 + 4 + 7 + 4)
    np.testing.assert_allclose(trib.sum(), 6e-6, rtol=1e-14)
    np.testing.assert_allclose(local[:7, 1], -0.5e-6, rtol=1e-14)  # the bottom edge first
    np.testing.assert_allclose(np.diff(local[:7, 0]), 2e-6 / 7, rtol=1e-12)


def test_touch_height_and_drop_against_the_energy_balance():
    # the indenter released at rest on the flat top of a fixed grain under the load F falls to
    # the depth d of the energy balance F d = sum_i k0 l_i (d - z_i)^2 / 2, z_i the height of the
    # disc above its tip at node i (no damping: mu = Gamma = 0, the plain penalty law); the
    # reference is solved here from the node positions, and the continuous line's closed form
    # d^(3/2) = 15 F / (8 k0 sqrt(2 R)) agrees with it to the node spacing's order
    F = 1e3  # N/m: d = 0.26 um, contact half-width 7.2 um
    model, s0 = _scene(F)
    y_top = A
    # the default start (centre at x = 0, over the grain's corner): the disc just touches, the
    # highest node's height less the disc's rise above its tip there (sqrt(R^2 - dx^2) - R)
    loc = np.asarray(model.tip_local)
    dx0 = loc[:, 0] + A / 2
    dx0 = dx0 - A * np.round(dx0 / A)
    touch_ref = np.max(loc[:, 1] + A / 2 + np.sqrt(R * R - dx0 * dx0) - R)
    touch = float(initial_state(model).workpiece[1])
    np.testing.assert_allclose(touch, touch_ref, rtol=1e-15)
    assert y_top - 2e-11 < touch < y_top  # the top's first node sits h / 2 from the corner
    x = np.asarray(model.tip_local)[:, 0] + A / 2  # node x (the grain's centroid at A / 2)
    top = np.isclose(np.asarray(model.tip_local)[:, 1], A / 2)
    dx = x[top] - A / 2
    z = R - np.sqrt(R * R - dx * dx)
    lt = np.asarray(model.tip_trib)[top]

    def balance(d):
        return np.sum(K0 * lt * np.maximum(d - z, 0.0) ** 2 / 2) - F * d

    d_ref = brentq(balance, 1e-12, 1e-5, xtol=1e-20)
    d_closed = (15 * F / (8 * K0 * np.sqrt(2 * R))) ** (2 / 3)
    np.testing.assert_allclose(d_ref, d_closed, rtol=1e-3)  # spacing 0.1 um against 7 um
    omega = np.sqrt(K0 * 2 * np.sqrt(2 * R * d_ref) / 1e-4)  # the indenter's bounce
    n = int(1.2 * np.pi / omega / float(model.dt))  # past the first trough
    _, (y, _) = _run(model, s0, n)
    d_max = y_top - float(np.min(np.asarray(y)))
    # explicit step: the turning point is resolved to (omega dt)^2 ~ 1e-3 of the bounce
    assert (omega * float(model.dt)) < 0.05
    np.testing.assert_allclose(d_max, d_ref, rtol=3e-3)


def test_purely_cohesive_contact_drags_gamma_times_the_contact_length():
    # mu = 0 (C.3.2.2): sliding at v, each node in contact carries the tangential cap Gamma
    # against its slip (its spring reaches Gamma / k0 = 2e-9 m within a step) and the normal
    # penalty k0 gap (p_cut = 0): the force on the indenter is sum_i (k0 gap_i n_i - Gamma t_i)
    # l_i over the nodes inside the disc, whatever the normal pressure; the contact set and its
    # geometry are computed here from the state. F_x is then -Gamma times the contact length to
    # the contact's half-angle squared (a / R = 0.07)
    gamma, v = 2e6, 5.0
    model, s0 = _scene(1e3, cohesion=gamma, velocity=v)
    s, _ = _run(model, s0, 400)
    wx, wy = float(s.workpiece[0]), float(s.workpiece[1])
    x = np.asarray(model.tip_local)[:, 0] + A / 2
    y = np.asarray(model.tip_local)[:, 1] + A / 2
    dx = (x - wx) - A * np.round((x - wx) / A)
    dy = y - (wy + R)
    dist = np.hypot(dx, dy)
    gap = dist - R
    inside = gap < 0
    assert inside.sum() > 10  # measured 29 nodes: the contact at that point of the bounce
    nx, ny = dx / dist, dy / dist
    tx, ty = -ny, nx
    lt = np.where(inside, np.asarray(model.tip_trib), 0.0)
    fx_ref = np.sum((K0 * gap * nx - gamma * tx) * lt)
    fy_ref = np.sum((K0 * gap * ny - gamma * ty) * lt)
    _, (_, f) = _run(model, s, 1)
    fx, fy = np.asarray(f)[0]
    scale = K0 * np.sum(-gap * lt)  # the normal force: the sums' size, for the rounding
    np.testing.assert_allclose(fx, fx_ref, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(fy, fy_ref, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(fx, -gamma * lt.sum(), rtol=1e-2)
    assert fy > 0  # the matrix pushes the indenter up


def test_indenter_refusals():
    with pytest.raises(ValueError, match="indenter radius"):
        Indenter(radius=-1.0, load=1.0, velocity=1.0, mass=1.0)
    with pytest.raises(ValueError, match="indenter velocity"):
        Indenter(radius=1e-4, load=1.0, velocity=0.0, mass=1.0)
    micro = square_grid_microstructure(1, 1, A, periodic=False, base=False)
    from jaxwear._meso.debris import generate_debris_layer

    lay = generate_debris_layer(2, n_grains=2, length=A, thickness=30e-6, bottom=A + 1e-6)
    with pytest.raises(ValueError, match="^indenter: the scratch test's indenter presses a matrix"):
        build_model(micro, lay, indenter=Indenter(radius=R, load=1.0, velocity=1.0, mass=1.0))


def test_grain_stress_of_a_pressed_column_is_the_load_over_its_width():
    # one square grain bonded to the base, the indenter resting on it under F (load ramped,
    # its bounce damped): at rest the grain carries F through its base bonds, so its
    # Love-Weber stress is s_yy = -F / A (compression) and s_xx, s_xy ~ 0 (the disc's normals
    # lean by at most a / R = 0.07 over the contact, symmetric about the centre)
    import jaxwear as jw
    from jaxwear._meso.engine.indenter import critical_damping
    from jaxwear._meso.engine.model import LawSet
    from jaxwear._meso.engine.scratch import grain_stress, von_mises

    F = 1e3
    micro = square_grid_microstructure(1, 1, A, periodic=False, base=True)
    bond = jw.CZMParams(k0=K0, p_lim=1e12, delta_res=2.5e12 / K0, dD_f_n=0.0)
    ind = Indenter(radius=R, load=F, velocity=1e-3, mass=1e-4, k0=K0, spacing=H, cohesion=0.0,
                   ramp_time=2e-6, damping=critical_damping(1.0, 1e-4, K0 * A))
    model = build_model(micro, None, laws=LawSet(bond=bond), indenter=ind,
                        ejection_length=np.inf, bond_damping_ratio=1.0)
    s = initial_state(model)
    s = eqx.tree_at(lambda s: s.workpiece, s, jnp.array([A / 2, A, 0.0]))
    s, _ = _run(model, s, int(8e-6 / float(model.dt)))
    sig = np.asarray(grain_stress(model, s, 8900.0))[0]
    # the bounce decays as exp(-t / tau): measured -0.99994 F / A at 8 us, -0.9988 at 6 us
    np.testing.assert_allclose(sig[1], -F / A, rtol=1e-3)
    assert abs(sig[0]) < 5e-3 * F / A and abs(sig[2]) < 1e-3 * F / A  # measured 1.4e-3, 2e-6
    np.testing.assert_allclose(von_mises(sig), F / A, rtol=5e-3)


def _scratch_toml(path, **scratch):
    sc = {"passes": 2, "velocity": 200.0, **scratch}
    lines = [
        "[matrix]", "length = 20e-6", "thickness = 6e-6", "node_spacing = 0.5e-6",
        "[debris]", "n_grains = 0",
        "[bond]", "youngs_modulus = 211e9", "k0 = 1e20", "p_lim = 12e9", "p_res = 6e9",
        "dD_f = 0.0", "delta_ratio = 16.666666666666668",
        "[scratch]", *[f"{k} = {v!r}" for k, v in sc.items()],
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.slow
def test_scratch_run_means_and_the_command_line(tmp_path):
    # python -m jaxwear.meso on a small scratch scene (2 passes over 20 um): the files, the
    # per-pass means recomputed from scratch.csv's records by the stated windows (pass 1 from
    # skip_first L, the others whole), the wear depth |h_s - h_1| (C.25), the apparent friction
    # F_t / F_s (C.24), and the experiment's h_r,s - h_r,1 (C.26) from the shipped series
    import json

    from jaxwear import load_scratch_series
    from jaxwear.meso import main

    scene = _scratch_toml(tmp_path / "s.toml")
    out = tmp_path / "run"
    assert main([str(scene), "--out", str(out), "--no-progress"]) == 0
    for f in ("scene.json", "checks.txt", "scratch.csv", "passes.csv", "summary.json",
              "scratch.png", "scratch_passes.png", "scratch_maps.png"):
        assert (out / f).is_file(), f
    rec = np.genfromtxt(out / "scratch.csv", delimiter=",", names=True)
    summ = json.loads((out / "summary.json").read_text())
    L, skip = 20e-6, 0.3
    assert rec["x"].max() <= 2 * L and rec["x"].max() > 2 * L - 0.1 * L
    h = []
    for p, q in enumerate(summ["passes"]):
        sel = (rec["x"] > p * L + (skip * L if p == 0 else 0)) & (rec["x"] <= (p + 1) * L)
        np.testing.assert_allclose(q["mean_depth_m"], rec["depth"][sel].mean(), rtol=1e-12)
        np.testing.assert_allclose(q["mean_friction"], rec["friction"][sel].mean(), rtol=1e-12)
        h.append(q["mean_depth_m"])
    np.testing.assert_allclose([q["wear_depth_m"] for q in summ["passes"]],
                               np.abs(np.array(h) - h[0]), rtol=1e-12, atol=0)
    np.testing.assert_allclose(rec["friction"], rec["tangential_force"] / summ["load_N_per_m"],
                               rtol=1e-12)
    np.testing.assert_allclose(summ["load_N_per_m"], 4.93e5, rtol=2e-3)  # jaxwear's Tab. C-8
    hr = load_scratch_series()["residual_depth"]
    np.testing.assert_allclose(summ["experimental_wear_depth_m"], hr - hr[0], rtol=1e-15)
    assert summ["ok"] and 0.1e-6 < h[0] < 5e-6  # indented under 22 GPa of peak pressure
    # refusals: one line, exit 2, nothing written
    assert main([str(scene), "--out", str(out)]) == 2  # the folder exists
    bad = tmp_path / "bad.toml"
    bad.write_text(scene.read_text().replace("n_grains = 0", "n_grains = 3"))
    assert main([str(bad), "--out", str(tmp_path / "b")]) == 2
    assert not (tmp_path / "b").exists()
    assert main([str(scene), "--out", str(tmp_path / "c"), "--steps", "100"]) == 2
    assert not (tmp_path / "c").exists()


@pytest.mark.slow
def test_window_depths_match_the_loop_and_their_gradient_central_differences():
    # scratch_window_depths against a plain scan of the steps (the same windows' means, to
    # rounding), and its reverse-mode gradient through checkpointed blocks against central
    # differences: the mean depth of a grain bonded to the base under the indenter (elastic:
    # the bonds stay below their peak), d/dF_s and d/d(contact stiffness). The contact set
    # changes with the parameters (a node enters the disc at another step), so the depth is
    # piecewise smooth and central differences across those kinks err by O(h): measured 1.7e-6
    # and 3.8e-6 of dF at relative steps 1e-5 and 1e-4; at 1e-5, 1e-5 is asked
    import jaxwear as jw
    from jaxwear._meso.engine.indenter import critical_damping
    from jaxwear._meso.engine.model import LawSet
    from jaxwear._meso.engine.scratch import scratch_window_depths

    micro = square_grid_microstructure(1, 1, A, periodic=False, base=True)
    bond = jw.CZMParams(k0=K0, p_lim=1e12, delta_res=2.5e12 / K0, dD_f_n=0.0)
    ind = Indenter(radius=R, load=1e3, velocity=1.0, mass=1e-4, k0=K0, spacing=H,
                   cohesion=0.0, ramp_time=1e-6, damping=critical_damping(0.5, 1e-4, K0 * A))
    model = build_model(micro, None, laws=LawSet(bond=bond), indenter=ind,
                        ejection_length=np.inf, bond_damping_ratio=0.5)
    s0 = eqx.tree_at(lambda s: s.workpiece, initial_state(model), jnp.array([A / 2, A, 0.0]))
    windows, nb, blk = ((100, 400), (400, 800)), 20, 40
    h = np.asarray(scratch_window_depths(model, s0, windows, nb, blk))
    _, (y, _) = _run(model, s0, nb * blk)
    d = A - np.asarray(y)
    np.testing.assert_allclose(h, [d[a:b].mean() for a, b in windows], rtol=1e-12)

    def depth(load, k):
        m = eqx.tree_at(lambda m: (m.pressure, m.indenter_law.k0), model, (load / A, k))
        return scratch_window_depths(m, s0, windows, nb, blk)[1]

    f = jax.jit(depth)
    g = jax.jit(jax.grad(depth, argnums=(0, 1)))
    F0, k0 = jnp.asarray(1e3), jnp.asarray(K0)
    gF, gk = (float(x) for x in g(F0, k0))
    hF, hk = 1e-5 * 1e3, 1e-5 * K0
    fdF = (float(f(F0 + hF, k0)) - float(f(F0 - hF, k0))) / (2 * hF)
    fdk = (float(f(F0, k0 + hk)) - float(f(F0, k0 - hk))) / (2 * hk)
    assert fdF > 0 and fdk < 0  # deeper under a larger load, shallower on a stiffer contact
    np.testing.assert_allclose(gF, fdF, rtol=1e-5)
    np.testing.assert_allclose(gk, fdk, rtol=1e-5)

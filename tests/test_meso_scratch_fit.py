"""The cohesive law calibrated against the multi-pass scratch by gradient: the relaxed damage
ratchet, the fit's coordinates, the Jacobian through the scratch against central differences, a
round trip from synthetic wear depths, and ``python -m jaxwear.fit czm``."""

import copy
import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw
from jaxwear._meso.engine.scene import THESIS_SCRATCH, build_scene, load_scene
from jaxwear._meso.engine.scratch_fit import (
    _coordinates,
    fit_scratch_czm,
    scratch_objective,
)
from jaxwear._meso.engine.state import initial_state
from jaxwear.fit import main

# the smallest scratch that wears: the thesis's scratch (Tab. C-9 without fatigue) on a 20 x 6 um
# matrix of 22 grains, nodes every 0.5 um, 3 passes of 2 900 steps, relaxed at T = 0.1
TINY = copy.deepcopy(THESIS_SCRATCH)
TINY["matrix"].update(length=20e-6, thickness=6e-6, node_spacing=0.5e-6)
TINY["scratch"].update(passes=3, deactivation=0.0)
TEMPERATURE = 0.1


def _tiny_objective():
    micro, _, model, info = build_scene(load_scene(TINY))
    model = eqx.tree_at(lambda m: m.relaxation, model, jw.SmoothRelaxation(TEMPERATURE))
    return scratch_objective(model, initial_state(model), 3, block=100)


def _toml(path, scene):
    lines = []
    for sec, kv in scene.items():
        lines.append(f"[{sec}]")
        lines += [f"{k} = {v!r}" for k, v in kv.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_smooth_ratchet_never_creeps_and_stays_below_the_exact_maximum():
    # the relaxed history max: >= the history, <= max(history, candidate), equal to the
    # history when the candidate is not above it (so a bond held at its limit does not creep),
    # candidate - w/2 beyond one width, C1 at both ends of the ramp; the exact one is max
    smooth, exact = jw.SmoothRelaxation(0.05), jw.ExactRelaxation()
    rng = np.random.default_rng(3)
    h, c = rng.uniform(0, 1, 1000), rng.uniform(0, 1, 1000)
    r = np.asarray(smooth.ratchet(h, c, 1.0))
    assert np.all(r >= h) and np.all(r <= np.maximum(h, c) + 1e-15)
    np.testing.assert_array_equal(r[c <= h], h[c <= h])
    far = c > h + 0.05
    np.testing.assert_allclose(r[far], c[far] - 0.025, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.asarray(exact.ratchet(h, c, 1.0)), np.maximum(h, c))
    d = 0.3
    for _ in range(1000):  # a bond held at its limit for 1000 steps
        d = smooth.ratchet(d, jnp.asarray(0.3), 1.0)
    assert float(d) == 0.3
    lse = 0.3
    for _ in range(10):  # the log-sum-exp maximum it replaces adds up to w log 2 a step
        lse = smooth.maximum(lse, 0.3, 1.0)
    assert float(lse) - 0.3 > 2 * 0.05  # 0.12: more than two widths in 10 steps
    g = jax.vmap(jax.grad(lambda c: smooth.ratchet(0.5, c, 1.0)))
    eps = 1e-9
    np.testing.assert_allclose(g(jnp.array([0.5 - eps, 0.5 + eps, 0.55 - eps, 0.55 + eps])),
                               [0.0, 0.0, 1.0, 1.0], atol=1e-6)


def test_fit_coordinates_keep_the_law_softening():
    names, x0 = ("p_lim", "p_res"), np.array([12e9, 6e9])
    to_q = _coordinates(names, x0)
    np.testing.assert_allclose(np.asarray(to_q(jnp.zeros(2))), 0.0, atol=1e-15)
    rng = np.random.default_rng(0)
    for z in rng.normal(0, 5, (200, 2)):
        p = x0 * np.exp(np.asarray(to_q(jnp.asarray(z))))
        assert p[1] < p[0] and p[1] > 0
    with pytest.raises(ValueError, match="p_res = 1.2e\\+10 Pa must be below p_lim"):
        _coordinates(names, np.array([12e9, 12e9]))
    np.testing.assert_array_equal(np.asarray(_coordinates(("p_res",), x0[1:])(jnp.ones(1))), 1.0)


def test_fit_refusals_before_any_run():
    obj = _tiny_objective()
    for kw, words in [
        ({"wear_depth": [1e-7]}, "wear_depth has shape \\(1,\\); the objective's 3 passes"),
        ({"wear_depth": [1e-7, np.nan]}, "must be finite"),
        ({"wear_depth": [1e-7, 2e-7], "sigma": -1e-9}, "sigma"),
        ({"wear_depth": [1e-7, 2e-7], "solver": "adam"}, "solver = 'adam'"),
        ({"wear_depth": [1e-7, 2e-7], "jacobian": "reverse"}, "jacobian = 'reverse'"),
        ({"wear_depth": [1e-7, 2e-7], "friction": [0.3]}, "friction has shape"),
        ({"wear_depth": [1e-7, 2e-7], "bounds": (2.0, 3.0)}, "bounds"),
    ]:
        with pytest.raises(ValueError, match=words):
            fit_scratch_czm(obj, **kw)
    m = obj.model
    with pytest.raises(ValueError, match="n_passes"):
        scratch_objective(m, obj.state, 1)
    with pytest.raises(ValueError, match="names"):
        scratch_objective(m, obj.state, 3, ("p_lim", "delta_res"))
    # a scratch at given strengths: set where the fit sets them, bad names and values refused
    m2 = jw.with_scratch_parameters(m, p_lim=9e9, p_res=3.3e9, cohesion=2e9)
    assert (float(m2.laws.bond.p_lim), float(m2.laws.bond.p_res),
            float(m2.indenter_law.gamma)) == (9e9, 3.3e9, 2e9)
    assert float(m.laws.bond.p_lim) == 12e9  # the model given is not changed
    with pytest.raises(ValueError, match="delta_res: the scratch's parameters are"):
        jw.with_scratch_parameters(m, delta_res=1e-9)
    with pytest.raises(ValueError, match="p_res"):
        jw.with_scratch_parameters(m, p_res=-1.0)
    # the windows tile the passes: pass 1 from 0.3 L, the others whole
    n = float(m.length) / (float(m.velocity) * float(m.dt))
    (a1, b1), (a2, b2), (a3, b3) = obj.windows
    assert a1 == round(0.3 * n) and b1 == a2 == round(n) and b2 == a3 == round(2 * n)
    assert b3 == round(3 * n) <= obj.steps < b3 + obj.block


BAD_CZM = {
    "no depth column": ("pass,depth\n1,0\n2,0.2\n3,0.4\n", "missing column 'wear_depth_um' or"),
    "both columns": ("pass,wear_depth_um,residual_depth_um\n2,0.2,3\n3,0.4,3\n",
                     "give one of the columns"),
    "residual not from 1": ("pass,residual_depth_um\n2,3.1\n3,3.4\n", "must be 1, 2, ..., n"),
    "wear gap": ("pass,wear_depth_um\n2,0.2\n4,0.4\n", "must be 2, 3, ..., n"),
    "wear at pass 1": ("pass,wear_depth_um\n1,0.1\n2,0.2\n", "pass 1's wear depth is 0"),
    "one pass": ("pass,residual_depth_um\n1,3.1\n", "needs a second pass"),
    "friction rows": ("pass,wear_depth_um,friction\n2,0.2,0.3\n3,0.4,0.3\n",
                      "one value per pass 1..3"),
    "fractional pass": ("pass,wear_depth_um\n2.5,0.2\n", "whole pass numbers"),
}


@pytest.mark.parametrize("case", list(BAD_CZM))
def test_czm_command_refuses_bad_files_with_one_line(tmp_path, capsys, case):
    text, words = BAD_CZM[case]
    inp = tmp_path / "bad.csv"
    inp.write_text(text)
    assert main(["czm", str(inp)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


def test_czm_command_refuses_bad_options_and_scenes(tmp_path, capsys):
    inp = tmp_path / "w.csv"
    inp.write_text("pass,wear_depth_um\n2,0.2\n3,0.4\n")
    wear_scene = _toml(tmp_path / "wear.toml", {"scratch": {"passes": 0}})
    for argv, words in [
        (["--params", "p_lim,delta_res"], "--params p_lim,delta_res: each must be one of"),
        (["--scene", str(tmp_path / "none.toml")], "no such file"),
        (["--scene", str(wear_scene)], "not a scratch scene"),
        (["--temperature", "0"], "argument --temperature"),
        (["--fd-step", "0.7"], "--fd-step 0.7: the step must be in (0, 0.5]"),
        (["--jacobian", "central", "--solver", "lbfgs"], "--jacobian central applies to"),
        (["--jacobian", "backward"], "argument --jacobian"),
    ]:
        assert main(["czm", str(inp), *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.csv", "wear.toml"]


@pytest.mark.slow
def test_jacobian_through_the_scratch_against_central_differences():
    # forward-mode Jacobian of the wear depths (h2 - h1, h3 - h1) in log p_lim, log p_res at
    # Tab. C-9's strengths, against central differences of the same runs at relative steps
    # 3e-3 and 1e-3. Measured: the p_res column agrees to 1.4 % and 2.8 %; the p_lim column is
    # a tenth of it and noisy (6.5e-9 m against 9.5e-9 and 6.1e-9 m): p_lim is the weakly
    # identified one, as in the thesis (C.3.3.3)
    obj = _tiny_objective()
    f = eqx.filter_jit(lambda q: obj(q)[0])
    J = np.asarray(eqx.filter_jit(jax.jacfwd(lambda q: obj(q)[0]))(jnp.zeros(2)))
    w = np.asarray(f(jnp.zeros(2)))
    assert 1e-7 < w[0] < w[1] < 5e-7  # the matrix wears under 22 GPa of peak pressure
    scale = np.max(np.abs(J[:, 1]))
    for h in (3e-3, 1e-3):
        fd = np.stack([(np.asarray(f(jnp.asarray(e))) - np.asarray(f(jnp.asarray(-e)))) / (2 * h)
                       for e in (np.array([h, 0.0]), np.array([0.0, h]))], 1)
        np.testing.assert_allclose(J[:, 1], fd[:, 1], rtol=0.05)
        np.testing.assert_allclose(J[:, 0], fd[:, 0], atol=0.05 * scale)
    assert np.all(J[:, 1] < 0) and np.all(np.abs(J[:, 0]) < 0.2 * np.abs(J[:, 1]))


@pytest.mark.slow
def test_round_trip_and_the_command_line(tmp_path):
    # wear depths made by the tiny scratch at (p_lim, p_res) = (10.8, 5.0) GPa, written as a
    # czm file and fitted by `python -m jaxwear.fit czm` from Tab. C-9's (12, 6) GPa on the
    # same scene: the fit matches the depths and finds p_res (the identified strength). The LM
    # stops where the pathwise Jacobian no longer gives a descent (the runs are rough at 1e-5 of
    # the parameters): measured, depths within 1 % and 3.3 %, p_res within 2.6 % and 5.3 % on
    # two paths (with and without the trust radius); asked: 5 % and 10 %
    obj = _tiny_objective()
    truth = np.array([10.8e9, 5.0e9])
    w = np.asarray(eqx.filter_jit(lambda q: obj(q)[0])(jnp.log(truth / np.asarray(obj.x0))))
    inp = tmp_path / "synthetic.csv"
    inp.write_text("pass,wear_depth_um\n" + "".join(
        f"{k + 2},{float(x) * 1e6!r}\n" for k, x in enumerate(w)))
    scene = _toml(tmp_path / "tiny.toml", {**TINY, "scratch": {"passes": 3, "deactivation": 0.0}})
    out = tmp_path / "fit"
    assert main(["czm", str(inp), "--scene", str(scene), "--out", str(out),
                 "--temperature", str(TEMPERATURE), "--max-steps", "8"]) == 0
    fit = json.loads((out / "fit.json").read_text())
    assert (out / "fit.png").is_file()
    np.testing.assert_allclose(fit["wear_depth_m"]["model"], w, rtol=0.05)
    np.testing.assert_allclose(fit["params"]["p_res"], truth[1], rtol=0.1)
    assert fit["params"]["p_res"] < fit["params"]["p_lim"]
    assert fit["scratch_runs"]["forward"] >= 2 and fit["gradient_check"]["step"] == 1e-2
    assert fit["deactivation"] == "off" and fit["n_grains"] == 22


def test_smooth_deactivation_weights_a_grains_forces_by_its_displacement():
    # one square grain bonded to the base under the indenter, lifted by dy: with the smooth
    # deactivation every force on it (bond and indenter) is the removal-free force times
    # sigmoid((l_de - |dy|) / w), the indenter's reaction with it and its grain stress, and no
    # grain is removed
    from jaxwear._meso.engine.geometry import square_grid_microstructure
    from jaxwear._meso.engine.indenter import Indenter
    from jaxwear._meso.engine.model import LawSet, build_model
    from jaxwear._meso.engine.scratch import grain_stress
    from jaxwear._meso.engine.scratch_fit import smooth_deactivation
    from jaxwear._meso.engine.step import forces, meso_step

    a, k0, l_de, w = 40e-6, 1e15, 1e-6, 0.2e-6
    micro = square_grid_microstructure(1, 1, a, periodic=False, base=True)
    bond = jw.CZMParams(k0=k0, p_lim=1e12, delta_res=2.5e12 / k0, dD_f_n=0.0)
    ind = Indenter(radius=100e-6, load=1e3, velocity=1.0, mass=1e-4, k0=k0, spacing=0.1e-6)
    hard = build_model(micro, None, laws=LawSet(bond=bond), indenter=ind, ejection_length=l_de,
                       ejection_vertical=True)
    soft = smooth_deactivation(hard, w)
    with pytest.raises(ValueError, match="width"):
        smooth_deactivation(hard, 0.0)
    for dy in (0.0, 0.5e-6, 1e-6, 1.4e-6):
        s = initial_state(hard)
        s = eqx.tree_at(lambda s: (s.position, s.workpiece), s,
                        (s.position.at[0, 1].add(dy), jnp.array([a / 2, a + dy - 20e-9, 0.0])))
        Fh, Th, wph, *_ = forces(hard, s, s.nlist, s.contacts)
        Fs, Ts, wps, *_ = forces(soft, s, s.nlist, s.contacts)
        alpha = 1.0 / (1.0 + np.exp(-(l_de - np.hypot(dy, 1e-3 * w)) / w))
        assert abs(float(Fh[0, 1])) > 0 and abs(float(wph[1])) > 0
        np.testing.assert_allclose(np.asarray(Fs), alpha * np.asarray(Fh), rtol=1e-12,
                                   atol=1e-30)
        np.testing.assert_allclose(np.asarray(wps), alpha * np.asarray(wph), rtol=1e-12)
        # its Love-Weber stress too: the forces it is computed from act with the weight
        sh, ss = (np.asarray(grain_stress(m, s, 8900.0)) for m in (hard, soft))
        assert np.max(np.abs(sh)) > 0
        np.testing.assert_allclose(ss, alpha * sh, rtol=1e-12, atol=1e-30)
        assert bool(meso_step(soft, s)[0].active[0])
    s = initial_state(hard)
    s = eqx.tree_at(lambda s: s.position, s, s.position.at[0, 1].add(1.4e-6))
    bonds = eqx.tree_at(lambda b: b.damage, s.bonds, jnp.ones_like(s.bonds.damage))
    s = eqx.tree_at(lambda s: s.bonds, s, bonds)
    assert not bool(meso_step(hard, s)[0].active[0])  # removed at l_de without it


def test_shipped_calibration_is_tied_to_the_scene_jaxwear_builds():
    # jaxwear/data/scratch_czm_calibration.json (section 8 of the report, notebook 04) was fitted
    # on CALIBRATION_SCRATCH's microstructures: a change of that scene (or of its defaults) must
    # come with a new calibration, not leave the report drawing a stale one
    from jaxwear._calibration.data import data_dir
    from jaxwear._meso.engine.scene import CALIBRATION_SCRATCH, scene_digest

    cal = json.loads((data_dir() / "scratch_czm_calibration.json").read_text())
    assert len(cal["fits"]) >= 3 and len({f["seed"] for f in cal["fits"]}) == len(cal["fits"])
    for f in cal["fits"]:
        sc = copy.deepcopy(CALIBRATION_SCRATCH)
        sc["scratch"].update(passes=cal["passes"], deactivation=cal["deactivation_d_m"])
        sc["scene"] = {"seed": f["seed"]}
        assert scene_digest(load_scene(sc)) == f["scene_digest"], f["seed"]
        assert 0 < f["p_res"] < cal["p_lim"]
    # its targets are the experiment's C.26 depths of the shipped series, its interval the
    # Student t of the seeds' p_res
    h = jw.load_scratch_series()["residual_depth"]
    np.testing.assert_allclose(cal["target_wear_m"], h[1:cal["passes"]] - h[0], rtol=1e-12)
    p = np.array([f["p_res"] for f in cal["fits"]])
    import scipy.stats

    half = scipy.stats.t.ppf(0.975, p.size - 1) * p.std(ddof=1) / np.sqrt(p.size)
    np.testing.assert_allclose(cal["seeds"]["p_res_interval"], [p.mean() - half, p.mean() + half],
                               rtol=1e-12)

"""python -m jaxwear.meso: a scene from a TOML file; bad input: exit 2, nothing written."""

import json
import os

import numpy as np
import pytest

from jaxwear._meso.engine.scene import load_scene
from jaxwear.meso import main


def _write(path, text):
    path.write_text(text)
    return os.fspath(path)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("[matrix]\nlength = -1e-6\n", "[matrix] length"),
        ("[bond]\np_lim = 0\n", "[bond] p_lim"),
        ("[scene]\nsteps = 100\nsave_every = 30\n", "multiple"),
        ("[loadin]\npressure = 1\n", "unknown section"),
        ("[loading]\npresure = 1\n", "unknown key"),
        ("[friction]\nzeta = 0\n", "[friction] zeta"),
        ("[scene\n", "not valid TOML"),
    ],
)
def test_bad_scene_exits_2_and_writes_nothing(tmp_path, capsys, text, needle):
    scene = _write(tmp_path / "s.toml", text)
    assert main([scene]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert sorted(os.listdir(tmp_path)) == ["s.toml"]


def test_existing_output_folder_is_never_written(tmp_path, capsys):
    scene = _write(tmp_path / "s.toml", "")
    (tmp_path / "s_meso").mkdir()
    (tmp_path / "s_meso" / "mine.txt").write_text("keep")
    assert main([scene]) == 2
    assert "exists" in capsys.readouterr().err
    assert os.listdir(tmp_path / "s_meso") == ["mine.txt"]


@pytest.mark.slow  # 30 s: scene generation and two compilations
def test_scene_runs_and_writes_its_outputs(tmp_path):
    # a tiny scene, end to end (the CLI's main, as `python -m jaxwear.meso` calls it); then
    # restarted from its checkpoint for as many steps again
    scene = _write(
        tmp_path / "s.toml",
        "[scene]\nsteps = 200\nsave_every = 100\n[matrix]\nlength = 20e-6\n"
        "thickness = 4e-6\nks_tolerance = 0.2\nnode_spacing = 0.5e-6\n[debris]\nn_grains = 3\n"
        "thickness = 6e-6\nmean_diameter = 4e-6\nstd = 1e-6\nn_nodes = 32\ncutoff = 8\n"
        "solid_fraction = 0.4\n",
    )
    assert main([scene, "--no-progress", "--vtk"]) == 0
    out = tmp_path / "s_meso"
    for f in (
        "checks.txt",
        "history.csv",
        "summary.json",
        "wear.png",
        "frames.png",
        "checkpoint.npz",
        "trajectory.npz",
        "damage_depth.csv",
        "damage_depth.png",
    ):
        assert (out / f).is_file()
    s = json.loads((out / "summary.json").read_text())
    assert s["ok"] and s["steps"] == 200
    # the bond law's stiffnesses: Tab. C-5's interface in series with the grains' spring
    assert s["k0_Pa_per_m"] == 1e18
    np.testing.assert_allclose(
        1.0 / s["k_s_Pa_per_m"], 1.0 / s["k0_Pa_per_m"] + 1.0 / s["k_e_Pa_per_m"], rtol=1e-12
    )
    hist = np.loadtxt(out / "history.csv", delimiter=",", skiprows=1)
    assert hist.shape == (3, 11)
    # frames at t = 0, 100 dt, 200 dt (dt added step by step: rounding ~1e-16 per step)
    np.testing.assert_allclose(hist[:, 0], [0.0, 100 * s["dt_s"], 200 * s["dt_s"]], rtol=1e-13)
    assert "inertial number" in (out / "checks.txt").read_text()
    traj = np.load(out / "trajectory.npz")
    assert traj["position"].shape[0] == 2 and traj["damage"].shape[0] == 2
    # the history's ejected fraction is that of the trajectory's activity mask
    n = s["n_grains"]
    np.testing.assert_array_equal(hist[1:, 4], (~traj["active"][:, :n]).sum(1) / n)
    # the damage's depth profile: 10 bins a frame (t = 0 included), each frame's mean over the
    # pairs equal to the trajectory's damage binned by the pairs' initial depth
    dd = np.loadtxt(out / "damage_depth.csv", delimiter=",", skiprows=1)
    assert dd.shape == (3 * 10, 6)
    np.testing.assert_allclose(dd[::10, 0], hist[:, 0], rtol=1e-15)
    np.testing.assert_array_equal(dd[:10, 2], 0.0)
    from jaxwear._meso.engine.outputs import damage_depth_profile
    from jaxwear._meso.engine.scene import build_scene, load_scene

    micro, _, model, _ = build_scene(load_scene(scene))
    p = damage_depth_profile(micro, model, traj["damage"][-1], traj["active"][-1])
    np.testing.assert_allclose(dd[-10:, 2], p.mean_damage, rtol=1e-14)
    np.testing.assert_allclose(dd[-10:, 4], p.broken_fraction, rtol=1e-14)
    # continued in the same folder to step 400: two more frames, the first three unchanged
    assert main([scene, "--restart", os.fspath(out), "--steps", "400", "--no-progress"]) == 0
    s2 = json.loads((out / "summary.json").read_text())
    assert s2["steps"] == 400 and s2["resumed_from_step"] == 200
    hist2 = np.loadtxt(out / "history.csv", delimiter=",", skiprows=1)
    assert hist2.shape == (5, 11)
    np.testing.assert_array_equal(hist2[:3], hist)
    # ParaView: the collection lists the five frames (t = 0 included), three kinds each, at the
    # history's times, and the grain files hold every grain
    import xml.etree.ElementTree as ET

    import meshio

    sets = ET.parse(out / "vtk" / "frames.pvd").getroot().find("Collection").findall("DataSet")
    assert len(sets) == 15
    np.testing.assert_array_equal([float(d.get("timestep")) for d in sets[::3]], hist2[:, 0])
    g = meshio.read(out / "vtk" / sets[-3].get("file"))
    assert sum(len(c.data) for c in g.cells) == s2["n_grains"]


@pytest.mark.filterwarnings("ignore:generate_debris_layer placed")
def test_scene_values_reach_the_model_and_its_checks():
    # non-default loading, densities and mass scaling: the model carries them, and the C.1.1.4
    # checks equal their closed forms computed here from the scene's values (C.8, C.9)
    from jaxwear._meso.engine.scene import build_scene

    sc = {
        "matrix": {"length": 20e-6, "thickness": 4e-6, "node_spacing": 0.5e-6, "density": 7000.0},
        "debris": {
            "n_grains": 3,
            "thickness": 6e-6,
            "mean_diameter": 4e-6,
            "std": 0.5e-6,
            "solid_fraction": 0.3,
            "density": 40.0,
        },
        "loading": {"pressure": 5e6, "velocity": 20.0},
        "numerics": {"mass_scale": 4.0},
    }
    micro, debris, model, info = build_scene(load_scene(sc))
    c = info["checks"]
    assert float(model.pressure) == 5e6 and float(model.velocity) == 20.0
    gdot = 20.0 / 6e-6
    np.testing.assert_allclose(c.shear_rate, gdot, rtol=1e-15)
    dd = float(np.mean(np.asarray(debris.diameter)))
    np.testing.assert_allclose(c.inertial_number, gdot * dd / np.sqrt(5e6 / (40.0 * 4)), rtol=1e-14)
    np.testing.assert_allclose(c.matrix_density, 7000.0 * 4, rtol=1e-15)
    np.testing.assert_allclose(
        c.velocity_ratio, 20.0 / np.sqrt(c.youngs_modulus / (7000.0 * 4)), rtol=1e-14
    )
    # default workpiece mass: ten times the debris layer's, mass scaling included
    wm = 10 * 40.0 * float(np.sum(np.asarray(debris.area))) * 4.0
    np.testing.assert_allclose(float(model.workpiece_mass), wm, rtol=1e-14)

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
    assert main([scene, "--no-progress"]) == 0
    out = tmp_path / "s_meso"
    for f in (
        "checks.txt",
        "history.csv",
        "summary.json",
        "wear.png",
        "frames.png",
        "checkpoint.npz",
        "trajectory.npz",
    ):
        assert (out / f).is_file()
    s = json.loads((out / "summary.json").read_text())
    assert s["ok"] and s["steps"] == 200
    hist = np.loadtxt(out / "history.csv", delimiter=",", skiprows=1)
    assert hist.shape == (3, 10) and hist[0, 1] == 0.0
    assert "inertial number" in (out / "checks.txt").read_text()
    traj = np.load(out / "trajectory.npz")
    assert traj["position"].shape[0] == 2 and traj["damage"].shape[0] == 2
    assert (
        main(
            [
                scene,
                "--out",
                os.fspath(tmp_path / "more"),
                "--restart",
                os.fspath(out / "checkpoint.npz"),
                "--no-progress",
            ]
        )
        == 0
    )
    s2 = json.loads((tmp_path / "more" / "summary.json").read_text())
    assert s2["steps"] == 400


def test_defaults_are_complete():
    cfg = load_scene({})
    assert cfg["loading"]["pressure"] == 3.4e6 and cfg["loading"]["velocity"] == 50.0

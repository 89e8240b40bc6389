"""python -m jaxwear.meso: runs that survive interruption, and one-line refusals of what cannot run.

The refusals are checked before any scene is built (fast); the interruption test runs a tiny
scene three times in one process (the compiled chunk is shared): uninterrupted, killed at a
random chunk, and resumed.
"""

import json
import os

import numpy as np
import pytest

from jaxwear._meso.engine import run as run_mod
from jaxwear._meso.engine import runfolder as rf
from jaxwear._meso.engine.scene import load_scene, scene_digest
from jaxwear.meso import main

TINY = (
    "[scene]\nsteps = 200\nsave_every = 50\n[matrix]\nlength = 20e-6\n"
    "thickness = 4e-6\nks_tolerance = 0.2\nnode_spacing = 0.5e-6\n[debris]\nn_grains = 3\n"
    "thickness = 6e-6\nmean_diameter = 4e-6\nstd = 1e-6\nn_nodes = 32\ncutoff = 8\n"
    "solid_fraction = 0.4\n"
)


def _write(path, text):
    path.write_text(text)
    return os.fspath(path)


def _one_line_error(capsys, needle):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert needle in err, err
    return err


def _fake_run(tmp_path, text=TINY, step=100):
    """A run folder as an interrupted run leaves it (manifest, a checkpoint at `step`), without
    running anything: the refusals come before the scene is built."""
    scene = _write(tmp_path / "s.toml", text)
    cfg = load_scene(scene)
    out = tmp_path / "s_meso"
    out.mkdir()
    rf.write_manifest(os.fspath(out), cfg.values, scene_digest(cfg), scene, False)
    ck = out / "checkpoint.npz"
    np.savez(
        ck,
        np.zeros(3),
        format=np.array(run_mod.CHECKPOINT_FORMAT),
        scene_digest=np.array(scene_digest(cfg)),
        step=np.array(step),
    )
    return scene, out, ck


@pytest.mark.parametrize("damage", ["empty", "truncated", "garbage"])
def test_unreadable_checkpoint_is_refused_in_one_line(tmp_path, capsys, damage):
    scene, out, ck = _fake_run(tmp_path)
    raw = ck.read_bytes()
    ck.write_bytes({"empty": b"", "truncated": raw[: len(raw) // 2], "garbage": b"x" * 99}[damage])
    before = sorted(os.listdir(out))
    assert main([scene, "--restart", os.fspath(out), "--no-progress"]) == 2
    _one_line_error(capsys, f"checkpoint {ck} is not readable")
    assert sorted(os.listdir(out)) == before


def test_checkpoint_of_another_scene_is_refused(tmp_path, capsys):
    # same shapes, other pressure: the run folder's scene names the value that differs
    scene, out, ck = _fake_run(tmp_path)
    other = _write(tmp_path / "s.toml", TINY + "[loading]\npressure = 5e6\n")
    assert main([other, "--restart", os.fspath(out)]) == 2
    _one_line_error(capsys, "[loading] pressure: 3400000.0 -> 5000000.0")
    # a checkpoint carrying another scene's digest, in a folder whose manifest matches
    (tmp_path / "b").mkdir()
    scene2, _, ck2 = _fake_run(tmp_path / "b")
    with np.load(ck2) as z:
        d = dict(z)
    d["scene_digest"] = np.array("0" * 64)
    np.savez(ck2, **d)
    assert main([scene2, "--restart", os.fspath(ck2)]) == 2
    _one_line_error(capsys, f"checkpoint {ck2} belongs to another scene")


def test_restart_of_a_finished_run_without_steps_is_refused(tmp_path, capsys):
    scene, out, _ = _fake_run(tmp_path, step=200)
    assert main([scene, "--restart", os.fspath(out)]) == 2
    _one_line_error(capsys, "is at step 200, its end ([scene] steps = 200): pass --steps N > 200")
    assert main([scene, "--restart", os.fspath(tmp_path / "nowhere")]) == 2
    _one_line_error(capsys, "no such run folder")
    assert main([scene, "--restart", os.fspath(tmp_path)]) == 2
    _one_line_error(capsys, "is not the folder of a jaxwear.meso run")


@pytest.mark.parametrize(
    "text, needle",
    [
        ("[scene]\nsteps = 250.5\nsave_every = 50\n", "[scene] steps = 250.5 must be a whole"),
        ("[debris]\nn_grains = 2.5\n", "[debris] n_grains = 2.5 must be a whole"),
        ("[numerics]\ncapacity = 24.2\n", "[numerics] capacity = 24.2 must be a whole"),
        ("[numerics]\ndt_safety = 1.0\n", "[numerics] dt_safety = 1.0 is out of range"),
        ("[numerics]\ndt_safety = 1.5\n", "valid range is (0, 1)"),
    ],
)
def test_non_integer_counts_and_unstable_steps_are_refused(tmp_path, capsys, text, needle):
    scene = _write(tmp_path / "s.toml", text)
    assert main([scene]) == 2
    _one_line_error(capsys, needle)
    assert sorted(os.listdir(tmp_path)) == ["s.toml"]


def test_whole_float_counts_are_accepted():
    cfg = load_scene({"scene": {"steps": 1e4, "save_every": 5e2}})
    assert cfg["scene"]["steps"] == 10000 and isinstance(cfg["scene"]["steps"], int)


@pytest.mark.parametrize(
    "old, new, needle",
    [
        # the layer's bottom 0.5 um inside the matrix: debris nodes inside matrix grains
        ("[debris]\n", "[debris]\ngap = -0.5e-6\n", "bodies overlap at t = 0: debris grain"),
        # 8 um grains in a 2 um layer: nothing fits (the generator warns and places none)
        (
            "thickness = 6e-6\nmean_diameter = 4e-6",
            "thickness = 2e-6\nmean_diameter = 8e-6",
            "[debris] the packing placed no grain of n_grains = 3",
        ),
    ],
)
@pytest.mark.filterwarnings("ignore:generate_debris_layer placed")
def test_overlap_and_empty_packing_are_refused(tmp_path, capsys, old, new, needle):
    assert old in TINY
    scene = _write(tmp_path / "s.toml", TINY.replace(old, new))
    assert main([scene, "--no-progress"]) == 2
    _one_line_error(capsys, needle)
    assert sorted(os.listdir(tmp_path)) == ["s.toml"]


def _outputs(out):
    hist = np.loadtxt(out / "history.csv", delimiter=",", skiprows=1)
    with np.load(out / "trajectory.npz") as z:
        traj = {k: z[k] for k in z.files}
    summary = json.loads((out / "summary.json").read_text())
    frames = sorted(os.listdir(out / "frames"))
    return hist, traj, summary, frames


@pytest.mark.slow  # 60-120 s on a loaded machine: one compilation, five runs of a tiny scene
def test_interrupted_run_resumes_to_the_uninterrupted_outputs(tmp_path, monkeypatch):
    # the uninterrupted run; then the same scene killed at a random chunk, twice: a
    # KeyboardInterrupt raised where the process would die, just after a checkpoint is written,
    # or after a chunk's frame and history but before its checkpoint; each resumed into its
    # own folder and compared with the uninterrupted run
    scene = _write(tmp_path / "s.toml", TINY)
    assert main([scene, "--out", os.fspath(tmp_path / "full"), "--no-progress", "--vtk"]) == 0
    h1, t1, s1, f1 = _outputs(tmp_path / "full")
    real = run_mod.save_checkpoint
    rng = np.random.default_rng(18)
    for when in ("after_checkpoint", "before_checkpoint"):
        k = int(rng.integers(2, 4))  # the chunk (of 4) at which the run dies
        calls = []

        def dying(path, state, k=k, when=when, calls=calls, **kw):
            calls.append(int(state.step))
            # call 1 writes initial.npz; call c + 1 the checkpoint of chunk c
            if len(calls) == k + 1 and when == "before_checkpoint":
                raise KeyboardInterrupt
            real(path, state, **kw)
            if len(calls) == k + 1:
                raise KeyboardInterrupt

        monkeypatch.setattr(run_mod, "save_checkpoint", dying)
        cut = tmp_path / when
        assert main([scene, "--out", os.fspath(cut), "--no-progress", "--vtk"]) == 130
        monkeypatch.setattr(run_mod, "save_checkpoint", real)
        done = k * 50 if when == "after_checkpoint" else (k - 1) * 50
        # nothing lost: every finished chunk's frame and history row are there
        assert len(rf.saved_frame_steps(os.fspath(cut))) == k
        part = np.loadtxt(cut / "history.csv", delimiter=",", skiprows=1)
        np.testing.assert_array_equal(part, h1[: k + 1])
        assert main([scene, "--restart", os.fspath(cut), "--no-progress"]) == 0
        h2, t2, s2, f2 = _outputs(cut)
        assert f1 == f2
        # the same compiled chunk on the same states: equal bits (the history and summary are
        # computed from equal frames and the same initial surface, stored in initial.npz)
        np.testing.assert_array_equal(h1, h2)
        assert t1.keys() == t2.keys()
        for key in t1:
            np.testing.assert_array_equal(t1[key], t2[key])
        for key in ("steps", "time_s", "wear_level_m", "damage_level_m", "n_grains", "dt_s"):
            assert s1[key] == s2[key], key
        assert s2["steady_wear_rate_fit"] == s1["steady_wear_rate_fit"]
        assert s2["resumed_from_step"] == done and s1["resumed_from_step"] is None
        # the ParaView files: the same collection and the same frames (--vtk kept from the run)
        pvd = (tmp_path / "full" / "vtk" / "frames.pvd").read_text()
        assert (cut / "vtk" / "frames.pvd").read_text() == pvd
        assert sorted(os.listdir(cut / "vtk")) == sorted(os.listdir(tmp_path / "full" / "vtk"))
    # the levels are measured from the initial surface (initial.npz), not from the checkpoint:
    # the last surface level is the full run's settlement, not 0
    assert s2["wear_level_m"] == h1[-1, 1] and s2["surface_level_m"] == h1[-1, 10]


@pytest.mark.slow  # builds the scene and its initial state (a neighbour-list compilation)
def test_run_killed_before_its_first_checkpoint_restarts_from_t0(tmp_path, capsys):
    # no checkpoint.npz yet: --restart DIR starts from the folder's initial.npz (here a fake
    # one of 1 array, which the scene's state then refuses: the path taken is the one named)
    scene, out, ck = _fake_run(tmp_path, step=0)
    os.replace(ck, out / "initial.npz")
    assert main([scene, "--restart", os.fspath(out), "--no-progress"]) == 2
    _one_line_error(capsys, f"checkpoint {out / 'initial.npz'} does not match this scene (1 arrays")

"""Command line: run a mesoscale wear scene from a TOML file.

    python -m jaxwear.meso SCENE.toml [--out DIR] [--steps N] [--restart DIR] [--vtk]
                                      [--no-progress]

Writes into a new folder (default ``SCENE_meso/`` beside the file; an existing folder is never
written into, except by ``--restart`` into the run's own folder):

- ``scene.json`` (the resolved scene and its digest), ``checks.txt`` (the C.1.1.4
  numerical-acceleration checks), ``initial.npz`` (the state at t = 0), written first;
- after every chunk of ``[scene] save_every`` steps: ``frames/NNNNNNNNN.npz`` (the frame at step
  N), ``history.csv`` (t, z_w, z_d, Q_d, Q_w, Ra, Rq, Rsk, Rku, work per unit depth, z_s; SI;
  rewritten atomically; the levels are defined in ``jaxwear._meso.engine.outputs``), the
  ``vtk/`` frames with ``--vtk``, then ``checkpoint.npz`` (the state, tied to the scene by its
  digest);
- at the end: ``trajectory.npz`` (body poses, ejection mask, bond damage and workpiece at every
  saved frame), ``summary.json``, ``wear.png`` (levels, counts, roughness), ``frames.png``
  (damage maps), ``damage_depth.csv`` / ``.png`` (bond damage against depth below the initial
  surface at every saved frame, :func:`jaxwear.damage_depth_profile`), and with ``--vtk``
  ``vtk/frames.pvd`` (the ParaView collection of the frames).

An interrupted run (Ctrl-C, a kill, a crash) keeps every chunk it finished; ``--restart DIR``
(or DIR/checkpoint.npz) continues it in DIR to ``[scene] steps`` (``--steps N``: to step N, the
run's new end), with the same scene file (any other value is refused), and reports from the
initial surface: its outputs equal those of the uninterrupted run. Bad input: a one-line
message on stderr, exit code 2, nothing written.

A scratch scene (``[scratch] passes > 0``, thesis C.3.2; no debris) runs the indenter's passes
in one go and writes ``scene.json``, ``checks.txt``, ``scratch.csv`` (per record: x, pass,
indentation depth, apparent friction, tangential and normal force; SI), ``passes.csv`` (per
pass: mean depth, mean friction, wear depth C.25, the experiment's C.26), ``summary.json``,
``scratch.png`` (depth and friction along x, as Fig. C-38), ``scratch_passes.png`` (as Fig.
C-39) and ``scratch_maps.png`` (damage and von Mises stress after each pass, as Fig. C-41);
``--restart`` and ``--steps`` do not apply.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

__all__ = ["main"]

_COLUMNS = [
    "time",
    "wear_level",
    "damage_level",
    "damaged_fraction",
    "ejected_fraction",
    "ra",
    "rq",
    "rsk",
    "rku",
    "work",
    "surface_level",
]


def _fail(msg: str) -> int:
    print(f"jaxwear.meso: error: {msg}", file=sys.stderr)
    return 2


def _parser():
    ap = argparse.ArgumentParser(
        prog="python -m jaxwear.meso",
        description="Run a mesoscale wear scene (TOML, SI units) into a folder of its own; "
        "an interrupted run continues with --restart.",
        epilog="Writes scene.json, checks.txt, initial.npz; after every chunk frames/N.npz, "
        "history.csv, checkpoint.npz (and vtk/ with --vtk); at the end trajectory.npz, "
        "summary.json, wear.png, frames.png. Exit codes: 0 done, 1 stopped by a failure (its "
        "result code in summary.json), 2 bad input (one line on stderr, nothing written), "
        "130 interrupted (every finished chunk kept: go on with --restart).",
    )
    ap.add_argument("scene", help="scene file (.toml)")
    ap.add_argument("--out", help="output folder (must not exist; default SCENE_meso)")
    ap.add_argument(
        "--steps",
        type=int,
        help="the run's total number of steps (overrides [scene] steps; a multiple of "
        "[scene] save_every)",
    )
    ap.add_argument(
        "--restart",
        metavar="DIR",
        help="continue the run in DIR (or DIR/checkpoint.npz) of this same scene, in DIR, to "
        "[scene] steps or --steps",
    )
    ap.add_argument(
        "--vtk",
        action="store_true",
        help="also write the frames for ParaView: vtk/*.vtu and the collection vtk/frames.pvd",
    )
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    return ap


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if not os.path.isfile(args.scene):
        return _fail(f"scene file {args.scene} does not exist")
    try:
        from ._meso.engine.scene import _validate, load_scene, scene_digest

        cfg = load_scene(args.scene)
        if args.steps is not None:
            cfg.values["scene"]["steps"] = args.steps
            _validate(cfg.values)
    except ValueError as e:
        return _fail(str(e).splitlines()[0])
    from ._meso.engine import runfolder as rf
    from ._meso.engine.run import read_checkpoint

    digest = scene_digest(cfg)
    if cfg["scratch"]["passes"] > 0:
        return _scratch(args, cfg, digest)
    total = int(cfg["scene"]["steps"])
    every = int(cfg["scene"]["save_every"])
    resume = args.restart is not None
    vtk = args.vtk
    if resume:
        target = args.restart
        if os.path.isfile(target):
            out, ckpt = os.path.dirname(os.path.abspath(target)), target
        elif os.path.isdir(target):
            out, ckpt = target, os.path.join(target, "checkpoint.npz")
        else:
            return _fail(f"--restart {target}: no such run folder or checkpoint")
        if args.out is not None and os.path.realpath(args.out) != os.path.realpath(out):
            return _fail(
                f"--out {args.out} with --restart: a run continues in its own folder {out}"
            )
        try:
            manifest = rf.read_manifest(out)
            if manifest["digest"] != digest:
                diff = rf.scene_differences(manifest["scene"], cfg.values)
                raise ValueError(
                    f"the run in {out} is of another scene: "
                    + ("; ".join(diff[:4]) if diff else "its digest differs")
                    + " (the run's scene is in its scene.json)"
                )
            if not os.path.isfile(ckpt) and os.path.isdir(target):
                # killed before its first checkpoint: start again from the stored t = 0
                ckpt = os.path.join(out, "initial.npz")
            if not os.path.isfile(ckpt):
                raise ValueError(f"checkpoint {ckpt} does not exist")
            _, done = read_checkpoint(ckpt, scene_digest=digest)
            if done >= total:
                raise ValueError(
                    f"the run in {out} is at step {done}, its end ([scene] steps = {total}): "
                    f"pass --steps N > {done} (a multiple of {every}) to go on"
                )
        except ValueError as e:
            return _fail(str(e).splitlines()[0])
        vtk = vtk or bool(manifest.get("vtk"))
    else:
        out = args.out or os.path.splitext(args.scene)[0] + "_meso"
        if os.path.exists(out):
            return _fail(
                f"output folder {out} exists: choose another with --out (files are never "
                "overwritten), or continue the run in it with --restart"
            )
    try:
        from ._meso.engine.run import load_checkpoint
        from ._meso.engine.scene import build_scene
        from ._meso.engine.state import initial_state

        micro, debris, model, info = build_scene(cfg)
        state0 = initial_state(model)
        if resume:
            init_state = load_checkpoint(
                os.path.join(out, "initial.npz"), state0, scene_digest=digest
            )
            state = load_checkpoint(ckpt, state0, scene_digest=digest)
            frames = _saved_frames(rf, out, int(state.step), every)
    except ValueError as e:
        return _fail(str(e).splitlines()[0])
    return _run(
        args,
        cfg,
        digest,
        out,
        resume,
        vtk,
        micro,
        debris,
        model,
        info,
        *((init_state, state, frames) if resume else (state0, state0, [])),
        total,
    )


def _saved_frames(rf, out, step, every):
    """The frames of a run folder up to `step` (one every `every` steps, all present); frames
    past `step` (written before a kill that came before their checkpoint) are removed."""
    steps = rf.saved_frame_steps(out)
    want = list(range(every, step + 1, every))
    have = [s for s in steps if s <= step]
    if have != want:
        missing = sorted(set(want) - set(have))
        raise ValueError(
            f"the run in {out} lacks frames/ of step(s) {missing[:3]} before its checkpoint "
            f"(step {step})"
        )
    for s in steps:
        if s > step:
            os.remove(rf.frame_path(out, s))
    return [rf.load_frame(rf.frame_path(out, s)) for s in want]


def _run(
    args,
    cfg,
    digest,
    out,
    resume,
    vtk,
    micro,
    debris,
    model,
    info,
    init_state,
    state,
    frames,
    total,
) -> int:
    import numpy as np

    from ._meso.engine import runfolder as rf
    from ._meso.engine.outputs import (
        history_from_rows,
        history_row,
        plot_frames,
        plot_wear,
        sample_points,
    )
    from ._meso.engine.run import frame_of, meso_simulate, save_checkpoint

    checks = info["checks"]
    if not resume:
        os.makedirs(out)
        rf.write_manifest(out, cfg.values, digest, os.path.abspath(args.scene), vtk)
        with open(os.path.join(out, "checks.txt"), "w") as fh:
            fh.write("\n".join(checks.lines()) + "\n")
        save_checkpoint(os.path.join(out, "initial.npz"), init_state, scene_digest=digest)
    elif vtk:
        rf.write_manifest(out, cfg.values, digest, os.path.abspath(args.scene), vtk)
    for line in checks.lines():
        print(line)
    init = frame_of(init_state)
    x = sample_points(micro)
    profiles, rows = [], []
    for f in [init] + frames:
        h, row = history_row(micro, model, f, x)
        profiles.append(h)
        rows.append(row)
    writer = None
    if vtk:
        from ._meso.engine.vtk import VTKWriter

        writer = VTKWriter(os.path.join(out, "vtk"), micro, model, debris)
        writer.write_missing([init] + frames)

    def write_history():
        hist = history_from_rows(model, x, profiles, rows)
        data = np.c_[tuple(getattr(hist, c) for c in _COLUMNS)]

        def w(fh):
            np.savetxt(fh, data, delimiter=",", header=",".join(_COLUMNS), comments="")

        rf.write_atomic(os.path.join(out, "history.csv"), w)
        return hist

    def on_chunk(frame, _state):
        rf.save_frame(out, frame)
        h, row = history_row(micro, model, frame, x)
        profiles.append(h)
        rows.append(row)
        write_history()
        if writer is not None:
            writer.write_missing([frame])

    sc = cfg["scene"]
    try:
        run = meso_simulate(
            model,
            state,
            total - int(state.step),
            save_every=int(sc["save_every"]),
            checkpoint=os.path.join(out, "checkpoint.npz"),
            scene_digest=digest,
            progress=None if not args.no_progress else False,
            throw=False,
            on_chunk=on_chunk,
        )
    except KeyboardInterrupt:
        print(
            f"jaxwear.meso: interrupted; every finished chunk is in {out}: go on with "
            f"--restart {out}",
            file=sys.stderr,
        )
        return 130
    all_frames = frames + run.frames
    hist = write_history()
    if all_frames:
        fr = all_frames

        def w(fh):
            np.savez_compressed(
                fh,
                time=np.array([f.time for f in fr]),
                position=np.stack([f.position for f in fr]),
                angle=np.stack([f.angle for f in fr]),
                active=np.stack([f.active for f in fr]),
                damage=np.stack([f.damage for f in fr]),
                workpiece=np.stack([f.workpiece for f in fr]),
            )

        rf.write_atomic(os.path.join(out, "trajectory.npz"), w)
    plot_wear(hist, os.path.join(out, "wear.png"))
    write_damage_depth(micro, model, [init] + all_frames, hist.wear_level, out)
    if all_frames:
        dv = np.asarray(debris.vertices_body) if debris is not None else None
        plot_frames(micro, model, all_frames, os.path.join(out, "frames.png"), debris_vertices=dv)
    rate = hist.steady_rate()
    from ._meso.engine.results import result_name

    summary = {
        "ok": run.ok,
        "result": result_name(run.result),
        "message": run.message,
        "steps": int(run.state.step),
        "time_s": float(run.state.time),
        "resumed_from_step": int(state.step) if resume else None,
        "compile_s": run.compile_seconds,
        "run_s": run.run_seconds,
        "steps_per_s": run.steps_per_second,
        "contact_updates_per_s": run.contact_updates_per_second,
        "n_grains": micro.n_grains,
        "n_debris": model.n_debris,
        "k0_Pa_per_m": info["k0"],
        # the grains' spring in series with the interface (null: none, k0 = 0 in the scene)
        "k_e_Pa_per_m": info["k_e"] if math.isfinite(info["k_e"]) else None,
        "k_s_Pa_per_m": info["k_s"],
        "delta_res_m": info["delta_res"],
        "dt_s": float(model.dt),
        "wear_level_m": float(hist.wear_level[-1]),
        "damage_level_m": float(hist.damage_level[-1]),
        "surface_level_m": float(hist.surface_level[-1]),
        "steady_wear_rate_m_per_s": rate.rate if rate.ok else None,
        "steady_wear_rate_fit": rate.as_dict(),
        "scene_digest": digest,
        "checks": checks.lines(),
    }
    rf.write_atomic(
        os.path.join(out, "summary.json"),
        lambda fh: fh.write(json.dumps(summary, indent=1).encode()),
    )
    print(
        f"wrote {out}: {int(run.state.step)} steps, wear level {hist.wear_level[-1] * 1e6:.3g} um, "
        f"{run.steps_per_second:.0f} steps/s" + ("" if run.ok else f"; stopped: {run.message}")
    )
    return 0 if run.ok else 1


def write_damage_depth(micro, model, frames, wear_levels, out, n_bins: int = 10) -> None:
    """``damage_depth.csv`` (per frame and depth bin: time, bin centre, mean damage, the
    holding pairs' mean damage, broken and removed fractions; SI) and ``damage_depth.png``."""
    import numpy as np

    from ._meso.engine import runfolder as rf
    from ._meso.engine.outputs import damage_depth_profile, plot_damage_depth

    profs = [damage_depth_profile(micro, model, f.damage, f.active, n_bins=n_bins)
             for f in frames]
    times = [f.time for f in frames]
    data = np.concatenate([
        np.c_[np.full(n_bins, t), p.depth, p.mean_damage, p.mean_intact_damage,
              p.broken_fraction, p.removed_fraction] for t, p in zip(times, profs, strict=True)])

    def w(fh):
        np.savetxt(fh, data, delimiter=",", comments="",
                   header="time_s,depth_m,mean_damage,intact_damage,broken_fraction,"
                   "removed_fraction")

    rf.write_atomic(os.path.join(out, "damage_depth.csv"), w)
    plot_damage_depth(times, profs, os.path.join(out, "damage_depth.png"),
                      wear_levels=wear_levels)


def _scratch(args, cfg, digest) -> int:
    """A scratch scene ([scratch] passes > 0): the indenter's passes in one go, then its files
    (scene.json, checks.txt, scratch.csv, passes.csv, summary.json, scratch.png,
    scratch_passes.png, scratch_maps.png)."""
    if args.restart is not None or args.steps is not None:
        return _fail(
            "--restart and --steps do not apply to a scratch scene: its length is "
            f"[scratch] passes = {cfg['scratch']['passes']} (minutes, run in one go)"
        )
    out = args.out or os.path.splitext(args.scene)[0] + "_meso"
    if os.path.exists(out):
        return _fail(
            f"output folder {out} exists: choose another with --out (files are never overwritten)"
        )
    import numpy as np

    from . import load_scratch_series
    from ._meso.engine import runfolder as rf
    from ._meso.engine import scratch as scr
    from ._meso.engine.results import result_name
    from ._meso.engine.scene import build_scene
    from ._meso.engine.state import initial_state

    try:
        micro, _, model, info = build_scene(cfg)
        state0 = initial_state(model)
    except ValueError as e:
        return _fail(str(e).splitlines()[0])
    os.makedirs(out)
    rf.write_manifest(out, cfg.values, digest, os.path.abspath(args.scene), False)
    checks = info["checks"]
    with open(os.path.join(out, "checks.txt"), "w") as fh:
        fh.write("\n".join(checks.lines()) + "\n")
    for line in checks.lines():
        print(line)
    sc, m = cfg["scratch"], cfg["matrix"]
    passes = int(sc["passes"])
    try:
        run = scr.scratch_run(
            model, state0, passes, density=m["density"] * cfg["numerics"]["mass_scale"],
            record_every=int(sc["record_every"]), skip_first=sc["skip_first"], throw=False,
        )
    except KeyboardInterrupt:
        print(f"jaxwear.meso: interrupted; the scratch keeps only {out}/scene.json and checks.txt",
              file=sys.stderr)
        return 130
    L = micro.length
    cols = np.c_[run.x, np.floor(run.x / L - 1e-12) + 1, run.depth, run.friction,
                 -run.force[:, 0], run.force[:, 1]]
    rf.write_atomic(os.path.join(out, "scratch.csv"), lambda fh: np.savetxt(
        fh, cols, delimiter=",", comments="",
        header="x,pass,depth,friction,tangential_force,normal_force"))
    exp = scr.experimental_wear_depths(load_scratch_series()["residual_depth"])
    rows = [[q.index, q.mean_depth, q.mean_friction, q.wear_depth,
             exp[q.index - 1] if q.index <= exp.size else np.nan] for q in run.passes]
    rf.write_atomic(os.path.join(out, "passes.csv"), lambda fh: np.savetxt(
        fh, np.asarray(rows, float).reshape(-1, 5), delimiter=",", comments="",
        header="pass,mean_depth,mean_friction,wear_depth,experimental_wear_depth"))
    scr.plot_scratch(run, L, os.path.join(out, "scratch.png"))
    scr.plot_scratch_passes(run, exp, os.path.join(out, "scratch_passes.png"))
    scr.plot_scratch_maps(micro, model, run, os.path.join(out, "scratch_maps.png"))
    summary = {
        "ok": run.ok,
        "result": result_name(run.result),
        "message": run.message,
        "passes": [{"pass": q.index, "mean_depth_m": q.mean_depth,
                    "mean_friction": q.mean_friction, "wear_depth_m": q.wear_depth,
                    "averaged_from_x_m": q.x_from, "averaged_to_x_m": q.x_to,
                    "records": q.n_records} for q in run.passes],
        "experimental_wear_depth_m": exp.tolist(),
        "experimental_source": "jaxwear/data/scratch_co6102.csv: h_r,s - h_r,1 (C.26) of the "
        "series reconstructed from the Fig. B-9 law",
        "load_N_per_m": run.load,
        "steps": run.steps,
        "time_s": float(run.state.time),
        "dt_s": float(model.dt),
        "compile_s": run.compile_seconds,
        "run_s": run.run_seconds,
        "steps_per_s": run.steps_per_second,
        "contact_updates_per_s": run.contact_updates_per_second,
        "n_grains": micro.n_grains,
        "n_bond_nodes": model.n_bond_nodes,
        "n_tip_nodes": int(model.tip_body.shape[0]),
        "ejected": int(np.sum(~np.asarray(run.state.active)[: model.n_matrix])),
        "scene_digest": digest,
        "checks": checks.lines(),
    }
    rf.write_atomic(os.path.join(out, "summary.json"),
                    lambda fh: fh.write(json.dumps(summary, indent=1).encode()))
    print(f"wrote {out}: {passes} passes, wear depth per pass (um) "
          + ", ".join(f"{q.wear_depth * 1e6:.3g}" for q in run.passes)
          + f"; {run.steps_per_second:.0f} steps/s" + ("" if run.ok else f"; {run.message}"))
    return 0 if run.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

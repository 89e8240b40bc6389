"""Command line: run a mesoscale wear scene from a TOML file.

    python -m jaxwear.meso SCENE.toml [--out DIR] [--steps N] [--restart CHECKPOINT] [--no-progress]

Writes into a new folder (default ``SCENE_meso/`` beside the file; an existing folder is never
written into): ``checks.txt`` (the C.1.1.4 numerical-acceleration checks), ``history.csv``
(t, z_w, z_d, Q_d, Q_w, Ra, Rq, Rsk, Rku, work per unit depth; SI), ``summary.json``,
``wear.png`` (levels, counts, roughness), ``frames.png`` (damage maps), ``trajectory.npz``
(body poses, ejection mask, bond damage and workpiece at every saved frame), ``checkpoint.npz``
(the final state, to go on with ``--restart``). Bad input: a one-line message on stderr, exit
code 2, nothing written.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

__all__ = ["main"]


def _fail(msg: str) -> int:
    print(f"jaxwear.meso: error: {msg}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m jaxwear.meso", description="Run a mesoscale wear scene (TOML, SI units)."
    )
    ap.add_argument("scene", help="scene file (.toml)")
    ap.add_argument("--out", help="output folder (must not exist)")
    ap.add_argument("--steps", type=int, help="override [scene] steps")
    ap.add_argument(
        "--restart", help="checkpoint.npz of an earlier run of the same scene to continue from"
    )
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    if not os.path.isfile(args.scene):
        return _fail(f"scene file {args.scene} does not exist")
    out = args.out or os.path.splitext(args.scene)[0] + "_meso"
    if os.path.exists(out):
        return _fail(
            f"output folder {out} exists: choose another with --out (files are never overwritten)"
        )
    if args.restart is not None and not os.path.isfile(args.restart):
        return _fail(f"checkpoint {args.restart} does not exist")
    try:
        from ._meso.engine.scene import load_scene

        cfg = load_scene(args.scene)
        if args.steps is not None:
            cfg.values["scene"]["steps"] = args.steps
            from ._meso.engine.scene import _validate

            _validate(cfg.values)
        from ._meso.engine.outputs import plot_frames, plot_wear, wear_history
        from ._meso.engine.run import frame_of, load_checkpoint, meso_simulate
        from ._meso.engine.scene import build_scene
        from ._meso.engine.state import initial_state

        micro, debris, model, info = build_scene(cfg)
        state0 = initial_state(model)
        state = load_checkpoint(args.restart, state0) if args.restart else state0
    except ValueError as e:
        return _fail(str(e).splitlines()[0])
    import numpy as np

    os.makedirs(out)
    checks = info["checks"]
    with open(os.path.join(out, "checks.txt"), "w") as fh:
        fh.write("\n".join(checks.lines()) + "\n")
    for line in checks.lines():
        print(line)
    sc = cfg["scene"]
    run = meso_simulate(
        model,
        state,
        int(sc["steps"]),
        save_every=int(sc["save_every"]),
        checkpoint=os.path.join(out, "checkpoint.npz"),
        progress=not args.no_progress,
        throw=False,
    )

    init = frame_of(state)
    hist = wear_history(micro, model, run.frames, init)
    cols = [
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
    ]
    data = np.c_[tuple(getattr(hist, c) for c in cols)]
    np.savetxt(
        os.path.join(out, "history.csv"), data, delimiter=",", header=",".join(cols), comments=""
    )
    if run.frames:
        fr = run.frames
        np.savez_compressed(
            os.path.join(out, "trajectory.npz"),
            time=np.array([f.time for f in fr]),
            position=np.stack([f.position for f in fr]),
            angle=np.stack([f.angle for f in fr]),
            active=np.stack([f.active for f in fr]),
            damage=np.stack([f.damage for f in fr]),
            workpiece=np.stack([f.workpiece for f in fr]),
        )
    plot_wear(hist, os.path.join(out, "wear.png"))
    if run.frames:
        dv = np.asarray(debris.vertices_body) if debris is not None else None
        plot_frames(micro, model, run.frames, os.path.join(out, "frames.png"), debris_vertices=dv)
    summary = {
        "ok": run.ok,
        "message": run.message,
        "steps": int(run.state.step),
        "time_s": float(run.state.time),
        "compile_s": run.compile_seconds,
        "run_s": run.run_seconds,
        "steps_per_s": run.steps_per_second,
        "contact_updates_per_s": run.contact_updates_per_second,
        "n_grains": micro.n_grains,
        "n_debris": model.n_debris,
        "k0_Pa_per_m": info["k0"],
        "delta_res_m": info["delta_res"],
        "dt_s": float(model.dt),
        "wear_level_m": float(hist.wear_level[-1]),
        "damage_level_m": float(hist.damage_level[-1]),
        "steady_wear_rate_m_per_s": hist.steady_rate(),
        "checks": checks.lines(),
    }
    with open(os.path.join(out, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=1)
    print(
        f"wrote {out}: {int(run.state.step)} steps, wear level {hist.wear_level[-1] * 1e6:.3g} um, "
        f"{run.steps_per_second:.0f} steps/s" + ("" if run.ok else f"; stopped: {run.message}")
    )
    return 0 if run.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

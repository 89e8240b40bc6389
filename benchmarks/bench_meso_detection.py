"""The mesoscale broad phase, former against current, side by side in one process: steps/s of
the full step of the RVE scene, neighbour-list builds, and what the list misses.

The former broad phase is ``jaxwear/_meso/engine/detection.py`` at a git revision (``--former``,
default ``733984b``, the code of 2026-12-20), loaded from ``git show`` as a module and patched
into the step; the current one is the package's. Both run from the same initial state, chunk by
chunk interleaved (a chunk of the former, a chunk of the current, ...), each on its own state,
so that a load change on the shared machine hits both alike; the median chunk after the first
is reported. The current build differs in three ways (``docs/mesoscale_engine.md`` §2, §5):

- it keeps every segment whose body a node has entered (inside its detection box), not only
  those within the skin: the former build dropped a node deeper than the skin, which then felt
  nothing from the grain it was in. After the run, each scene's final state is searched with
  numpy (all node-segment pairs) for debris nodes inside a matrix grain's box deeper than the
  skin, and for those of them the list misses;
- its node blocks are taken by height, so that the few nodes that reach the matrix fill the
  first blocks (only those scan the matrix cell table), and it carries the contact histories
  node by node instead of sorting the whole list's keys;
- it rebuilds when the two largest body motions add up to the skin (twice the largest before).

The trajectories part once the physics differs (the former build loses contacts): the figure
compared is time per step over the same number of steps, with the builds each made.

    .venv/bin/python benchmarks/bench_meso_detection.py [--sizes 20 160] [--steps 1000]
        [--chunks 5] [--former REV]

writes ``benchmarks/results/meso_detection.md``.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))
from _meso_scene import penetrating  # noqa: E402
from bench_meso_engine import _rve_cfg  # noqa: E402

from jaxwear._meso.engine import detection  # noqa: E402
from jaxwear._meso.engine import step as step_module  # noqa: E402
from jaxwear._meso.engine.scene import build_scene  # noqa: E402
from jaxwear._meso.engine.state import initial_state  # noqa: E402

OUT = HERE / "results"


def former_detection(rev: str):
    """``detection.py`` at git revision ``rev``, as a module of the engine package."""
    src = subprocess.run(
        ["git", "show", f"{rev}:jaxwear/_meso/engine/detection.py"],
        cwd=HERE.parent, check=True, capture_output=True, text=True,
    ).stdout
    path = Path(tempfile.mkdtemp()) / "detection_former.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("jaxwear._meso.engine._detection_former", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _compiled(model, state, mod, n):
    """A chunk of ``n`` steps with ``mod``'s build and rebuild test, compiled ahead."""
    step_module.build_neighbour_list = mod.build_neighbour_list
    step_module.needs_rebuild = mod.needs_rebuild

    def chunk(s):
        return jax.lax.scan(lambda s, _: (step_module.meso_step(model, s)[0], None), s, None, n)[0]

    t = time.perf_counter()
    fn = jax.jit(chunk).lower(state).compile()
    return fn, time.perf_counter() - t


def _world(model, state):
    pos, ang = np.asarray(state.position), np.asarray(state.angle)

    def place(local, body):
        c, s = np.cos(ang[body]), np.sin(ang[body])
        return pos[body] + np.stack([c * local[:, 0] - s * local[:, 1],
                                     s * local[:, 0] + c * local[:, 1]], -1)

    sb = np.asarray(model.seg_body)
    return (place(np.asarray(model.node_local), np.asarray(model.node_body)),
            place(np.asarray(model.seg_a), sb), place(np.asarray(model.seg_b), sb))


def deep_nodes(model, state):
    """(deepest depth of a debris node inside a matrix grain's box (m), pairs deeper than the
    skin, of them not in the list), by numpy over all node-segment pairs."""
    P, A, B = _world(model, state)
    L = model.length
    d = P[:, None, :] - A[None]
    d[..., 0] -= L * np.round(d[..., 0] / L)
    ab = (B - A)[None]
    depth = -(d[..., 0] * ab[..., 1] - d[..., 1] * ab[..., 0]) / np.linalg.norm(ab, axis=-1)
    sb, nb = np.asarray(model.seg_body), np.asarray(model.node_body)
    act = np.asarray(state.active)
    inside = (
        penetrating(model, state.position, state.angle)
        & (np.asarray(model.kind)[sb] == 0)[None]
        & act[sb][None] & act[nb][:, None] & np.asarray(model.seg_valid)[None]
    )
    listed = np.zeros_like(inside)
    seg, node = np.asarray(state.nlist.segment), np.asarray(state.nlist.node)
    listed[node[seg >= 0], seg[seg >= 0]] = True
    deep = inside & (depth >= model.skin)
    return (float(depth[inside].max()) if inside.any() else 0.0), int(deep.sum()), int(
        (deep & ~listed).sum())


def scene_rows(length, n, chunks, former):
    micro, debris, model, _ = build_scene(_rve_cfg(length, n))
    s0 = initial_state(model)
    designs = {"former": former, "current": detection}
    fns = {k: _compiled(model, s0, m, n) for k, m in designs.items()}
    states = dict.fromkeys(designs, s0)
    wall = {k: [] for k in designs}
    cpu = {k: [] for k in designs}
    for _ in range(chunks):
        for k in designs:
            t, c = time.perf_counter(), time.process_time()
            states[k] = fns[k][0](states[k])
            states[k].position.block_until_ready()
            wall[k].append((time.perf_counter() - t) / n)
            cpu[k].append((time.process_time() - c) / n)
    rows = []
    for k in designs:
        s = states[k]
        deepest, n_deep, n_missed = deep_nodes(model, s)
        ms = float(np.median(wall[k][1:] if chunks > 1 else wall[k]))
        rows.append(dict(
            length=length, design=k, grains=micro.n_grains, debris=model.n_debris,
            nodes=model.n_nodes, bond_nodes=model.n_bond_nodes, steps=chunks * n,
            ms=1e3 * ms, cpu=1e3 * float(np.median(cpu[k][1:] if chunks > 1 else cpu[k])),
            sps=1.0 / ms, chunks=[1e3 * w for w in wall[k]], builds=int(s.nlist.n_builds),
            compile=fns[k][1], deepest=deepest, n_deep=n_deep, n_missed=n_missed,
            skin=model.skin, overflow=bool(s.nlist.overflow),
            vmax=float(np.max(np.hypot(*np.asarray(s.velocity).T))),
            ke=0.5 * float(np.sum(np.asarray(model.mass) * np.sum(np.asarray(s.velocity) ** 2, -1)
                                  + np.asarray(model.inertia) * np.asarray(s.omega) ** 2)),
        ))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=float, nargs="+", default=[20.0, 160.0], help="L_x, um")
    ap.add_argument("--steps", type=int, default=1000, help="steps a chunk")
    ap.add_argument("--chunks", type=int, default=5, help="chunks a design (interleaved)")
    ap.add_argument("--former", default="733984b", help="git revision of the former build")
    ap.add_argument("--out", default="meso_detection.md")
    a = ap.parse_args()
    former = former_detection(a.former)
    rows = []
    for L in a.sizes:
        rows += scene_rows(L * 1e-6, a.steps, a.chunks, former)
        print(rows[-2], rows[-1], sep="\n", flush=True)
    load = os.getloadavg()[0]
    lines = [
        "# Mesoscale broad phase: former against current",
        "",
        f"Generated by `benchmarks/bench_meso_detection.py` on "
        f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.machine()}, "
        f"2-core CPU (load average {load:.2f} at the end), jax {jax.__version__}, float64. "
        f"Former: `detection.py` at `{a.former}`. Both from the same initial state of the RVE "
        f"scene (`bench_meso_engine._rve_cfg`: h_m = 8 um, debris 12 um, flat workpiece at "
        f"v_t = 50 m/s), {a.chunks} chunks of {a.steps} steps each, interleaved; the time is the "
        "median chunk after the first (compile apart), the chunks' times listed.",
        "",
        "| L_x (um) | build | grains | debris nodes | steps | ms a step (wall) | CPU ms a step | "
        "steps/s | builds | compile (s) | deepest node in a matrix grain (um) | deeper than "
        "the skin | of them unlisted | fastest body (m/s) | kinetic energy (J/m) | "
        "chunks (ms a step) |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['length'] * 1e6:.0f} | {r['design']} | {r['grains']} | {r['nodes']} | "
            f"{r['steps']} | {r['ms']:.3f} | {r['cpu']:.3f} | {r['sps']:.0f} | {r['builds']} | "
            f"{r['compile']:.1f} | {r['deepest'] * 1e6:.3f} | {r['n_deep']} | {r['n_missed']} | "
            f"{r['vmax']:.1f} | {r['ke']:.3g} | {' '.join(f'{c:.2f}' for c in r['chunks'])} |"
        )
    lines += ["", "Speed-up (current / former steps/s):", ""]
    for i in range(0, len(rows), 2):
        f, c = rows[i], rows[i + 1]
        lines.append(f"- L_x = {f['length'] * 1e6:.0f} um: {c['sps'] / f['sps']:.2f}x "
                     f"({f['sps']:.0f} -> {c['sps']:.0f} steps/s), skin {f['skin'] * 1e6:.3f} um")
    (OUT / a.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT / a.out}")


if __name__ == "__main__":
    main()

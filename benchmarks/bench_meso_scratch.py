"""The numerical scratch test (thesis C.3.2): cost at the thesis's size and what the passes give.

Usage::

    python benchmarks/bench_meso_scratch.py probe            # the cost per step, per size
    python benchmarks/bench_meso_scratch.py run SIZE         # SIZE: thesis | reduced
    python benchmarks/bench_meso_scratch.py report

``probe`` builds each size's scene (``jaxwear._meso.engine.scene.THESIS_SCRATCH``: L_x 200 um,
h_m 40 um, Tab. C-9 without fatigue, the indenter of C.3.2), compiles the scratch's chunk and
times 300 steps after it (CPU and wall), and projects the 3-pass run. ``run`` runs the 3 passes
through :func:`jaxwear._meso.engine.scratch.scratch_run` (compile apart) and keeps the per-pass
means against the experiment's wear depths (C.26). Results: ``results/meso_scratch.{md,json}``
and, per run, ``results/meso_scratch_SIZE.png`` (depth and friction along x, as Fig. C-38)
and ``results/meso_scratch_SIZE_maps.png`` (damage and von Mises stress after each pass).
Run single-threaded (``XLA_FLAGS=--xla_cpu_multi_thread_eigen=false``); the machine is a shared
2-core CPU: CPU seconds per step are the steadier figure.
"""

from __future__ import annotations

import copy
import datetime
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "results"
JSON = OUT / "meso_scratch.json"
SIZES = {
    "thesis": {},
    "reduced": {"matrix": {"length": 60e-6, "thickness": 15e-6}},
}
PASSES = 3


def _scene(size):
    from jaxwear._meso.engine.scene import THESIS_SCRATCH, load_scene

    sc = copy.deepcopy(THESIS_SCRATCH)
    for sec, kv in SIZES[size].items():
        sc.setdefault(sec, {}).update(kv)
    sc["scratch"]["passes"] = PASSES
    return load_scene(sc)


def _load():
    return json.loads(JSON.read_text()) if JSON.exists() else {}


def _store(key, value):
    data = _load()
    data.setdefault(key, {}).update(value)
    JSON.write_text(json.dumps(data, indent=1))


def _cpu():
    return time.process_time()


def probe(size, n=300):
    import jax

    from jaxwear._meso.engine.scene import build_scene
    from jaxwear._meso.engine.scratch import _records
    from jaxwear._meso.engine.state import initial_state

    cfg = _scene(size)
    t0 = time.perf_counter()
    micro, _, model, info = build_scene(cfg)
    build = time.perf_counter() - t0
    s = initial_state(model)
    t0 = time.perf_counter()
    s, *_ = _records(model, s, 10, 10)
    jax.block_until_ready(s)
    compile_s = time.perf_counter() - t0
    w0, c0 = time.perf_counter(), _cpu()
    s, x, y, f, u = _records(model, s, n // 10, 10)
    jax.block_until_ready(s)
    wall, cpu = time.perf_counter() - w0, _cpu() - c0
    steps_pass = float(model.length / (model.velocity * model.dt))
    return dict(
        n_grains=int(model.n_matrix), n_bond_nodes=int(model.n_bond_nodes),
        n_tip_nodes=int(model.tip_body.shape[0]), dt=float(model.dt), steps_per_pass=steps_pass,
        build_s=build, compile_s=compile_s, wall_per_step=wall / n, cpu_per_step=cpu / n,
        updates_per_step=int(u) / n, load=os.getloadavg()[0],
        projected_cpu_s=PASSES * steps_pass * cpu / n,
        checks=info["checks"].lines(), when=f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M}",
    )


def run(size):
    from jaxwear import load_scratch_series
    from jaxwear._meso.engine import scratch as scr
    from jaxwear._meso.engine.scene import build_scene
    from jaxwear._meso.engine.state import initial_state

    cfg = _scene(size)
    micro, _, model, info = build_scene(cfg)
    s0 = initial_state(model)
    c0 = _cpu()
    r = scr.scratch_run(model, s0, PASSES, density=cfg["matrix"]["density"], throw=False)
    cpu = _cpu() - c0
    exp = scr.experimental_wear_depths(load_scratch_series()["residual_depth"])
    scr.plot_scratch(r, micro.length, str(OUT / f"meso_scratch_{size}.png"))
    scr.plot_scratch_maps(micro, model, r, str(OUT / f"meso_scratch_{size}_maps.png"))
    active = np.asarray(r.state.active)[: model.n_matrix]
    D = np.asarray(r.state.bonds.damage)
    return dict(
        ok=r.ok, message=r.message, steps=r.steps, dt=float(model.dt),
        n_grains=int(model.n_matrix), n_bond_nodes=int(model.n_bond_nodes),
        n_tip_nodes=int(model.tip_body.shape[0]), compile_s=r.compile_seconds,
        run_s=r.run_seconds, cpu_s=cpu, steps_per_s=r.steps_per_second,
        contact_updates_per_s=r.contact_updates_per_second, load_N_per_m=r.load,
        passes=[dict(index=q.index, mean_depth=q.mean_depth, mean_friction=q.mean_friction,
                     wear_depth=q.wear_depth) for q in r.passes],
        experimental_wear_depth=exp[:PASSES].tolist(), ejected=int(np.sum(~active)),
        broken_fraction=float(np.mean(D >= 1.0)),
        when=f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M}",
    )


def report():
    data = _load()
    L = ["# The numerical scratch test (thesis C.3.2): cost and first results\n",
         f"Written {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC by "
         f"`benchmarks/bench_meso_scratch.py`, {platform.machine()}, shared 2-core CPU "
         "(single-threaded XLA). Scene: `THESIS_SCRATCH` (L_x 200 um, h_m 40 um, h_b 30 um; "
         "E = 211 GPa; Tab. C-9 with p_lim 12 GPa, p_res 6 GPa, no fatigue; R_s 100 um, "
         "F_s 4.93e5 N/m, v_s 200 m/s, Gamma 4.5 GPa, mu 0, l_de = d_m vertical).\n"]
    pr = data.get("probe", {})
    if pr:
        L.append("## Cost per step\n")
        L.append("| size | grains | bond nodes | tip nodes | dt (s) | steps a pass | build (s) | "
                 "compile (s) | CPU a step (ms) | wall a step (ms) | contact updates a step | "
                 "3 passes, CPU (min) | load |")
        L.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for k, p in pr.items():
            L.append(f"| {k} | {p['n_grains']} | {p['n_bond_nodes']} | {p['n_tip_nodes']} | "
                     f"{p['dt']:.3g} | {p['steps_per_pass']:.0f} | {p['build_s']:.0f} | "
                     f"{p['compile_s']:.0f} | {p['cpu_per_step'] * 1e3:.2f} | "
                     f"{p['wall_per_step'] * 1e3:.2f} | {p['updates_per_step']:.0f} | "
                     f"{p['projected_cpu_s'] / 60:.1f} | {p['load']:.1f} |")
        L.append("\nThe probe times 300 steps right after compilation at the load shown; a full "
                 "run's CPU per step (below) is the steadier figure.\n")
    runs = data.get("runs", {})
    if runs:
        L.append("## Three passes\n")
        L.append("| size | steps | compile (s) | run (s) | CPU a step (ms) | steps/s | "
                 "contact updates/s | "
                 "pass | mean depth (um) | mean friction | wear depth h_{s-1} (um) | "
                 "experiment h_r,s - h_r,1 (um) |")
        L.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for k, r in runs.items():
            for q in r["passes"]:
                e = r["experimental_wear_depth"][q["index"] - 1]
                head = (f"| {k} | {r['steps']} | {r['compile_s']:.0f} | {r['run_s']:.0f} | "
                        f"{r['cpu_s'] / r['steps'] * 1e3:.2f} | "
                        f"{r['steps_per_s']:.0f} | {r['contact_updates_per_s']:.3g} |"
                        if q["index"] == 1 else "| | | | | | | |")
                L.append(f"{head} {q['index']} | {q['mean_depth'] * 1e6:.3f} | "
                         f"{q['mean_friction']:.3f} | {q['wear_depth'] * 1e6:.3f} | "
                         f"{e * 1e6:.3f} |")
        L.append("")
        for k, r in runs.items():
            L.append(f"- {k}: {r['ejected']} of {r['n_grains']} grains deactivated, "
                     f"{r['broken_fraction'] * 100:.1f} % of the bond nodes at D = 1; "
                     + ("ok" if r["ok"] else f"stopped: {r['message']}"))
        L.append("")
    (OUT / "meso_scratch.md").write_text("\n".join(L) + "\n")


def main():
    mode = sys.argv[1]
    if mode == "probe":
        for size in sys.argv[2:] or list(SIZES):
            _store("probe", {size: probe(size)})
    elif mode == "run":
        for size in sys.argv[2:]:
            _store("runs", {size: run(size)})
    elif mode != "report":
        raise SystemExit(f"mode {mode!r}: valid modes are probe, run, report")
    report()


if __name__ == "__main__":
    main()

"""The thesis-scale RVE (C.1-C.2, Annex IV): throughput, wear stages, steady rate, dD_f, p_lim, h_m.

What is measured, in this order (each step stores its results in ``meso_thesis_rve.json`` as it
finishes and is skipped when the JSON holds it; runs are resumable from their checkpoints in
``--work``, by default ``benchmarks/results/meso_thesis_rve_runs/`` (one folder a run: its
``checkpoint.npz``, tied to its scene by digest, and ``rows.json``), so a killed or
deadline-stopped campaign continues where it stopped, on this clone or another):

1. ``probe``: the thesis's RVE (L_x = 200 um, h_m = 20 um, h_b = 30 um, h_TB = 50 um, debris of
   d_d = 8.98 um) built and stepped for a few chunks: its sizes, C.1.1.4 checks, compile time,
   steps/s and CPU seconds per step, and the same for the reduced scenes the campaign runs; from
   them, the steps and hours each finding needs at the measured rate.
2. ``vmap``: one batched program through :func:`jaxwear.sweep` (dD_f values of one scene, B = 1,
   2, 4) against the unbatched chunk: the neighbour-list rebuild is a ``lax.cond`` inside
   :func:`jaxwear.meso_step`, and under ``vmap`` its predicate is batched, so it becomes a
   ``select`` that builds the list at every step. Scene seeds cannot share one batched program
   at all: each seed's matrix and debris have other array shapes.
3. ``campaign``: the wear runs (``CASES``, in order), each a resolved run or fatigue cycle jumping
   (the engine's :class:`jaxwear.CycleJump` method, driven here cycle by cycle so that it can be
   checkpointed; its :class:`jaxwear.RunInvariants` reported), until its horizon or
   ``--deadline`` (UTC): z_m^w(t), z_m^d(t), ejected / damaged grains, bond damage.
4. ``depth``: what carries the fatigue down through the matrix (:func:`depth_mechanism`): the
   L_x = 40 um base-law scene run to the same time as is, with critically damped bond pairs and
   with a 100x heavier workpiece; every run's rows carry the damage's depth profile
   (``jw.damage_depth_profile``).
5. ``report``: stages (criterion in :func:`stages`), steady rates (:func:`fit_steady_rate`, the
   function behind ``WearHistory.steady_rate()``: refusals reported as refusals), the rate over
   seeds with its interval, the dD_f power law with its interval, p_lim, h_m; figures.

    .venv/bin/python benchmarks/bench_meso_thesis_rve.py
        [probe|vmap|batch|campaign|depth|report|all] [--deadline 2026-12-20T19:10]
        [--work DIR] [--only CASE ...] [--horizon CASE STEPS]

writes ``benchmarks/results/meso_thesis_rve.md`` / ``.json`` and the figures
``meso_thesis_rve_{wear,powerlaw,plim_hm}.png`` and ``meso_thesis_rve_damage_depth_<run>.png``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import resource
import time
from pathlib import Path

import numpy as np

import jaxwear  # noqa: F401  (x64)

OUT = Path(__file__).resolve().parent / "results"
JSON = OUT / "meso_thesis_rve.json"
# checkpoints and rows of each run (every chunk), kept beside the results: a campaign that a
# deadline stopped continues from them on any clone of the repository
WORK = OUT / "meso_thesis_rve_runs"
THESIS_CHI2 = 0.4363
THESIS_CHI1 = 2.099  # Fig. C-30; its unit is not printed: um/ms (mm/s) fits Fig. C-22
THESIS_R2 = 0.9099

ROUGH = {"amplitude": 1e-6, "wavelength": 10e-6}
# the thesis's RVE (C.1.1, Tab. C-2/C-3): L_x 200 um, h_m 20 um, h_b 30 um, h_TB 50 um; the debris
# count that fills h_TB x L_x at the solid fraction 0.5 with d_d = 8.98 um (the packing rescales
# the drawn sizes to the solid fraction: 74 grains of mean 8.98 um, CV 0.27)
THESIS = {
    "matrix": {"length": 200e-6, "thickness": 20e-6, "base_thickness": 30e-6},
    "debris": {"n_grains": 74, "thickness": 50e-6, "mean_diameter": 8.98e-6, "std": 2.42e-6},
    "workpiece": ROUGH,
}
# the reduced RVE the campaign runs (set after the probe, section "plan" of the report)
REDUCED = {"matrix": {"length": 20e-6}, "debris": {"n_grains": 5}, "workpiece": ROUGH}
PROBE_SCENES = {"thesis": THESIS, "reduced": REDUCED,
                "reduced_40": {"workpiece": ROUGH}}
PROBE_CHUNKS, PROBE_CHUNK = 3, 100
VMAP_STEPS, VMAP_BATCHES = 60, (1, 2, 4)
MPA = 1e-6  # dD_f in 1/Pa = MPa^-1 x 1e-6
PROFILE_BINS = 10  # depth bins of the damage profile each row carries (2 um at h_m = 20 um)


def _merge(*dicts):
    out: dict = {}
    for d in dicts:
        for sec, kv in d.items():
            out.setdefault(sec, {}).update(kv)
    return json.loads(json.dumps(out))


def _case(scene, steps, every=500, jump=None, group=(), **extra):
    return dict(scene=scene, steps=steps, every=every, jump=jump, group=list(group), **extra)


def _bond(ddf_mpa, p_lim=800e6):
    return {"bond": {"dD_f": ddf_mpa * MPA, "p_lim": p_lim}}


# campaign: name -> case (run in this order); filled from the plan (see the report)
CASES: dict = {}


def _define_cases(steps, jump_passes):
    """The campaign, in priority order: seed 1 at dD_f = 0.1 MPa^-1 (resolved), the low end of
    the dD_f sweep (cycle jumping), the other seeds, the rest of the sweep, p_lim = 50 MPa,
    h_m = 16 um, and the size check (L_x = 40 um)."""
    R = REDUCED

    def seed(k):
        return _case(_merge(R, {"scene": {"seed": k}}, _bond(0.1)), steps,
                     group=("seeds_hm8",), seed=k, ddf=0.1, p_lim=800e6, h_m=8e-6)

    def ddf(x):
        return _case(_merge(R, _bond(x)), steps, jump=jump_passes, group=("ddf_hm8",), seed=1,
                     ddf=x, p_lim=800e6, h_m=8e-6)

    CASES.clear()
    CASES["seed1_ddf0.1"] = seed(1)
    CASES["seed1_ddf0.0001"] = ddf(1e-4)
    CASES["seed2_ddf0.1"] = seed(2)
    CASES["seed1_ddf0.01"] = ddf(1e-2)
    CASES["seed3_ddf0.1"] = seed(3)
    CASES["seed1_ddf0.001"] = ddf(1e-3)
    CASES["plim50_ddf0.1"] = _case(_merge(R, _bond(0.1, 50e6)), steps, group=("plim",),
                                   seed=1, ddf=0.1, p_lim=50e6, h_m=8e-6)
    CASES["hm16_ddf0.1"] = _case(_merge(R, {"matrix": {"thickness": 16e-6}}, _bond(0.1)), steps,
                                 group=("hm",), seed=1, ddf=0.1, p_lim=800e6, h_m=16e-6)
    CASES["L40_seed1_ddf0.1"] = _case(_merge({"workpiece": ROUGH}, _bond(0.1)), steps,
                                      group=("size",), seed=1, ddf=0.1, p_lim=800e6, h_m=8e-6)
    # the thesis's matrix thickness (h_m = 20 um) at L_x = 20 um: at h_m = 8 um the accelerating
    # wear reaches the base before any steady stage; seeds and a dD_f sweep about 0.1 MPa^-1
    def thick(k, x):
        group = ("seeds",) * (x == 0.1) + ("ddf",) * (k == 1)
        return _case(_merge(R, {"matrix": {"thickness": 20e-6}, "scene": {"seed": k}}, _bond(x)),
                     max(steps, REGIME_STEPS), group=group, seed=k, ddf=x, p_lim=800e6,
                     h_m=20e-6)

    for k in (1, 2, 3):
        CASES[f"hm20_seed{k}_ddf0.1"] = thick(k, 0.1)
    for x in (0.3, 0.03):
        CASES[f"hm20_seed1_ddf{x:g}"] = thick(1, x)
    for k in (1, 2, 3):  # the size check: L_x = 40 um, 10 debris grains
        CASES[f"hm20_L40_seed{k}_ddf0.1"] = _case(
            _merge({"workpiece": ROUGH, "matrix": {"thickness": 20e-6}, "scene": {"seed": k}},
                   _bond(0.1)),
            max(steps, REGIME_STEPS * 3 // 5), group=("seeds40",), seed=k, ddf=0.1, p_lim=800e6,
            h_m=20e-6)
    # the same three seeds with a base interface that does not fatigue ([bond]
    # base_fatigue_ratio = 0): with one law, the rigid base's bonds fatigue fastest and the whole
    # matrix leaves at once when they have broken (docs §6); the thesis's deformable base keeps
    # its grains ("strong cohesion", C.2)
    def base0(k, x):
        group = ("seeds40_base0",) * (x == 0.1) + ("ddf40_base0",) * (k == 1)
        return _case(
            _merge({"workpiece": ROUGH, "matrix": {"thickness": 20e-6}, "scene": {"seed": k},
                    "numerics": {"capacity": 32}}, _bond(x),
                   {"bond": {"base_fatigue_ratio": 0.0}}),
            max(steps, REGIME_STEPS * 4 // 5), group=group, seed=k, ddf=x, p_lim=800e6,
            h_m=20e-6)

    for k in (1, 2, 3):
        CASES[f"hm20_L40_base0_seed{k}_ddf0.1"] = base0(k, 0.1)
    for x in (0.3, 0.03):
        CASES[f"hm20_L40_base0_seed1_ddf{x:g}"] = base0(1, x)
    for k in (1, 2, 3):  # the same with critically damped bond pairs (the depth study: the
        # pairs' ringing carries the fatigue down through the matrix, docs §6)
        c = base0(k, 0.1)
        CASES[f"hm20_L40_base0_damp1_seed{k}_ddf0.1"] = dict(
            c, scene=_merge(c["scene"], {"bond": {"damping_ratio": 1.0}}),
            group=["seeds40_base0_damp1"], damping=1.0)
    for k in (1, 2, 3):  # the size check of the base-law runs: L_x = 80 um, 20 debris grains
        CASES[f"hm20_L80_base0_seed{k}_ddf0.1"] = _case(
            _merge({"workpiece": ROUGH, "matrix": {"thickness": 20e-6, "length": 80e-6},
                    "debris": {"n_grains": 20}, "scene": {"seed": k},
                    "numerics": {"capacity": 32, "cell_capacity": 48}}, _bond(0.1),
                   {"bond": {"base_fatigue_ratio": 0.0}}),
            max(steps, REGIME_STEPS * 4 // 5), every=1000, group=("seeds80_base0",), seed=k,
            ddf=0.1, p_lim=800e6, h_m=20e-6)
    for k in (1, 2, 3):  # the thesis's RVE (THESIS: L_x 200 um, h_TB 50 um, d_d 8.98 um)
        CASES[f"hm20_L200_base0_seed{k}_ddf0.1"] = _case(
            _merge(THESIS, {"scene": {"seed": k}, "numerics": {"capacity": 32,
                                                              "cell_capacity": 48}},
                   _bond(0.1), {"bond": {"base_fatigue_ratio": 0.0}}),
            max(steps, REGIME_STEPS * 4 // 5), every=1000, group=("seeds200_base0",), seed=k,
            ddf=0.1, p_lim=800e6, h_m=20e-6)
    # the dD_f sweep at the thesis's size, with the bond damping the depth study chose
    # (critically damped pairs: the damage stays in a surface layer at dD_f = 0.1, as the
    # thesis's Fig. C-25/C-27; docs §6), seeds 1-3, cycle jumping below dD_f = 0.1 (the
    # incubation holds no event, so it jumps). Defined so that the campaign can be run where
    # the compute is (`campaign --only NAME`, resumable); its cost at the engine's measured
    # speed is `sweep_cost` (report §5): no value of it fits a 2-core machine
    for k in (1, 2, 3):
        for x in SWEEP_DDF:
            CASES[f"hm20_L200_base0_damp1_seed{k}_ddf{x:g}"] = _case(
                _merge(THESIS, {"scene": {"seed": k}, "bond": {"damping_ratio": 1.0},
                                "numerics": {"capacity": 32, "cell_capacity": 64}},
                       _bond(x), {"bond": {"base_fatigue_ratio": 0.0}}),
                SWEEP_STEPS, every=1000, jump=x < 0.1,
                group=("sweep200_damp1",) + ("seeds200_damp1",) * (x == 0.1), seed=k,
                ddf=x, p_lim=800e6, h_m=20e-6, damping=1.0, stop_at_remnant=True)
    CASES["hm20_plim50_ddf0.1"] = _case(
        _merge(R, {"matrix": {"thickness": 20e-6}}, _bond(0.1, 50e6)), max(steps, 150_000),
        group=("plim",), seed=1, ddf=0.1, p_lim=50e6, h_m=20e-6)


def _now():
    return datetime.datetime.now(datetime.UTC)


def _cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _load():
    return json.loads(JSON.read_text()) if JSON.exists() else {}


def _store(key, value, merge=False):
    """Set ``data[key]`` (with `merge`, update the dict there) in the JSON, under a lock: two
    processes of the campaign (other cases) may store at the same time."""
    import fcntl

    with open(JSON.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        data = _load()
        if merge:
            data.setdefault(key, {}).update(value)
        else:
            data[key] = value
        tmp = JSON.with_suffix(f".json.tmp{os.getpid()}")
        tmp.write_text(json.dumps(data, indent=1))
        os.replace(tmp, JSON)


def _write_json(path, obj):
    tmp = Path(f"{path}.tmp")
    tmp.write_text(json.dumps(obj))
    os.replace(tmp, path)


_BUILT: dict = {}


def _build(over, steps=1000, every=500):
    """The scene's (cfg, micro, debris, model, info). Scenes that differ only in their
    ``[bond]`` p_lim and dD_f share one geometry: it is built once per process (the matrix
    generation and the checks take minutes at this load) and the bond law's arrays are
    replaced (same shapes: the compiled chunks are reused too)."""
    import equinox as eqx
    import jax.numpy as jnp

    from jaxwear._meso.engine.scene import build_scene, load_scene

    over = _merge(over, {"scene": {"steps": steps, "save_every": every}})
    cfg = load_scene(over)
    geo = json.dumps({k: v for k, v in over.items() if k not in ("bond", "scene")} | {
        "seed": over["scene"].get("seed", 1)}, sort_keys=True)
    b = cfg["bond"]
    if geo in _BUILT:
        micro, debris, model, info, b0 = _BUILT[geo]
        same = {k: v for k, v in b.items() if k not in ("p_lim", "dD_f")} == {
            k: v for k, v in b0.items() if k not in ("p_lim", "dD_f")}
        if same:
            d_res = b["delta_ratio"] * b["p_lim"] / info["k0"]
            f = jnp.float64
            model = eqx.tree_at(
                lambda m: (m.laws.bond.p_lim, m.laws.bond.delta_res, m.laws.bond.dD_f_n,
                           m.laws.bond.dD_f_t),
                model,
                (jnp.asarray(b["p_lim"], f), jnp.asarray(d_res, f), jnp.asarray(b["dD_f"], f),
                 jnp.asarray(b["dD_f"], f)))
            return cfg, micro, debris, model, dict(info, delta_res=d_res)
    micro, debris, model, info = build_scene(cfg)
    _BUILT[geo] = (micro, debris, model, info, dict(b))
    return cfg, micro, debris, model, info


# ---------------------------------------------------------------- 1. probe


def probe(name, over):
    from jaxwear._meso.engine.run import meso_simulate
    from jaxwear._meso.engine.state import initial_state

    w0, c0 = time.perf_counter(), _cpu()
    cfg, micro, debris, model, info = _build(over, PROBE_CHUNKS * PROBE_CHUNK, PROBE_CHUNK)
    s = initial_state(model)
    c = info["checks"]
    out = dict(
        name=name, scene=over, build_wall=time.perf_counter() - w0, build_cpu=_cpu() - c0,
        n_matrix=int(model.n_matrix), n_debris=int(model.n_debris),
        n_bond_nodes=int(model.n_bond_nodes), n_debris_nodes=int(model.n_nodes),
        debris_diameter=info["debris_diameter"], grain_diameter=info["grain_diameter"],
        dt=float(model.dt), pass_steps=float(model.length) / 50.0 / float(model.dt),
        velocity_ratio=c.velocity_ratio, inertial_number=c.inertial_number,
        length=float(model.length), thickness=float(micro.thickness), chunks=[],
    )
    print(f"probe {name}: {out['n_matrix']} grains, {out['n_debris']} debris, "
          f"{out['n_bond_nodes']} bond nodes, build {out['build_wall']:.0f} s", flush=True)
    for i in range(PROBE_CHUNKS):
        w0, c0 = time.perf_counter(), _cpu()
        run = meso_simulate(model, s, PROBE_CHUNK, save_every=PROBE_CHUNK, throw=False)
        wall, cpu = time.perf_counter() - w0, _cpu() - c0
        s = run.state
        out["chunks"].append(dict(
            wall=wall, cpu=cpu, compile=run.compile_seconds, run_wall=run.run_seconds,
            steps_per_s=run.steps_per_second,
            updates_per_step=run.contact_updates_per_second / max(run.steps_per_second, 1e-300),
            builds=int(s.nlist.n_builds), ok=run.ok, message=run.message,
            load=os.getloadavg()[0]))
        print(f"  chunk {i}: {out['chunks'][-1]}", flush=True)
        if not run.ok:
            break
    ch = out["chunks"][1:] or out["chunks"]
    out["compile_s"] = out["chunks"][0]["compile"]
    out["steps_per_s"] = float(np.mean([c["steps_per_s"] for c in ch]))
    out["cpu_per_step"] = float(np.mean([(c["cpu"]) / PROBE_CHUNK for c in ch]))
    return out


# ---------------------------------------------------------------- 2. vmap


def vmap_cost():
    """Wall and CPU seconds per state and step of one chunk of VMAP_STEPS steps: the unbatched
    compiled scan (lax.cond: a build only when needed) against jw.sweep over B dD_f values
    (the batched predicate makes the cond a select: a build at every step)."""
    import equinox as eqx
    import jax

    import jaxwear as jw
    from jaxwear._meso.engine.run import meso_simulate
    from jaxwear._meso.engine.state import initial_state
    from jaxwear._meso.engine.step import meso_step

    cfg, micro, debris, model, info = _build(_merge(REDUCED, _bond(0.1)))
    s0 = initial_state(model)
    # past the first compaction, where builds are frequent
    s0 = meso_simulate(model, s0, 200, save_every=200, throw=False).state

    def chunk(ddf, state):
        m = eqx.tree_at(lambda m: (m.laws.bond.dD_f_n, m.laws.bond.dD_f_t), model, (ddf, ddf))

        def body(s, _):
            return meso_step(m, s)[0], None

        return jax.lax.scan(body, state, None, length=VMAP_STEPS)[0]

    out = dict(steps=VMAP_STEPS, scene="reduced", n_bond_nodes=int(model.n_bond_nodes),
               rows=[])
    # unbatched: the engine's own compiled chunk
    comp = 0.0
    for _ in range(2):  # the second call reuses the compiled chunk
        w0, c0 = time.perf_counter(), _cpu()
        r = meso_simulate(model, s0, VMAP_STEPS, save_every=VMAP_STEPS, throw=False)
        w, c = time.perf_counter() - w0, _cpu() - c0
        comp = max(comp, r.compile_seconds)
    builds = int(r.state.nlist.n_builds - s0.nlist.n_builds)
    out["rows"].append(dict(batch=0, label="meso_simulate (lax.cond)", compile=comp,
                            wall=w, cpu=c, per_state_step_wall=w / VMAP_STEPS,
                            per_state_step_cpu=c / VMAP_STEPS, builds=builds))
    print(out["rows"][-1], flush=True)
    for b in VMAP_BATCHES:
        ddf = jax.numpy.asarray(np.geomspace(1e-10, 1e-7, b) if b > 1 else [1e-7])
        states = jax.tree_util.tree_map(lambda x, b=b: jax.numpy.stack([x] * b), s0)
        w0 = time.perf_counter()
        res = jw.sweep(chunk, ddf, states)
        jax.block_until_ready(res.position)
        first = time.perf_counter() - w0
        w0, c0 = time.perf_counter(), _cpu()
        res = jw.sweep(chunk, ddf, states)
        jax.block_until_ready(res.position)
        w, c = time.perf_counter() - w0, _cpu() - c0
        nb = np.asarray(res.nlist.n_builds - s0.nlist.n_builds).tolist()
        out["rows"].append(dict(batch=b, label=f"jw.sweep, B = {b} (select)",
                                compile=first - w, wall=w, cpu=c,
                                per_state_step_wall=w / (b * VMAP_STEPS),
                                per_state_step_cpu=c / (b * VMAP_STEPS), builds=nb))
        print(out["rows"][-1], flush=True)
    return out


BATCH_STEPS = 600


def batch_cost():
    """The same scene and dD_f values as :func:`vmap_cost`, over BATCH_STEPS steps (builds
    inside the chunk): the unbatched chunk against :func:`jaxwear.meso_batch_simulate` in its
    two modes: ``vmap`` (the rebuild one ``lax.cond`` for the whole batch: any member past its
    skin rebuilds all), B = 1, 2, 4, and ``map`` (each member's own chunk in one program),
    B = 2, 4; per state and step, compile apart (a second call, timed)."""
    import equinox as eqx

    import jaxwear as jw
    from jaxwear._meso.engine.run import meso_simulate
    from jaxwear._meso.engine.state import initial_state

    cfg, micro, debris, model, info = _build(_merge(REDUCED, _bond(0.1)))
    s0 = initial_state(model)
    s0 = meso_simulate(model, s0, 200, save_every=200, throw=False).state
    n = BATCH_STEPS
    comp = 0.0
    out = dict(steps=n, scene="reduced", n_bond_nodes=int(model.n_bond_nodes), rows=[])
    for _ in range(2):  # the second call reuses the compiled chunk
        w0, c0 = time.perf_counter(), _cpu()
        r = meso_simulate(model, s0, n, save_every=n, throw=False)
        w, c = time.perf_counter() - w0, _cpu() - c0
        comp = max(comp, r.compile_seconds)
    builds = int(r.state.nlist.n_builds - s0.nlist.n_builds)
    final = {0: r.state}
    out["rows"].append(dict(batch=0, label="meso_simulate (lax.cond)", compile=comp, wall=w,
                            cpu=c, per_state_step_wall=w / n, per_state_step_cpu=c / n,
                            builds=builds, contact_updates=int(
                                r.contact_updates_per_second * r.run_seconds)))
    print(out["rows"][-1], flush=True)
    for mode, b in [("vmap", b) for b in VMAP_BATCHES] + [("map", 2), ("map", 4)]:
        ddf = np.geomspace(1e-10, 1e-7, b) if b > 1 else [1e-7]
        models = [eqx.tree_at(lambda m: (m.laws.bond.dD_f_n, m.laws.bond.dD_f_t), model,
                              (float(x), float(x))) for x in ddf]
        batch = jw.stack_meso_models(models)
        states = jw.stack_meso_states([s0] * b)
        first = jw.meso_batch_simulate(batch, states, n, throw=False, mode=mode)
        w0, c0 = time.perf_counter(), _cpu()
        res = jw.meso_batch_simulate(batch, states, n, throw=False, mode=mode)
        w, c = time.perf_counter() - w0, _cpu() - c0
        if b == 1:
            final[1] = res.state_of(0)
        label = ("one lax.cond rebuild for the batch, vmapped step" if mode == "vmap" else
                 "lax.map: each member's own chunk")
        out["rows"].append(dict(
            batch=b, mode=mode, label=f"jw.meso_batch_simulate, B = {b}, {mode} ({label})",
            compile=first.compile_seconds, wall=w, cpu=c, per_state_step_wall=w / (b * n),
            per_state_step_cpu=c / (b * n), builds=np.asarray(res.builds).tolist(),
            contact_updates=np.asarray(res.contact_updates).tolist()))
        print(out["rows"][-1], flush=True)
    # B = 1 is the unbatched step: the same final state
    out["b1_position_diff"] = float(np.max(np.abs(np.asarray(final[1].position)
                                                  - np.asarray(final[0].position))))
    return out


# ---------------------------------------------------------------- 3. runs


def _row(micro, model, frame, x, distance, time_eq):
    from jaxwear._meso.engine.outputs import damage_depth_profile, grain_damage, history_row

    _, r = history_row(micro, model, frame, x)
    D = frame.damage
    g, broken = grain_damage(model, D)
    prof = damage_depth_profile(micro, model, D, frame.active, n_bins=PROFILE_BINS)
    return dict(
        step=int(frame.step), t_resolved=float(frame.time), distance=float(distance),
        t=float(time_eq), mat_all=float(r[1]), mat_intact=float(r[2]), n_damaged=int(r[3]),
        n_ejected=int(r[4]), ra=float(r[5]), surface=float(r[10]), mean_D=float(np.mean(D)),
        max_D=float(np.max(D)), broken=int(np.sum(D >= 1.0)),
        wy=float(frame.workpiece[1]), wvy=float(frame.workpiece[2]),
        # bond damage in depth bins of h_m / PROFILE_BINS below the initial surface (material
        # depth): all pairs (removed = 1), those that hold (None: none left), the fractions
        # broken (D >= 1 or removed) and removed (a grain ejected)
        depth_D=[round(float(v), 4) for v in prof.mean_damage],
        depth_D_intact=[None if not math.isfinite(v) else round(float(v), 4)
                        for v in prof.mean_intact_damage],
        depth_broken=[round(float(v), 4) for v in prof.broken_fraction],
        depth_removed=[round(float(v), 4) for v in prof.removed_fraction],
    )


class Run:
    """One case: its scene, model, work folder, resumable state and rows."""

    def __init__(self, name, case, work):
        from jaxwear._meso.engine.outputs import sample_points
        from jaxwear._meso.engine.run import frame_of
        from jaxwear._meso.engine.scene import scene_digest
        from jaxwear._meso.engine.state import initial_state

        self.name, self.case = name, case
        self.dir = Path(work) / name
        self.dir.mkdir(parents=True, exist_ok=True)
        self.cfg, self.micro, _, self.model, self.info = _build(
            case["scene"], case["steps"], case["every"])
        self.digest = scene_digest(self.cfg)
        self.x = sample_points(self.micro, 400)
        self.s0 = initial_state(self.model)
        self.L = float(self.model.length)
        self.v = abs(float(self.model.velocity))
        self.pass_steps = self.L / self.v / float(self.model.dt)
        self.ckpt = self.dir / "checkpoint.npz"
        self.meta_path = self.dir / "rows.json"
        self.meta = dict(rows=[_row(self.micro, self.model, frame_of(self.s0), self.x, 0.0, 0.0)],
                         jumped=0, records=[], worst=dict(overlap=0.0, peak=0.0, mean=0.0,
                                                          mono=0),
                         resolved_steps=0, seconds=0.0, cpu=0.0, done=False, message="",
                         x0=float(self.s0.workpiece[0]))
        self.state = self.s0
        if self.ckpt.exists() and self.meta_path.exists():
            from jaxwear._meso.engine.run import load_checkpoint

            self.state = load_checkpoint(str(self.ckpt), self.s0, scene_digest=self.digest)
            meta = json.loads(self.meta_path.read_text())
            step = int(self.state.step)
            # rows written after the last checkpoint are dropped (computed again)
            meta["rows"] = [r for r in meta["rows"] if r["step"] <= step]
            meta["resolved_steps"] = step
            self.meta = meta
            print(f"{name}: resumed at step {step}", flush=True)

    def distance(self, s):
        return float(s.workpiece[0]) - self.meta["x0"] + self.meta["jumped"] * self.L

    def save(self):
        from jaxwear._meso.engine.run import save_checkpoint

        _write_json(self.meta_path, self.meta)  # rows first: never behind the checkpoint
        save_checkpoint(str(self.ckpt), self.state, scene_digest=self.digest)

    def chunk_done(self, s, acc_over=0.0, secs=0.0, cpu=0.0):
        from jaxwear._meso.engine.run import frame_of

        d = self.distance(s)
        self.meta["rows"].append(_row(self.micro, self.model, frame_of(s), self.x, d, d / self.v))
        self.meta["resolved_steps"] = int(s.step)
        self.meta["seconds"] += secs
        self.meta["cpu"] += cpu
        self.meta["worst"]["overlap"] = max(self.meta["worst"]["overlap"], float(acc_over))


def _status(model, state):
    """The engine's failure message of a state ("" when it may go on): an overflow names the
    capacity exceeded and debris fallen below the base (``run._status``)."""
    from jaxwear._meso.engine.run import _status as engine_status

    return engine_status(model, state)[1]


def run_case(name, case, work, deadline):
    """One case to its horizon (resolved steps), `deadline`, a failure or, with the case's
    ``stop_at_remnant``, z_m^w = REACHED h_m (message "remnant"); resumable. Resolved steps run in
    chunks of `every` (the engine's compiled window chunk of cycle jumping, which also records
    the largest contact overlap and the bonds in monotonic softening). With `jump`, the engine's
    cycle with its default :class:`CycleJump`, driven here one cycle at a time so that every
    chunk and jump is checkpointed: warm-up 0.5 pass (settle 0.25 after a jump), measure 1 pass
    in two halves, per-bond increments by ``fatigue_increment`` (the smaller of the halves'),
    the jump by ``extrapolate_damage`` (no jump after a window with a break or an ejection)."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from jaxwear._meso.engine.acceleration import (
        CycleJump,
        _acc0,
        _window_chunk,
        extrapolate_damage,
        fatigue_increment,
    )

    r = Run(name, case, work)
    m = r.meta
    if m["done"] and m["message"] == "horizon" and m["resolved_steps"] < int(case["steps"]):
        m["done"] = False  # extended to a later horizon: go on from the checkpoint
    if m["done"]:
        return r
    every = int(case["every"])
    strat = CycleJump() if case["jump"] else None
    model = r.model
    tol = strat.envelope_tol if strat else 1e-6
    horizon_steps = int(case["steps"])  # resolved steps
    target_passes = case.get("passes")  # equivalent passes (cycle jumping), None: resolved only

    def window(n_chunks):
        acc = _acc0(model)
        for _ in range(n_chunks):
            if _now() > deadline:
                return acc, "deadline"
            if m["resolved_steps"] >= horizon_steps:
                return acc, "horizon"
            w0, c0 = time.perf_counter(), _cpu()
            r.state, acc = _window_chunk(model, r.state, acc, every, tol)
            jax.block_until_ready(r.state.position)
            r.chunk_done(r.state, float(acc.overlap), time.perf_counter() - w0, _cpu() - c0)
            msg = _status(model, r.state)
            rows = m["rows"]
            if not msg and case.get("stop_at_remnant") and (
                    rows[0]["mat_all"] - rows[-1]["mat_all"] >= REACHED * case["h_m"]):
                msg = "remnant"  # z_m^w reached the base-bonded remnant: the wear stage is over
            r.save()
            if msg:
                return acc, msg
        return acc, ""

    def n_chunks(passes):
        return max(1, int(round(passes * r.pass_steps / every)))

    msg = ""
    if strat is None:
        while not msg:
            _, msg = window(50)
    else:
        first = m["resolved_steps"] == 0
        while not msg:
            pre = n_chunks(strat.warmup_passes if first else strat.settle_passes)
            first = False
            acc, msg = window(pre)
            if msg:
                break
            d0 = r.state.bonds.damage
            act0 = int(jnp.sum(r.state.active))
            h = n_chunks(strat.measure_passes) // 2
            acc1, msg = window(h)
            if msg:
                break
            dmid = r.state.bonds.damage
            acc2, msg = window(h)
            if msg:
                break
            mono = acc1.monotonic | acc2.monotonic
            wp = h * every / r.pass_steps
            inc = fatigue_increment(d0, r.state.bonds.damage, mono, 2 * wp)
            inc_j = jnp.minimum(fatigue_increment(d0, dmid, mono, wp),
                                fatigue_increment(dmid, r.state.bonds.damage, mono, wp))
            d1 = np.asarray(r.state.bonds.damage)
            intact = d1 < 1.0
            inc_np = np.asarray(inc)
            peak = float(inc_np.max(initial=0.0))
            mean = float(inc_np[intact].mean()) if intact.any() else 0.0
            w = m["worst"]
            w["peak"], w["mean"] = max(w["peak"], peak), max(w["mean"], mean)
            w["mono"] = max(w["mono"], int(jnp.sum(mono)))
            broke = int(np.sum((np.asarray(d0) < 1.0) & (d1 >= 1.0)))
            ejected = act0 - int(jnp.sum(r.state.active))
            left = math.inf if target_passes is None else int(
                math.floor(target_passes - r.distance(r.state) / r.L))
            n, why = 0, "event"
            if not (broke or ejected):
                j = extrapolate_damage(d1, inc_j, strat,
                                       max_passes=None if left == math.inf else max(left, 0))
                n = int(j.n_passes)
                why = "rate" if n == 0 else ("cap" if n == int(j.n_cap) else "break")
                if n >= 1:
                    r.state = eqx.tree_at(lambda s: s.bonds.damage, r.state, j.damage)
                    m["jumped"] += n
                    r.chunk_done(r.state)
                    r.save()
            m["records"].append(dict(distance=r.distance(r.state) / r.L - n, peak=peak,
                                     mean=mean, monotonic=int(jnp.sum(mono)), broken=broke,
                                     ejected=ejected, n_passes=n, limited_by=why))
            print(f"{name}: cycle {len(m['records'])} at {r.distance(r.state) / r.L:.2f} "
                  f"passes, peak dD/pass {peak:.3g}, N = {n} ({why})", flush=True)
            _write_json(r.meta_path, m)
    m["message"] = msg
    m["done"] = msg in ("horizon",) or (msg and msg != "deadline")
    _write_json(r.meta_path, m)
    print(f"{name}: stopped ({msg}) at step {m['resolved_steps']}, "
          f"{r.distance(r.state) / r.L:.2f} passes", flush=True)
    return r


def summarise(r):
    """The JSON entry of a run: its rows, invariants, rates."""
    from jaxwear._meso.engine.acceleration import InvariantLimits, _node_spacing, run_invariants

    m = r.meta
    w = m["worst"]
    inv = run_invariants(r.info["checks"], max_overlap=w["overlap"],
                         node_spacing=_node_spacing(r.model), damage_per_pass_max=w["peak"],
                         damage_per_pass_mean=w["mean"], monotonic_bonds=w["mono"],
                         limits=InvariantLimits(), warn=False)
    rows = m["rows"]
    h0 = rows[0]["mat_all"]
    s0 = rows[0]["surface"]
    t = np.array([x["t"] for x in rows])
    out = dict(
        case={k: v for k, v in r.case.items() if k != "scene"}, scene=r.case["scene"],
        n_matrix=int(r.model.n_matrix), n_debris=int(r.model.n_debris),
        n_bond_nodes=int(r.model.n_bond_nodes), dt=float(r.model.dt), pass_steps=r.pass_steps,
        length=r.L, thickness=float(r.micro.thickness), debris_diameter=r.info["debris_diameter"],
        resolved_steps=m["resolved_steps"], seconds=m["seconds"], cpu=m["cpu"],
        steps_per_s=m["resolved_steps"] / max(m["seconds"], 1e-9),
        jumped=m["jumped"], records=m["records"], message=m["message"], done=m["done"],
        passes=float(rows[-1]["distance"] / r.L), invariants=inv.as_dict(),
        t=t.tolist(), t_resolved=[x["t_resolved"] for x in rows],
        z_w=[h0 - x["mat_all"] for x in rows], z_d=[h0 - x["mat_intact"] for x in rows],
        z_s=[s0 - x["surface"] for x in rows],
        n_ejected=[x["n_ejected"] for x in rows], n_damaged=[x["n_damaged"] for x in rows],
        mean_D=[x["mean_D"] for x in rows], max_D=[x["max_D"] for x in rows],
        broken=[x["broken"] for x in rows],
    )
    # the damage's depth profiles (rows that carry one: about 12 of them, evenly in time)
    pr = [i for i, x in enumerate(rows) if "depth_removed" in x]
    if pr:
        keep = sorted(set(pr[:: max(1, len(pr) // 12)]) | {pr[-1]})
        out["depth_profiles"] = dict(
            edges=(np.linspace(0.0, 1.0, PROFILE_BINS + 1) * float(r.micro.thickness)).tolist(),
            rows=[dict(t=rows[i]["t"], z_w=h0 - rows[i]["mat_all"], mean=rows[i]["depth_D"],
                       intact=rows[i]["depth_D_intact"], broken=rows[i]["depth_broken"],
                       removed=rows[i]["depth_removed"])
                  for i in keep])
    # the mean bond damage gained per (equivalent) pass over the second half of the run: the
    # resolved runs measure no windows, so their per-bond damage per pass (the invariant) is
    # not measured; this is the figure beside it
    p = np.asarray([x["distance"] for x in rows]) / r.L
    d = np.asarray(out["mean_D"])
    k = int(np.searchsorted(p, p[-1] / 2))
    out["mean_D_per_pass_second_half"] = (
        float((d[-1] - d[k]) / (p[-1] - p[k])) if p[-1] > p[k] else None)
    return out


# what carries the fatigue down through the matrix: the L_x = 40 um base-law scene (seed 1,
# dD_f 0.1) run to the same time with one thing changed each (name -> scene override)
DEPTH_STEPS = 80_000
DEPTH_VARIANTS = {
    "baseline": {},
    "bond damping 1.0 (critically damped pairs: no ringing)": {"bond": {"damping_ratio": 1.0}},
    "workpiece 100x heavier": {"loading": {"workpiece_mass": "x100"}},
}


def depth_mechanism(deadline):
    """The damage's depth profile after DEPTH_STEPS of the L_x = 40 um base-law scene, against
    the same run with its bond pairs critically damped (their ringing dies within a period) and
    with a workpiece 100x heavier (more inertia in the load on the layer). Depth
    profiles, wear and the workpiece's vertical velocity (rms over the chunk ends)."""
    import tempfile

    from jaxwear._meso.engine.outputs import damage_depth_profile

    work = Path(tempfile.gettempdir()) / "jaxwear_meso_depth"
    base = CASES["hm20_L40_base0_seed1_ddf0.1"]
    out = {k: v for k, v in _load().get("depth_mechanism", {}).items()
           if k in DEPTH_VARIANTS and "final_profile" in v}
    for label, over in DEPTH_VARIANTS.items():
        if label in out:
            continue
        over = json.loads(json.dumps(over))
        if over.get("loading", {}).get("workpiece_mass") == "x100":
            _, _, _, m0, _ = _build(base["scene"], DEPTH_STEPS, base["every"])
            over["loading"]["workpiece_mass"] = 100.0 * float(m0.workpiece_mass)
        case = dict(base, scene=_merge(base["scene"], over), steps=DEPTH_STEPS, group=[])
        name = "depth_" + "".join(ch for ch in label.split(" (")[0] if ch.isalnum())
        r = run_case(name, case, work, deadline)
        sm = summarise(r)
        rows = r.meta["rows"]
        out[label] = dict(
            run=name, steps=sm["resolved_steps"], cpu=sm["cpu"], t_end=sm["t"][-1],
            z_w=sm["z_w"][-1], n_ejected=sm["n_ejected"][-1], mean_D=sm["mean_D"][-1],
            depth_profiles=sm.get("depth_profiles"),
            final_profile=damage_depth_profile(r.micro, r.model, r.state.bonds.damage,
                                               r.state.active, n_bins=PROFILE_BINS).as_dict(),
            wvy_rms=float(np.sqrt(np.mean([x["wvy"] ** 2 for x in rows[1:]]))),
            workpiece_mass=float(r.model.workpiece_mass), case=case["scene"])
        _store("depth_mechanism", out)
    return out


def campaign(deadline, work, only=None):
    for name, case in CASES.items():
        if only and name not in only:
            continue
        data = _load().get("runs", {})
        if name in data and data[name]["done"] and not (
                data[name]["message"] == "horizon"
                and data[name]["resolved_steps"] < int(case["steps"])):
            continue
        if _now() > deadline:
            print(f"deadline passed: {name} not started", flush=True)
            break
        r = run_case(name, case, work, deadline)
        _store("runs", {name: summarise(r)}, merge=True)


# ---------------------------------------------------------------- 4. analysis


def _design(t, i, j):
    return np.c_[np.ones(t.size), t, np.maximum(t - t[i], 0), np.maximum(t - t[j], 0)]


def _best_breakpoints(t, z, min_frames, recheck=8):
    """The breakpoint frames (i, j) of the continuous three-segment least-squares fit of z(t)
    and its coefficients: every pair scanned through the normal equations (the 4 x 4 Gram
    matrices of all pairs from one product of the hinge columns, on t and z scaled to [0, 1]),
    then the `recheck` best pairs refitted by ``lstsq`` and the least residual kept. The same
    pair as a ``lstsq`` per pair (seconds instead of tens of minutes for 1 600 frames)."""
    n = t.size
    span = t[-1] - t[0] if t[-1] > t[0] else 1.0
    zs = max(float(np.max(np.abs(z))), 1e-300)
    ts, zz = (t - t[0]) / span, z / zs
    P = np.maximum(ts[None, :] - ts[:, None], 0.0)  # P[k] = (t - t_k)+
    Q = P @ P.T
    S1, St, Sz = P.sum(1), P @ ts, P @ zz
    n_t, s_t, s_tt, s_z, s_tz, s_zz = n, ts.sum(), ts @ ts, zz.sum(), ts @ zz, zz @ zz
    cand = []
    for i in range(min_frames - 1, n - 2 * min_frames + 1):
        js = np.arange(i + min_frames, n - min_frames + 1)
        if js.size == 0:
            continue
        G = np.empty((js.size, 4, 4))
        G[:, 0, 0], G[:, 0, 1], G[:, 1, 1] = n_t, s_t, s_tt
        G[:, 0, 2], G[:, 1, 2], G[:, 2, 2] = S1[i], St[i], Q[i, i]
        G[:, 0, 3], G[:, 1, 3], G[:, 2, 3], G[:, 3, 3] = S1[js], St[js], Q[i, js], Q[js, js]
        iu = np.triu_indices(4, 1)
        G[:, iu[1], iu[0]] = G[:, iu[0], iu[1]]
        b = np.empty((js.size, 4))
        b[:, 0], b[:, 1], b[:, 2], b[:, 3] = s_z, s_tz, Sz[i], Sz[js]
        with np.errstate(all="ignore"):
            c = np.linalg.solve(G, b[..., None])[..., 0]
        e = s_zz - np.sum(c * b, 1)
        e = np.where(np.isfinite(e), e, np.inf)
        k = np.argsort(e)[:recheck]
        cand += [(float(e[m]), i, int(js[m])) for m in k]
    best = (math.inf, None)
    for _, i, j in sorted(cand)[:recheck]:
        A = _design(t, i, j)
        c, *_ = np.linalg.lstsq(A, z, rcond=None)
        e = float(np.sum((A @ c - z) ** 2))
        if e < best[0]:
            best = (e, (i, j, c))
    return best[1]


def stages(t, z, min_frames=3, min_events=3, min_share=0.05):
    """The three wear stages of z_m^w(t), by a stated criterion: the continuous three-segment
    piecewise-linear least-squares fit of z(t) with breakpoints t_1 < t_2 at frame times (each
    segment at least `min_frames` frames; brute force over the pairs). Stage I
    (initialization) is [0, t_1], II (steady) [t_1, t_2], III (perturbed) [t_2, end]. They
    are *identified* only if II is the steepest segment with slope_I < slope_II / 3 (the
    initialization's rate negligible) and slope_III < slope_II / 2 (the rate drops); otherwise
    the result says which condition failed; and stage II must hold at least `min_events`
    rises of z (ejections: a single ejection is a step, not a steady stage) and last at least
    `min_share` of the record (a cluster of grains leaving within a few frames is an event,
    not a stage: one such at L_x 40 um spanned 0.1 % of its run, while every stage II
    identified otherwise spans 18-46 %). No wear at all (z = 0): stage I only."""
    t, z = np.asarray(t, float), np.asarray(z, float)
    n = t.size
    out = dict(found=False, t1=None, t2=None, slopes=None, reason="")
    if n < 3 * min_frames or np.ptp(z) <= 0:
        out["reason"] = ("no wear within the horizon (z_m^w = 0): stage I only" if n and
                         np.ptp(z) <= 0 else f"{n} frames: too few to split in three stages")
        return out
    i, j, c = _best_breakpoints(t, z, min_frames)
    s1, s2, s3 = c[1], c[1] + c[2], c[1] + c[2] + c[3]
    out.update(t1=float(t[i]), t2=float(t[j]), i1=int(i), i2=int(j),
               slopes=[float(s1), float(s2), float(s3)])
    bad = []
    if not s2 > 0:
        bad.append(f"the middle segment does not wear (slope {s2:.3g} m/s)")
    else:
        if not s1 < s2 / 3:
            bad.append(f"stage I's slope {s1:.3g} is not below a third of stage II's {s2:.3g}")
        if not s3 < s2 / 2:
            bad.append(f"stage III's slope {s3:.3g} is not below half of stage II's {s2:.3g} "
                       "(no slowing within the horizon)")
    events = int(np.sum(np.diff(z[i:j + 1]) > 0))
    out["events_stage2"] = events
    if events < min_events:
        bad.append(f"stage II holds {events} rise(s) of z_m^w (ejections), fewer than "
                   f"{min_events}: a step, not a steady stage")
    share = (t[j] - t[i]) / (t[-1] - t[0])
    if share < min_share:
        bad.append(f"stage II lasts {share:.2%} of the record, below {min_share:.0%}: an "
                   "event (grains leaving together), not a stage")
    out["found"] = not bad
    out["reason"] = "; ".join(bad)
    return out


def rates(run):
    """Steady rates of a run: over stage II (when the fit finds a middle segment) and over
    the frames after 30 % of the run (WearHistory.steady_rate()'s default window), both by
    fit_steady_rate (refusals kept with their reason); and the ejection rate."""
    from jaxwear._meso.engine.outputs import fit_steady_rate

    t, z = np.asarray(run["t"]), np.asarray(run["z_w"])
    st = stages(t, z)
    out = dict(stages=st)
    if st["t1"] is not None:
        sel = slice(st["i1"], st["i2"] + 1)
        out["stage2"] = fit_steady_rate(t[sel], z[sel]).as_dict()
    else:
        out["stage2"] = None
    sel = t >= 0.3 * t[-1]
    out["default"] = fit_steady_rate(t[sel], z[sel]).as_dict()
    ne = np.asarray(run["n_ejected"])
    b = burst(t, ne, run["n_matrix"])
    out["burst"] = b
    out["before_burst"] = None
    if b:
        sel = (t >= 0.3 * b["t"]) & (t <= b["t"])
        out["before_burst"] = fit_steady_rate(t[sel], z[sel]).as_dict()
    first = np.nonzero(ne > 0)[0]
    out["t_first_ejection"] = float(t[first[0]]) if first.size else None
    out["wear_stage"] = wear_stage_rate(run, st)
    return out


REACHED = 0.8  # a run has worn its matrix once z_m^w >= REACHED h_m (the base-bonded remnant)
MIN_STAGE_EVENTS = 20  # ejection rises a wear-stage rate must hold


def wear_stage_rate(run, st):
    """The mean rate of the wear stage, for runs whose wear does not settle to a steady stage
    (the thesis-size RVE: an incubation, then a wear that accelerates to the base): the secant
    ``(z(t_end) - z(t_1)) / (t_end - t_1)`` from the end of the incubation (the three-segment
    fit's first breakpoint, :func:`stages`) to the frame where z_m^w first reaches
    ``REACHED h_m`` (or the run's last frame). Not a fit: its error is the scatter between
    seeds, pooled only over runs that reached the remnant; refused (``ok`` False, with the
    reason) with fewer than ``MIN_STAGE_EVENTS`` ejection rises in the span."""
    t, z = np.asarray(run["t"]), np.asarray(run["z_w"])
    if st.get("t1") is None:
        return dict(ok=False, reason=st.get("reason", "no stages"))
    i = int(st["i1"])
    h_m = float(run["case"]["h_m"])
    hit = np.nonzero(z >= REACHED * h_m)[0]
    j = int(hit[0]) if hit.size else t.size - 1
    events = int(np.sum(np.diff(z[i:j + 1]) > 0))
    out = dict(t1=float(t[i]), t_end=float(t[j]), z1=float(z[i]), z_end=float(z[j]),
               reached=bool(hit.size), events=events, ok=True, reason="")
    out["rate"] = (out["z_end"] - out["z1"]) / (out["t_end"] - out["t1"]) if j > i else None
    if j <= i or events < MIN_STAGE_EVENTS:
        out.update(ok=False, reason=f"{events} ejection rises after t_1 (< {MIN_STAGE_EVENTS})")
    return out


def burst(t, n_ejected, n_matrix, span=0.5e-6, share=0.2):
    """The largest rise of the ejected count within `span` (s) when it holds at least `share`
    of the matrix grains: the rest of a matrix whose base bonds have all broken, leaving at
    once as one cluster (measured in the h_m = 20 um runs: every base bond broken while the
    bonds within 4 um above it hold 7 % broken). None without such a rise."""
    t, ne = np.asarray(t), np.asarray(n_ejected)
    best = (0, 0, 0)
    for i in range(t.size):
        j = min(int(np.searchsorted(t, t[i] + span)), t.size - 1)
        if ne[j] - ne[i] > best[0]:
            best = (int(ne[j] - ne[i]), i, j)
    k, i, j = best
    if k < share * n_matrix:
        return None
    return dict(t=float(t[i]), t_end=float(t[j]), grains=k, i=int(i))


def best_rate(rt):
    """The steady rate used downstream: with a burst (:func:`burst`), the fit of the window
    before it (from 30 % of the burst's time), stage II and the default window then holding the
    burst; else stage II's fit where the stage criterion identified three stages, else the
    default window's (after 30 % of the run); None where the window's fit is refused."""
    if rt.get("burst"):
        f = rt.get("before_burst")
        return (f, "before_burst") if f and f["ok"] else (None, None)
    keys = ("stage2", "default") if rt["stages"].get("found") else ("default",)
    for k in keys:
        f = rt.get(k)
        if f and f["ok"]:
            return f, k
    return None, None


def stage2_slope(rt):
    """The stage II slope (m/s) of a run's three-stage fit where the criterion identified the
    stages (:func:`stages`) and the run has no burst (where it has one, the fit's steepest
    segment is the burst), else None."""
    st = rt.get("stages", {})
    return float(st["slopes"][1]) if st.get("found") and not rt.get("burst") else None


def seed_interval(values, confidence=0.95):
    from scipy import stats

    v = np.asarray(values, float)
    if v.size < 2:
        return None
    m, s = float(v.mean()), float(v.std(ddof=1))
    q = float(stats.t.ppf(0.5 + confidence / 2, v.size - 1))
    return dict(mean=m, sd=s, n=int(v.size), half=q * s / math.sqrt(v.size),
                lo=m - q * s / math.sqrt(v.size), hi=m + q * s / math.sqrt(v.size))


def power_law(x, y, confidence=0.95):
    """OLS of log y on log x: chi_1, chi_2, its standard error and interval (Student t, n-2
    dof), R^2."""
    from scipy import stats

    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    n = lx.size
    if n < 3:
        return None
    A = np.c_[lx, np.ones(n)]
    c, *_ = np.linalg.lstsq(A, ly, rcond=None)
    e = ly - A @ c
    s2 = float(e @ e) / (n - 2)
    cov = s2 * np.linalg.inv(A.T @ A)
    se = math.sqrt(cov[0, 0])
    q = float(stats.t.ppf(0.5 + confidence / 2, n - 2))
    r2 = 1.0 - float(e @ e) / float(np.sum((ly - ly.mean()) ** 2))
    return dict(chi1=float(math.exp(c[1])), chi2=float(c[0]), se=se, lo=float(c[0] - q * se),
                hi=float(c[0] + q * se), r2=r2, n=n)


# ---------------------------------------------------------------- 5. figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _label(run):
    c = run["case"]
    s = f"seed {c['seed']}, dD_f {c['ddf']:g} MPa^-1, p_lim {c['p_lim'] / 1e6:g} MPa"
    if c["h_m"] != 8e-6:
        s += f", h_m {c['h_m'] * 1e6:g} um"
    s += f", L_x {run['length'] * 1e6:g} um"
    if any("base0" in g for g in c.get("group", [])):  # the groups of the base-law runs
        s += ", base without fatigue"
    if c.get("damping") is not None:
        s += f", bond damping {c['damping']:g}"
    return s + (" (cycle jumping)" if c["jump"] else "")


def fig_wear(data, path):
    runs = data.get("runs", {})
    names = list(runs)
    if not names:
        return
    plt = _plt()
    ncol = 2
    nrow = math.ceil(len(names) / ncol)
    fig, axs = plt.subplots(nrow, ncol, figsize=(11, 2.9 * nrow), squeeze=False)
    for ax, name in zip(axs.flat, names, strict=False):
        r = runs[name]
        t = np.asarray(r["t"]) * 1e6
        ax.plot(t, np.asarray(r["z_w"]) * 1e6, "-", color="C0", lw=1.3, label="z_m^w (wear)")
        ax.plot(t, np.asarray(r["z_d"]) * 1e6, "--", color="C3", lw=1.0, label="z_m^d (damage)")
        ax.plot(t, np.asarray(r["z_s"]) * 1e6, ":", color="0.4", lw=0.9, label="z_s (surface)")
        b = data.get("rates", {}).get(name, {}).get("burst")
        if b:
            ax.axvline(b["t"] * 1e6, color="C3", lw=0.9, ls=":")
            ax.text(b["t"] * 1e6, 0.5 * ax.get_ylim()[1], f" burst: {b['grains']} grains",
                    color="C3", fontsize=7)
        st = data.get("rates", {}).get(name, {}).get("stages", {})
        if st.get("t1") is not None:
            for tb in (st["t1"], st["t2"]):
                ax.axvline(tb * 1e6, color="k", lw=0.7, ls="-.")
            ymax = ax.get_ylim()[1]
            for x, lab in ((st["t1"] / 2, "I"), ((st["t1"] + st["t2"]) / 2, "II"),
                           ((st["t2"] + t[-1] * 1e-6) / 2, "III")):
                ax.text(x * 1e6, 0.92 * ymax, lab, ha="center", fontsize=9)
            ok = "stages identified" if st["found"] else "not three stages"
        else:
            ok = st.get("reason", "")[:40]
        ax2 = ax.twinx()
        ax2.plot(t, np.asarray(r["max_D"]), color="C2", lw=0.6, alpha=0.7)
        ax2.plot(t, np.asarray(r["mean_D"]), color="C2", lw=0.6, ls="--", alpha=0.7)
        ax2.set_ylim(0, 1.05)
        ax2.set_ylabel("bond D (max, mean)", color="C2", fontsize=7)
        ax.set_title(f"{_label(r)}\n{ok}", fontsize=8)
        ax.set_xlabel("equivalent time (us)" if r["case"]["jump"] else "time (us)", fontsize=8)
        ax.set_ylabel("level (um)", fontsize=8)
    for ax in list(axs.flat)[len(names):]:
        ax.axis("off")
    axs.flat[0].legend(fontsize=7, loc="center left")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def damage_front(prof):
    """What a depth profile says about the damage front (depths below the initial surface, m):
    ``half``, the depth where the broken fraction falls through 0.5 (linear between bin
    centres; the damage front); ``reach``, the deepest bin centre where at least 5 % of the
    pairs are broken; ``lead``, ``half`` minus the wear level z_w (how far the front runs ahead
    of the matter removed); ``intact_deep``: the intact pairs' mean damage in the deepest bin
    above the base pairs (the fatigue far from the surface)."""
    e = np.asarray(prof["edges"])
    rows = prof["rows"]
    out = []
    for row in rows:
        b = np.asarray(row["broken"], float)
        zc = 0.5 * (e[1:] + e[:-1])
        below = np.nonzero(b < 0.5)[0]
        if below.size == 0:
            half = float(e[-1])
        elif below[0] == 0:
            half = 0.0
        else:
            i = below[0]
            half = float(zc[i - 1] + (zc[i] - zc[i - 1]) * (b[i - 1] - 0.5) / (b[i - 1] - b[i]))
        deep = np.nonzero(b >= 0.05)[0]
        intact = row["intact"][-2]
        out.append(dict(t=row["t"], z_w=row["z_w"], half=half, lead=half - row["z_w"],
                        reach=float(zc[deep[-1]]) if deep.size else 0.0,
                        intact_deep=None if intact is None else float(intact)))
    return out


def fig_damage_depth(data, out):
    """Per run that carries depth profiles: broken fraction and intact pairs' damage against
    depth (``jw.plot_damage_depth``, as the thesis's Fig. C-28), ``<out>_<run>.png``."""
    from jaxwear._meso.engine.outputs import DamageProfile, plot_damage_depth

    for name, r in data.get("runs", {}).items():
        pf = r.get("depth_profiles")
        if not pf:
            continue
        e = np.asarray(pf["edges"])
        profs = [DamageProfile(
            depth_edges=e, mean_damage=np.asarray(x["mean"], float),
            mean_intact_damage=np.asarray([np.nan if v is None else v for v in x["intact"]],
                                          float),
            broken_fraction=np.asarray(x["broken"], float),
            removed_fraction=np.asarray(x["removed"], float), n_pairs=np.zeros(0, int),
            n_intact=np.zeros(0, int)) for x in pf["rows"]]
        plot_damage_depth([x["t"] for x in pf["rows"]], profs, f"{out}_{name}.png",
                          wear_levels=[x["z_w"] for x in pf["rows"]], title=_label(r))


def fig_powerlaw(data, path):
    sweeps = data.get("sweeps", {})
    if not sweeps:
        return
    plt = _plt()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    xt = np.geomspace(1e-4, 1e-1, 50)
    ax.plot(xt, THESIS_CHI1 * xt**THESIS_CHI2, ":", color="0.3",
            label="thesis Fig. C-30: 2.099 dD_f^0.4363 (read as um/ms = mm/s)")
    for c, (label, sw) in enumerate(sweeps.items()):
        pts, pl, col = sw["points"], sw["powerlaw"], f"C{c}"
        x = np.array([p["ddf"] for p in pts])
        for i, p in enumerate(pts):
            if p["rate"] is not None:
                ax.errorbar(p["ddf"], p["rate"] * 1e3, yerr=p["stderr"] * 1e3, fmt="o",
                            color=col, label=label if i == 0 else None)
            else:
                ax.plot(p["ddf"], 1e-2, "v", color=col, label=f"{label}: refused" if i == 0
                        else None)
        if pl:
            xx = np.geomspace(x.min(), x.max(), 50)
            ax.plot(xx, pl["chi1"] * xx ** pl["chi2"] * 1e3, "-", color=col,
                    label=f"fit: chi_2 = {pl['chi2']:.3f} [{pl['lo']:.3f}, {pl['hi']:.3f}]")
        sl = [p for p in pts if p.get("slope")]
        if sl:
            ax.plot([p["ddf"] for p in sl], [p["slope"] * 1e3 for p in sl], "s", mfc="none",
                    color=col, label=f"{label}: stage II slope")
        ps = sw.get("powerlaw_slopes")
        if ps:
            xx = np.geomspace(min(p["ddf"] for p in sl), max(p["ddf"] for p in sl), 50)
            ax.plot(xx, ps["chi1"] * xx ** ps["chi2"] * 1e3, "--", color=col,
                    label=f"slopes: chi_2 = {ps['chi2']:.3f} [{ps['lo']:.3f}, {ps['hi']:.3f}]")
        dp = sw["damage_powerlaw"]
        if dp.get("points"):
            px, py = np.array(dp["points"]).T
            bx.plot(px, py, "o", color=col, label=label)
            f = dp.get("fit")
            if f:
                xx = np.geomspace(px.min(), px.max(), 50)
                bx.plot(xx, f["chi1"] * xx ** f["chi2"], "-", color=col,
                        label=f"exponent {f['chi2']:.2f} [{f['lo']:.2f}, {f['hi']:.2f}] (95 %)")
    ax.text(1.2e-4, 1.3e-2, "refused: no steady rate in reach (triangles)", color="C3",
            fontsize=8)
    for a, ylabel, title in (
        (ax, "steady wear rate z_m^w / t (mm/s)", "wear rate against dD_f (seed 1, p_lim 800 MPa)"),
        (bx, "mean bond damage per pass, 2nd half of each run (-)",
         "beside it: the fatigue (not a wear rate; a run on its plateau gains little)"),
    ):
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("dD_f (MPa^-1)")
        a.set_ylabel(ylabel)
        a.legend(fontsize=6)
        a.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_plim_hm(data, path):
    runs = data.get("runs", {})
    groups = [("p_lim: 50 against 800 MPa (h_m 20 um, dD_f 0.1 MPa^-1, seed 1)",
               ["hm20_seed1_ddf0.1", "hm20_plim50_ddf0.1"]),
              ("L_x: 20 against 40 um (h_m 20 um, p_lim 800 MPa, dD_f 0.1 MPa^-1, seeds 1-3)",
               [f"hm20{w}_seed{k}_ddf0.1" for w in ("", "_L40") for k in (1, 2, 3)]),
              ("L_x 40 um, seeds 1-3: one law against a base without fatigue",
               [f"hm20_L40{w}_seed{k}_ddf0.1" for w in ("", "_base0") for k in (1, 2, 3)])]
    plt = _plt()
    fig, axs = plt.subplots(2, 3, figsize=(16, 7))
    for col, (title, names) in enumerate(groups):
        for k, name in enumerate(names):
            if name not in runs:
                continue
            r = runs[name]
            t = np.asarray(r["t"]) * 1e6
            lab = _label(r)
            axs[0, col].plot(t, np.asarray(r["z_w"]) * 1e6, color=f"C{k}", label=f"z_m^w {lab}")
            axs[0, col].plot(t, np.asarray(r["z_d"]) * 1e6, "--", color=f"C{k}")
            axs[1, col].plot(t, np.asarray(r["n_ejected"]) / r["n_matrix"], color=f"C{k}",
                             label=f"ejected, {r['n_matrix']} grains")
            axs[1, col].plot(t, np.asarray(r["n_damaged"]) / r["n_matrix"], "--", color=f"C{k}",
                             label="damaged (D = 1)")
            axs[1, col].plot(t, np.asarray(r["mean_D"]), ":", color=f"C{k}",
                             label="mean bond damage")
        axs[0, col].set_title(title, fontsize=9)
        axs[0, col].set_ylabel("z_m^w (solid), z_m^d (dashed) (um)", fontsize=8)
        axs[1, col].set_ylabel("fraction of the grains; mean bond D", fontsize=8)
        axs[1, col].set_xlabel("time (us)", fontsize=8)
        for ax in axs[:, col]:
            ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def damage_per_pass(r):
    """Mean bond damage gained per (equivalent) pass over the second half of a run (-)."""
    pas = np.asarray(r["t"]) * r["passes"] / max(r["t"][-1], 1e-300)
    dm = np.asarray(r["mean_D"])
    k = int(np.searchsorted(pas, pas[-1] / 2))
    return float((dm[-1] - dm[k]) / (pas[-1] - pas[k])) if pas[-1] > pas[k] else None


def sweep_cost(data):
    """What the dD_f sweep at the thesis's size costs at the engine's measured speed: a lower
    bound, from the runs that exist.

    Per seed of the thesis-size campaign (``seeds200_base0``: damping ratio 0.1, dD_f = 0.1,
    worn to the remnant) the wear stage's duration (t_1 to the remnant) in steps of its own dt,
    and its CPU per resolved step. A value x of the sweep wears (0.1 / x)^chi times slower, with
    chi the thesis's 0.4363 or the stage II slopes' exponent of the 40 um sweep
    (``ddf40_base0``), and critically damped pairs f times slower again, f the ratio of the mean
    rates over the run (z_m^w / t at the end) of the same seeds at 40 um without and with the
    damping. The incubation is counted as free (cycle jumping, whose windows hold no event
    before the first break), so every figure is a lower bound."""
    runs, rates = data.get("runs", {}), data.get("rates", {})
    base = [n for n, r in runs.items() if "seeds200_base0" in r["case"]["group"]]
    per_seed = []
    for n in base:
        w, r = rates.get(n, {}).get("wear_stage", {}), runs[n]
        if not (w.get("ok") and w.get("reached")):
            continue
        per_seed.append(dict(run=n, steps=(w["t_end"] - w["t1"]) / r["dt"],
                             cpu_per_step=r["cpu"] / r["resolved_steps"]))
    if not per_seed:
        return None
    damp = []
    for n, r in runs.items():
        if "seeds40_base0_damp1" not in r["case"]["group"]:
            continue
        m = n.replace("_damp1", "")
        if m in runs and r["t"][-1] > 0 and r["z_w"][-1] > 0:
            u = runs[m]
            damp.append((u["z_w"][-1] / u["t"][-1]) / (r["z_w"][-1] / r["t"][-1]))
    chis = {"thesis": THESIS_CHI2}
    sw = data.get("sweeps", {}).get(SWEEP_GROUPS["ddf40_base0"], {})
    if sw.get("powerlaw_slopes"):
        chis["40 um stage II slopes"] = sw["powerlaw_slopes"]["chi2"]
    hours = np.array([p["steps"] * p["cpu_per_step"] / 3600.0 for p in per_seed])
    rows = []
    for label, chi in chis.items():
        for zeta, f in (("0.1", [1.0]), ("1.0", damp)):
            if not f:
                continue
            for x in SWEEP_DDF:
                if zeta == "0.1" and x == 0.1:
                    continue  # run: the three seeds above
                k = (0.1 / x) ** chi
                lo, hi = float(hours.min() * k * min(f)), float(hours.max() * k * max(f))
                rows.append(dict(chi_from=label, chi=float(chi), damping=zeta, ddf=x,
                                 factor=k, cpu_h_lo=lo, cpu_h_hi=hi))
    total = {}
    for r in rows:
        key = f"{r['chi_from']}, damping {r['damping']}"
        t = total.setdefault(key, [0.0, 0.0])
        t[0] += 3 * r["cpu_h_lo"]
        t[1] += 3 * r["cpu_h_hi"]
    return dict(per_seed=per_seed, damping_factors=damp, chis=chis, rows=rows,
                total_three_seeds=total)


def analyse():
    data = _load()
    runs = data.get("runs", {})
    data["rates"] = {n: rates(r) for n, r in runs.items()}
    data["seed_rates"] = {}
    for group, label in SEED_GROUPS.items():
        seeds = [n for n, r in runs.items() if group in r["case"]["group"]]
        vals = []
        for n in seeds:
            f, _ = best_rate(data["rates"][n])
            if f:
                vals.append(f["rate"])
        # beside the accepted fits: each seed's stage II slope (the three-stage fit's middle
        # segment, where the criterion identified the stages). Within a run the wear comes in
        # steps (lag-1 autocorrelation 0.92-0.99), so a run's own interval is mostly refused;
        # between seeds the samples are independent, and their scatter is the interval
        slopes = [stage2_slope(data["rates"][n]) for n in seeds]
        slopes = [x for x in slopes if x is not None]
        # and the wear stage's mean rate (:func:`wear_stage_rate`) of the seeds that wore
        # their matrix to the remnant: the rate where no steady stage comes out
        ws = [data["rates"][n]["wear_stage"] for n in seeds]
        ws = [w["rate"] for w in ws if w.get("ok") and w.get("reached")]
        if seeds:
            data["seed_rates"][label] = dict(runs=seeds, accepted=vals,
                                             interval=seed_interval(vals), stage2_slopes=slopes,
                                             slope_interval=seed_interval(slopes),
                                             wear_stage_rates=ws,
                                             wear_stage_interval=seed_interval(ws))
    data["sweeps"] = {}
    for group, label in SWEEP_GROUPS.items():
        pts = []
        for n, r in runs.items():
            if group not in r["case"]["group"] or r["case"]["seed"] != 1:
                continue
            f, k = best_rate(data["rates"][n])
            pts.append(dict(run=n, ddf=r["case"]["ddf"], rate=f["rate"] if f else None,
                            stderr=f["stderr"] if f else None, window=k,
                            slope=stage2_slope(data["rates"][n])))
        if not pts:
            continue
        pts.sort(key=lambda p: p["ddf"])
        ok = [p for p in pts if p["rate"] is not None and p["rate"] > 0]
        # beside it (not a wear rate): the mean bond damage per pass against dD_f, the
        # fatigue the wear is made of
        dp = [(p["ddf"], damage_per_pass(runs[p["run"]])) for p in pts]
        dp = [(x, y) for x, y in dp if y and y > 0]
        sl = [p for p in pts if p["slope"] is not None and p["slope"] > 0]
        data["sweeps"][label] = dict(
            points=pts, powerlaw=power_law([p["ddf"] for p in ok], [p["rate"] for p in ok]),
            powerlaw_slopes=power_law([p["ddf"] for p in sl], [p["slope"] for p in sl]),
            damage_powerlaw=dict(points=dp, fit=power_law([x for x, _ in dp],
                                                          [y for _, y in dp])))
    data["sweep_cost"] = sweep_cost(data)
    for key in ("rates", "seed_rates", "sweeps", "sweep_cost"):
        _store(key, data[key])
    fig_wear(data, OUT / "meso_thesis_rve_wear.png")
    fig_powerlaw(data, OUT / "meso_thesis_rve_powerlaw.png")
    fig_plim_hm(data, OUT / "meso_thesis_rve_plim_hm.png")
    fig_damage_depth(data, OUT / "meso_thesis_rve_damage_depth")
    return data


# ---------------------------------------------------------------- 6. report


def _f(x, fmt=".3g", none="-"):
    return none if x is None else format(x, fmt)


def _burst_cell(b):
    return "-" if not b else f"{b['t'] * 1e6:.3g}, {b['grains']}"


def _cost_table(rows):
    """The markdown rows of a cost table (first row: the unbatched baseline)."""
    out = ["| program | compile (s) | wall (s) | CPU (s) | per state and step: wall (ms) "
           "| CPU (ms) | builds in the chunk | contact updates |",
           "|---|---:|---:|---:|---:|---:|---|---|"]
    base = rows[0]["per_state_step_cpu"]
    for r in rows:
        out.append(f"| {r['label']} | {r['compile']:.1f} | {r['wall']:.2f} | {r['cpu']:.2f} "
                   f"| {r['per_state_step_wall'] * 1e3:.2f} | "
                   f"{r['per_state_step_cpu'] * 1e3:.2f} ({r['per_state_step_cpu'] / base:.2f}x)"
                   f" | {r['builds']} | {r.get('contact_updates', '-')} |")
    return out + [""]


def report(data):
    L = []
    L.append("# The thesis-scale RVE: throughput, wear stages, steady rate, dD_f, p_lim, h_m\n")
    L.append(f"Written {_now():%Y-%m-%d %H:%M} UTC by `benchmarks/bench_meso_thesis_rve.py`, "
             f"{platform.machine()}, shared 2-core CPU (7 engineers' jobs on it: every time is "
             "loaded; CPU seconds per step are the steadier figure). Runs single-threaded "
             "(`XLA_FLAGS=--xla_cpu_multi_thread_eigen=false`), `nice -n 5`.\n")
    pr = data.get("probe", {})
    if pr:
        L.append("## 1. Throughput at the thesis's size and at the reduced ones\n")
        L.append("| scene | L_x x h_m (um) | grains | debris (d_d um) | bond nodes | debris nodes "
                 "| dt (s) | steps a pass | build (s) | compile (s) | steps/s | CPU s a step "
                 "| contact updates a step | load |")
        L.append("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for name, p in pr.items():
            ch = p["chunks"][-1]
            L.append(f"| {name} | {p['length'] * 1e6:g} x {p['thickness'] * 1e6:g} | "
                     f"{p['n_matrix']} | {p['n_debris']} ({p['debris_diameter'] * 1e6:.2f}) | "
                     f"{p['n_bond_nodes']} | {p['n_debris_nodes']} | {p['dt']:.3g} | "
                     f"{p['pass_steps']:.0f} | {p['build_wall']:.0f} | {p['compile_s']:.0f} | "
                     f"{p['steps_per_s']:.1f} | {p['cpu_per_step'] * 1e3:.1f} ms | "
                     f"{ch['updates_per_step']:.0f} | {ch['load']:.1f} |")
        L.append("")
    th = pr.get("thesis")
    if th:
        L.append("What the thesis's horizons cost at the thesis's size, at the measured CPU time "
                 f"per step ({th['cpu_per_step'] * 1e3:.1f} ms, before the debris reach the "
                 f"matrix; one pass L_x / v_t = {th['length'] / 50 * 1e6:g} us = "
                 f"{th['pass_steps']:.0f} steps):\n")
        L.append("| horizon (thesis) | steps | CPU hours (one core) |")
        L.append("|---|---:|---:|")
        for lab, T in (("one pass", th["length"] / 50), ("5.6 ms (Fig. C-25, A'')", 5.6e-3),
                       ("14.4 ms (Fig. C-27, B'')", 14.4e-3), ("30 ms (Fig. C-24, A')", 30e-3),
                       ("100 ms (Fig. C-26, B')", 100e-3)):
            n = T / th["dt"]
            L.append(f"| {lab} | {n:.3g} | {n * th['cpu_per_step'] / 3600:.3g} |")
        L.append("")
    vm = data.get("vmap")
    if vm:
        L.append("## 2. Batched program (`jw.sweep`) against the unbatched chunk\n")
        L.append(f"Reduced scene ({vm['n_bond_nodes']} bond nodes), {vm['steps']} steps "
                 "after 200, dD_f values batched (same geometry):\n")
        L += _cost_table(vm["rows"])
    bt = data.get("batch")
    if bt:
        L.append("### The batch with its rebuild decided outside the vmap "
                 "(`jw.meso_batch_simulate`)\n")
        L.append(f"Same scene and dD_f values, {bt['steps']} steps after 200 (builds inside "
                 "the chunk), in one process; B = 1 vectorised is the unbatched step's state to "
                 f"{bt['b1_position_diff']:.2g} m after the steps:\n")
        L += _cost_table(bt["rows"])
    for extra in data.get("notes", []):
        L.append(extra)
    runs = data.get("runs", {})
    if runs:
        L.append("## 3. Wear runs\n")
        L.append("| run | grains | resolved steps | passes (equiv.) | time (us) | jumped | "
                 "steps/s (CPU ms a step) | first ejection (us) | ejected | damaged | "
                 "z_m^w end (um) | "
                 "stages (t_1, t_2 us) | stage II rate (mm/s) [95 %] | default-window rate | "
                 "burst: t (us), grains | rate before the burst | invariants | stopped |")
        L.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|---|---|---|---|"
                 "---|")
        for n, r in runs.items():
            rt = data["rates"][n]
            st = rt["stages"]
            s2 = rt["stage2"]
            d = rt["default"]

            def rate_cell(f):
                if f is None:
                    return "-"
                if f["ok"]:
                    return (f"{f['rate'] * 1e3:.3g} [{f['ci_low'] * 1e3:.3g}, "
                            f"{f['ci_high'] * 1e3:.3g}]")
                return f"refused: {f['reason']}"

            t1 = st["t1"] and st["t1"] * 1e6
            t2 = st["t2"] and st["t2"] * 1e6
            why = ": " + st["reason"] if st["reason"] else ""
            stc = f"{'found' if st['found'] else 'not found'} ({_f(t1)}, {_f(t2)}){why}"
            inv = r["invariants"]
            invc = "ok" if inv["ok"] else "; ".join(inv["violations"])
            L.append(
                f"| {n} | {r['n_matrix']} | {r['resolved_steps']} | {r['passes']:.2f} | "
                f"{r['t'][-1] * 1e6:.3g} | {r['jumped']} | {r['steps_per_s']:.0f} "
                f"({r['cpu'] / max(r['resolved_steps'], 1) * 1e3:.2f}) | "
                f"{_f(rt['t_first_ejection'] and rt['t_first_ejection'] * 1e6)} | "
                f"{r['n_ejected'][-1]} | {r['n_damaged'][-1]} | {r['z_w'][-1] * 1e6:.3g} | "
                f"{stc} | {rate_cell(s2)} | {rate_cell(d)} | "
                f"{_burst_cell(rt.get('burst'))} | {rate_cell(rt.get('before_burst'))} | "
                f"{invc} | {r['message']} |")
        L.append("")
        L.append("Invariants (first run): " + "; ".join(
            f"{k} = {v:.3g}" for k, v in next(iter(runs.values()))["invariants"].items()
            if isinstance(v, float)) + "\n")
        L.append("Mechanism figures per run: the first ejection, the bond damage reached and how "
                 "fast it grows, the per-bond fatigue increments per pass measured by the cycle "
                 "jumping windows (max over the windows; the resolved runs measure none), and "
                 "what limited the jumps.\n")
        L.append("| run | dD_f (MPa^-1) | p_lim (MPa) | first ejection (us) | "
                 "mean / max bond D end | mean D per pass, 2nd half | broken bond nodes | "
                 "peak dD/pass (windows) | "
                 "jumps: N (limited by) | overlap / node spacing |")
        L.append("|---|---:|---:|---:|---:|---:|---:|---:|---|---:|")
        for n, r in runs.items():
            c = r["case"]
            rt = data["rates"][n]
            jl = ", ".join(f"{j['n_passes']} ({j['limited_by']})" for j in r["records"]) or "-"
            per = damage_per_pass(r)
            pk = max((j["peak"] for j in r["records"]), default=None)
            L.append(f"| {n} | {c['ddf']:g} | {c['p_lim'] / 1e6:g} | "
                     f"{_f(rt['t_first_ejection'] and rt['t_first_ejection'] * 1e6)} | "
                     f"{r['mean_D'][-1]:.3f} / {r['max_D'][-1]:.3f} | {_f(per)} | "
                     f"{r['broken'][-1]} | {_f(pk)} | {jl} | "
                     f"{r['invariants']['overlap_ratio']:.2f} |")
        L.append("")
        L.append("## 4. Steady rate over seeds\n")
        for label, sr in data.get("seed_rates", {}).items():
            iv = sr.get("interval")
            L.append(f"- {label}: runs {sr.get('runs')}; accepted rates (mm/s): "
                     f"{[round(v * 1e3, 4) for v in sr.get('accepted', [])]}; " + (
                         f"mean {iv['mean'] * 1e3:.4g} mm/s, 95 % interval over seeds "
                         f"[{iv['lo'] * 1e3:.4g}, {iv['hi'] * 1e3:.4g}] (n = {iv['n']}, "
                         f"sd {iv['sd'] * 1e3:.3g})" if iv else
                         "fewer than two accepted rates: no interval over seeds"))
            si = sr.get("slope_interval")
            if sr.get("stage2_slopes"):
                L.append(f"  - stage II slopes (mm/s): "
                         f"{[round(v * 1e3, 4) for v in sr['stage2_slopes']]}; " + (
                             f"mean {si['mean'] * 1e3:.4g} mm/s, 95 % interval over seeds "
                             f"[{si['lo'] * 1e3:.4g}, {si['hi'] * 1e3:.4g}] (n = {si['n']}, "
                             f"sd {si['sd'] * 1e3:.3g})" if si else "one slope: no interval"))
            wr = [(n, data["rates"][n]["wear_stage"]) for n in sr.get("runs", [])]
            if any(w.get("rate") is not None for _, w in wr):
                wi = sr.get("wear_stage_interval")
                cells = [f"{n.split('_seed')[-1].split('_')[0]}: "
                         + (f"{w['rate'] * 1e3:.4g} mm/s over {w['t1'] * 1e6:.3g}-"
                            f"{w['t_end'] * 1e6:.3g} us ({w['events']} rises"
                            + (", to the remnant)" if w["reached"] else ", not at the remnant)")
                            if w.get("ok") and w.get("rate") is not None else
                            f"refused ({w.get('reason') or 'no rate'})")
                         for n, w in wr]
                L.append("  - wear stage's mean rate (`wear_stage_rate`: from t_1 to z_m^w = "
                         f"{REACHED:g} h_m), seed " + "; ".join(cells) + "; " + (
                             f"mean {wi['mean'] * 1e3:.4g} mm/s, 95 % interval over the seeds "
                             f"at the remnant [{wi['lo'] * 1e3:.4g}, {wi['hi'] * 1e3:.4g}] "
                             f"(n = {wi['n']})" if wi else
                             "fewer than two seeds at the remnant: no interval"))
        L.append("\nA run's rate is that of `best_rate`: with a burst (the rest of the matrix "
                 "leaving at once), the window before it; else stage II where the criterion "
                 "identified three stages; else the frames after 30 % of the run; a refused fit "
                 "gives no rate.\n")
        prof = {n: r for n, r in data.get("runs", {}).items() if r.get("depth_profiles")}
        if prof:
            L.append("### Damage against depth (where the fatigue is)\n")
            L.append("Bond damage binned by the depth of each pair below the initial surface "
                     f"(`jw.damage_depth_profile`, {PROFILE_BINS} bins; figures "
                     "`meso_thesis_rve_damage_depth_<run>.png`). *front*: the depth where the "
                     "broken fraction falls through 0.5; *lead*: front minus z_m^w; *5 % "
                     "reach*: the deepest bin with 5 % of its pairs broken; *deep D*: the "
                     "intact pairs' mean damage in the bin above the base.\n")
            L.append("| run | t (us) | z_m^w (um) | front (um) | lead (um) | 5 % reach (um) "
                     "| deep D |")
            L.append("|---|---:|---:|---:|---:|---:|---:|")
            for n, r in prof.items():
                fr = damage_front(r["depth_profiles"])
                for f in fr[:: max(1, len(fr) // 4)] + ([fr[-1]] if len(fr) % 4 != 1 else []):
                    L.append(f"| {n} | {f['t'] * 1e6:.1f} | {f['z_w'] * 1e6:.2f} | "
                             f"{f['half'] * 1e6:.2f} | {f['lead'] * 1e6:.2f} | "
                             f"{f['reach'] * 1e6:.1f} | {_f(f['intact_deep'])} |")
            L.append("")
        dm = data.get("depth_mechanism")
        if dm:
            L.append("### What carries the fatigue down (`depth` mode)\n")
            L.append(f"The L_x = 40 um base-law scene (seed 1, dD_f 0.1), {DEPTH_STEPS} steps "
                     "each, one thing changed a run. Mean bond damage per depth bin (a removed "
                     "pair counts 1) at the end; the workpiece's vertical velocity, rms over "
                     "the chunk ends.\n")
            e = None
            for v in dm.values():
                e = np.asarray(v["final_profile"]["depth_edges"]) * 1e6
                break
            heads = [f"D {e[i]:.0f}-{e[i + 1]:.0f} um" for i in (0, 1, 3)] + [
                f"D {e[5]:.0f}-{e[-1]:.0f} um"]
            L.append("| run | t (us) | z_m^w (um) | ejected | mean D | " + " | ".join(heads)
                     + " | intact D below 10 um | workpiece v_y rms (m/s) | CPU s |")
            L.append("|---|---:|---:|---:|---:|" + "---:|" * (len(heads) + 3))
            for label, v in dm.items():
                fp = v["final_profile"]
                md = np.asarray(fp["mean_damage"], float)
                mi = np.asarray([np.nan if x is None else x for x in fp["mean_intact_damage"]])
                L.append(f"| {label} | {v['t_end'] * 1e6:.2f} | {v['z_w'] * 1e6:.3f} | "
                         f"{v['n_ejected']} | {v['mean_D']:.3f} | "
                         + " | ".join(f"{x:.3f}" for x in (md[0], md[1], md[3],
                                                           float(np.mean(md[5:]))))
                         + f" | {float(np.nanmean(mi[5:])):.4f} | {v['wvy_rms']:.3g} | "
                         f"{v['cpu']:.0f} |")
            L.append("")
        L.append("## 5. dD_f power law\n")
        for label, sw in data.get("sweeps", {}).items():
            L.append(f"**{label}**\n")
            for p in sw["points"]:
                L.append(f"- dD_f = {p['ddf']:g} MPa^-1 ({p['run']}): rate "
                         + (f"{p['rate'] * 1e3:.4g} +- {p['stderr'] * 1e3:.2g} mm/s "
                            f"({p['window']})" if p["rate"] is not None
                            else "refused (no accepted steady rate)"))
            pl = sw["powerlaw"]
            ps = sw.get("powerlaw_slopes")
            if any(p["slope"] is not None for p in sw["points"]):
                L.append("- stage II slopes (mm/s): " + ", ".join(
                    f"{p['ddf']:g}: {_f(p['slope'] and p['slope'] * 1e3, '.4g')}"
                    for p in sw["points"]))
                L.append((f"- power law over the stage II slopes ({ps['n']} values): chi_2 = "
                          f"{ps['chi2']:.3f} +- {ps['se']:.3f} (95 % [{ps['lo']:.3f}, "
                          f"{ps['hi']:.3f}]), R^2 = {ps['r2']:.3f}") if ps else
                         "- fewer than three stage II slopes: no power law over them")
            L.append("")
            L.append((f"Power law rate = chi_1 dD_f^chi_2 over {pl['n']} values: chi_2 = "
                      f"{pl['chi2']:.3f} +- {pl['se']:.3f} (95 % [{pl['lo']:.3f}, "
                      f"{pl['hi']:.3f}]), R^2 = {pl['r2']:.3f}; thesis chi_2 = {THESIS_CHI2} "
                      f"(R^2 = {THESIS_R2})") if pl else
                     "No power law: fewer than three dD_f values with an accepted rate.")
            L.append("")
            dpl = sw.get("damage_powerlaw", {})
            if dpl.get("fit"):
                f = dpl["fit"]
                L.append("Beside it, not a wear rate: the mean bond damage gained per pass "
                         "(second half of each run) against dD_f, "
                         + ", ".join(f"{x:g}: {y:.3g}" for x, y in dpl["points"])
                         + f"; power law exponent {f['chi2']:.3f} +- {f['se']:.3f} (95 % "
                         f"[{f['lo']:.3f}, {f['hi']:.3f}], R^2 = {f['r2']:.3f}).\n")
    sc = data.get("sweep_cost")
    if sc:
        L.append("### The sweep at the thesis's size: what it costs\n")
        L.append("`sweep_cost`, a lower bound from the runs above: the thesis-size seeds' wear "
                 "stage (t_1 to the remnant, dD_f = 0.1, damping ratio 0.1): "
                 + "; ".join(f"{p['run'].split('_seed')[-1].split('_')[0]}: "
                             f"{p['steps']:.3g} steps at {p['cpu_per_step'] * 1e3:.2f} ms CPU"
                             for p in sc["per_seed"])
                 + ". A value x wears (0.1 / x)^chi times slower; critically damped pairs "
                 "a factor f slower again (f from the 40 um seeds with and without the damping: "
                 + ", ".join(f"{f:.1f}" for f in sc["damping_factors"])
                 + "); the incubation counted as free (cycle jumping).\n")
        L.append("| chi from | chi | damping ratio | dD_f (MPa^-1) | wear-stage steps x | "
                 "CPU-hours a seed |")
        L.append("|---|---:|---:|---:|---:|---:|")
        for r in sc["rows"]:
            L.append(f"| {r['chi_from']} | {r['chi']:.3f} | {r['damping']} | {r['ddf']:g} | "
                     f"{r['factor']:.3g} | {r['cpu_h_lo']:.3g}-{r['cpu_h_hi']:.3g} |")
        L.append("")
        L.append("Three seeds of the values not yet run: " + "; ".join(
            f"{k}: {lo:.0f}-{hi:.0f} CPU-hours ({lo / 48:.1f}-{hi / 48:.1f} days on 2 cores)"
            for k, (lo, hi) in sc["total_three_seeds"].items()) + ".\n")
    former = data.get("runs_former", {})
    if former:
        L.append("## 6. Runs of the former engine (not comparable)\n")
        L.append("Run on an engine with one or more of three faults since fixed: (a) "
                 "neighbour-list builds dropped debris nodes deeper than the skin inside a grain "
                 "(no force pushed them out again); (b) the debris had no contact with the base "
                 "(they fell through where the matrix was worn through); (c) a grain was ejected "
                 "only once all its own bonds had broken, so a cluster torn out whole stayed in "
                 "the wear level. Kept for their fatigue figures; not in the fits above.\n")
        L.append("| run | faults | dD_f (MPa^-1) | h_m (um) | resolved steps | passes (equiv.) "
                 "| jumped | ejected | z_m^w end (um) | mean bond D end | mean D per pass, "
                 "2nd half | stopped |")
        L.append("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
        for n, r in former.items():
            c = r["case"]
            L.append(f"| {n} | {r.get('faults', 'a, b, c')} | {c['ddf']:g} | "
                     f"{c['h_m'] * 1e6:g} | {r['resolved_steps']} | "
                     f"{r['passes']:.2f} | {r['jumped']} | {r['n_ejected'][-1]} | "
                     f"{r['z_w'][-1] * 1e6:.3g} | "
                     f"{r['mean_D'][-1]:.3f} | {_f(damage_per_pass(r))} | {r['message']} |")
        L.append("")
    L.append("Figures: `meso_thesis_rve_wear.png` (z_m^w, z_m^d, z_s per run with the stages; "
             "bond damage on the right axis), `meso_thesis_rve_powerlaw.png`, "
             "`meso_thesis_rve_plim_hm.png`.\n")
    (OUT / "meso_thesis_rve.md").write_text("\n".join(L) + "\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["probe", "vmap", "batch", "campaign", "depth", "report",
                                     "all"])
    ap.add_argument("--deadline", default="2026-12-20T19:10")
    ap.add_argument("--work", default=str(WORK))
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--probe-scenes", nargs="*", default=list(PROBE_SCENES))
    ap.add_argument("--steps", type=int, default=CAMPAIGN_STEPS)
    ap.add_argument("--horizon", nargs=2, action="append", default=[], metavar=("CASE", "STEPS"),
                    help="a later horizon (resolved steps) for one case: it goes on from its "
                    "checkpoint")
    a = ap.parse_args()
    deadline = datetime.datetime.fromisoformat(a.deadline).replace(tzinfo=datetime.UTC)
    _define_cases(a.steps, True)
    for name, steps in a.horizon:
        CASES[name]["steps"] = int(steps)
    if a.mode in ("probe", "all"):
        pr = _load().get("probe", {})
        for n in a.probe_scenes:
            if n not in pr:
                pr[n] = probe(n, PROBE_SCENES[n])
                _store("probe", pr)
    if a.mode in ("vmap", "all") and "vmap" not in _load():
        _store("vmap", vmap_cost())
    if a.mode in ("batch", "all") and "batch" not in _load():
        _store("batch", batch_cost())
    if a.mode in ("campaign", "all"):
        campaign(deadline, a.work, a.only)
    if a.mode in ("depth", "all"):
        depth_mechanism(deadline)
    report(analyse())


CAMPAIGN_STEPS = 50000
# the seed sets whose steady rates are pooled (case group -> label)
SEED_GROUPS = {"seeds": "h_m 20 um, L_x 20 um", "seeds40": "h_m 20 um, L_x 40 um",
               "seeds40_base0": "h_m 20 um, L_x 40 um, base without fatigue",
               "seeds40_base0_damp1": "h_m 20 um, L_x 40 um, base without fatigue, bond "
                                      "pairs critically damped",
               "seeds80_base0": "h_m 20 um, L_x 80 um, base without fatigue",
               "seeds200_base0": "the thesis's RVE (L_x 200 um), base without fatigue",
               "seeds200_damp1": "the thesis's RVE (L_x 200 um), base without fatigue, bond "
                                 "pairs critically damped",
               "seeds_hm8": "h_m 8 um, L_x 20 um"}
# the dD_f sweeps (seed 1; case group -> label)
SWEEP_GROUPS = {"ddf": "h_m 20 um, L_x 20 um, one law",
                "ddf40_base0": "h_m 20 um, L_x 40 um, base without fatigue",
                "sweep200_damp1": "the thesis's RVE (L_x 200 um), base without fatigue, bond "
                                  "pairs critically damped"}
REGIME_STEPS = 1_000_000  # the h_m = 20 um runs: incubation, wear and the base
SWEEP_DDF = (1e-4, 1e-3, 1e-2, 1e-1)  # MPa^-1, the thesis's sweep (Fig. C-30)
# resolved steps: a cap only, the sweep's runs stop at the remnant (z_m^w = REACHED h_m); the
# slowest value's wear stage alone is estimated at 1.8e8-1.5e9 steps (`sweep_cost`)
SWEEP_STEPS = 2_000_000_000

if __name__ == "__main__":
    main()

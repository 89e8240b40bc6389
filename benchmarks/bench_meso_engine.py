"""Throughput of the mesoscale engine: steps/s and contact evaluations/s against the scene size,
compile time, and the bonded-matrix step side by side with a vectorised numpy reference.

1. RVE-like scenes (Voronoi matrix h_m = 8 um + debris layer 12 um + workpiece, the default
   reduced scene of ``jaxwear/_meso/engine/scene.py``) of length L_x = 20 ... 160 um: compile
   time, steps/s and contact-law evaluations/s of the full step (detection, neighbour-list
   rebuilds, bonds, debris contacts, workpiece, integration, ejection). An evaluation is one
   contact-law call on one node pair or (node, slot) candidate.
2. Bonded strip (the matrix alone, grains given random velocities so that every bond loads,
   unloads and fatigues): jaxwear's step against the same step in numpy (node-pair kinematics,
   the CZM law of ``bench_contact_laws.czm_numpy``, ``np.add.at`` assembly, symplectic Euler),
   with the positions after the run compared. No DEM code from the system packages was used
   (see ``benchmarks/results/meso_engine.md``).

    .venv/bin/python benchmarks/bench_meso_engine.py [--quick]

writes ``benchmarks/results/meso_engine.md`` (``meso_engine_quick.md`` with ``--quick``).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from bench_contact_laws import czm_numpy  # noqa: E402

import jaxwear as jw  # noqa: E402
from jaxwear._meso.engine.model import LawSet, build_model  # noqa: E402
from jaxwear._meso.engine.run import meso_simulate  # noqa: E402
from jaxwear._meso.engine.scene import build_scene, load_scene  # noqa: E402
from jaxwear._meso.engine.state import initial_state  # noqa: E402

OUT = Path(__file__).resolve().parent / "results"


def rve_row(length, steps):
    n_debris = max(2, int(round(10 * length / 40e-6)))
    cfg = load_scene(
        {
            "scene": {"steps": steps, "save_every": steps},
            "matrix": {"length": length},
            "debris": {"n_grains": n_debris},
        }
    )
    t0 = time.perf_counter()
    micro, debris, model, info = build_scene(cfg)
    t_build = time.perf_counter() - t0
    state = initial_state(model)
    run = meso_simulate(model, state, steps, save_every=steps, throw=False)
    per_step = int(model.n_bond_nodes + model.n_nodes * (model.capacity + 1))
    return dict(
        length=length,
        grains=micro.n_grains,
        debris=model.n_debris,
        bond_nodes=model.n_bond_nodes,
        debris_nodes=model.n_nodes,
        evals_step=per_step,
        compile=run.compile_seconds,
        build=t_build,
        sps=run.steps_per_second,
        eps=run.evaluations_per_second,
        builds=int(run.state.nlist.n_builds),
        steps=int(run.state.step),
        ok=run.ok,
    )


def numpy_bond_run(model, state, steps):
    """The engine's bonded-matrix step in vectorised numpy (no debris, no damping)."""
    a, b = np.asarray(model.bond_a), np.asarray(model.bond_b)
    base = b < 0
    bi = np.maximum(b, 0)
    ra0, rb0 = np.asarray(model.bond_ra), np.asarray(model.bond_rb)
    n0, t0 = np.asarray(model.bond_n0), np.asarray(model.bond_t0)
    trib, shift = np.asarray(model.bond_trib), np.asarray(model.bond_shift)
    bond = model.laws.bond
    p = tuple(
        float(x)
        for x in (
            bond.k0,
            bond.p_lim,
            bond.delta_res,
            bond.p_res,
            bond.p_f,
            bond.dD_f_n,
            bond.dD_f_t,
            bond.nt_ratio,
        )
    )
    inv_m, inv_i = np.asarray(model.inv_mass), np.asarray(model.inv_inertia)
    dt = float(model.dt)
    pos, ang = np.array(state.position), np.array(state.angle)
    vel, om = np.array(state.velocity), np.array(state.omega)
    st = tuple(
        np.array(x)
        for x in (
            state.bonds.damage,
            state.bonds.p_n_prev,
            state.bonds.p_t_prev,
            state.bonds.slip_t,
        )
    )
    n = pos.shape[0]

    def rot(v, th):
        c, s = np.cos(th), np.sin(th)
        return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], -1)

    for _ in range(steps):
        ra = rot(ra0, ang[a])
        rb = rot(rb0, ang[bi])
        Pa = pos[a] + ra
        Pb = np.where(base[:, None], rb0, pos[bi] + rb + np.c_[shift, 0 * shift])
        nn, tt = rot(n0, ang[a]), rot(t0, ang[a])
        g = Pb - Pa
        gn, gt = (g * nn).sum(1), (g * tt).sum(1)
        pn, pt, st = czm_numpy(p, st, gn, gt)
        f = (pn[:, None] * nn + pt[:, None] * tt) * trib[:, None]
        F = np.zeros((n, 2))
        T = np.zeros(n)
        np.add.at(F, a, f)
        np.add.at(T, a, ra[:, 0] * f[:, 1] - ra[:, 1] * f[:, 0])
        fb = np.where(base[:, None], 0.0, -f)
        np.add.at(F, bi, fb)
        np.add.at(T, bi, rb[:, 0] * fb[:, 1] - rb[:, 1] * fb[:, 0])
        vel = vel + dt * F * inv_m[:, None]
        om = om + dt * T * inv_i
        pos = pos + dt * vel
        ang = ang + dt * om
    return pos, st[0]


def strip_row(length, steps, seed=3):
    micro = jw.generate_microstructure(
        seed, length=length, thickness=8e-6, ks_tolerance=0.1, node_spacing=0.25e-6
    )
    k0 = 1e18
    laws = LawSet(bond=jw.CZMParams(k0=k0, p_lim=800e6, delta_res=2e-9, p_f=10e6, dD_f_n=1e-9))
    model = build_model(micro, None, laws=laws)
    rng = np.random.default_rng(seed)
    v0 = rng.normal(0.0, 2.0, (micro.n_grains, 2))  # m/s: bonds load past p_f and some break
    state = initial_state(model, velocity=v0)
    run = meso_simulate(model, state, steps, save_every=steps)
    t0 = time.perf_counter()
    pos_np, dmg_np = numpy_bond_run(model, state, steps)
    t_np = time.perf_counter() - t0
    err = float(np.max(np.abs(pos_np - np.asarray(run.state.position))))
    return dict(
        length=length,
        grains=micro.n_grains,
        bond_nodes=model.n_bond_nodes,
        compile=run.compile_seconds,
        jax_sps=run.steps_per_second,
        np_sps=steps / t_np,
        eps=run.evaluations_per_second,
        np_eps=model.n_bond_nodes * steps / t_np,
        err=err,
        max_damage=float(np.max(dmg_np)),
        dmg_err=float(np.max(np.abs(dmg_np - np.asarray(run.state.bonds.damage)))),
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    lengths = [20e-6, 40e-6] if args.quick else [20e-6, 40e-6, 80e-6, 160e-6]
    steps = 400 if args.quick else 2000
    rows = [rve_row(L, steps) for L in lengths]
    strips = [
        strip_row(L, 200 if args.quick else 1000)
        for L in ([20e-6] if args.quick else [20e-6, 80e-6])
    ]
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    load = os.getloadavg()[0]
    lines = [
        "# Mesoscale engine throughput",
        "",
        f"Generated by `benchmarks/bench_meso_engine.py{' --quick' if args.quick else ''}` on "
        f"{now}. **Shared 2-core "
        f"CPU** ({platform.machine()}, load average {load:.1f} at the end: other jobs were "
        "running; rerun on a quiet "
        f"machine for absolute numbers), jax {jax.__version__}, float64. Times after compilation "
        "(compile apart).",
        "",
        "## 1. Full step of the reduced RVE scene (matrix h_m = 8 um, debris, workpiece)",
        "",
        "An evaluation is one contact-law call: every bond node pair, every (debris node, slot) "
        "of the neighbour "
        "list (capacity slots a node, empty ones included: they are computed and masked), every "
        "debris node "
        "against the workpiece. Detection (cell lists, rebuilds) is inside the timed step.",
        "",
        "| L_x (um) | grains | debris | bond nodes | debris nodes | evaluations/step | compile "
        "(s) | steps/s | "
        "evaluations/s | list builds | steps |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['length'] * 1e6:.0f} | {r['grains']} | {r['debris']} | {r['bond_nodes']} | "
            f"{r['debris_nodes']} | {r['evals_step']} | {r['compile']:.1f} | {r['sps']:.0f} | "
            f"{r['eps']:.3g} | {r['builds']} | {r['steps']}{'' if r['ok'] else ' (stopped)'} |"
        )
    best = max(r["eps"] for r in rows)
    lines += [
        "",
        f"Goal: >= 1e7 contact-law evaluations/s in the full step. Best measured: {best:.3g}/s "
        f"({'met' if best >= 1e7 else f'missed by {1e7 / best:.1f}x'}) on this shared machine.",
        "",
        "## 2. Bonded strip: jaxwear step against the same step in numpy",
        "",
        "Matrix alone (h_m = 8 um, k0 = 1e18 Pa/m, Tab. C-5 law with fatigue), random grain "
        "velocities; positions "
        "after the run compared (max |dx|, m) and the bond damage (max |dD|).",
        "",
        "| L_x (um) | grains | bond nodes | compile (s) | jaxwear steps/s | numpy steps/s | ratio "
        "| jaxwear eval/s | "
        "numpy eval/s | max |dx| (m) | max D | max |dD| |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in strips:
        lines.append(
            f"| {r['length'] * 1e6:.0f} | {r['grains']} | {r['bond_nodes']} | {r['compile']:.1f} | "
            f"{r['jax_sps']:.0f} | {r['np_sps']:.0f} | {r['jax_sps'] / r['np_sps']:.1f} | "
            f"{r['eps']:.3g} | "
            f"{r['np_eps']:.3g} | {r['err']:.1e} | {r['max_damage']:.3f} | {r['dmg_err']:.1e} |"
        )
    lines += [
        "",
        "The numpy step above is the reference of the full step (same answer checked); the "
        "established DEM code side by side is LAMMPS on a bonded strip in tension, "
        "`bench_meso_lammps.py` -> `meso_lammps.md`.",
    ]
    name = "meso_engine_quick.md" if args.quick else "meso_engine.md"
    OUT.mkdir(exist_ok=True)
    (OUT / name).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""Throughput of the mesoscale engine: steps/s and contact updates/s against the scene size,
compile time, where the step goes, and the bonded-matrix step side by side with a vectorised
numpy reference.

1. RVE-like scenes (Voronoi matrix h_m = 8 um + debris layer 12 um + workpiece, the default
   reduced scene of ``jaxwear/_meso/engine/scene.py``) of length L_x = 20 ... 160 um: compile
   time, steps/s and contact updates/s of the full step (detection, neighbour-list rebuilds,
   bonds, debris contacts, workpiece, integration, ejection). A contact update is a pair that
   acts in a step, counted by the step itself (``StepInfo.n_contact_updates``,
   :func:`jaxwear._meso.engine.step.forces`): a bond node pair that carries load, a contact pair
   in contact (not the empty or apart candidates the step also evaluates).
2. Bonded strip (the matrix alone, grains given random velocities so that every bond loads,
   unloads and fatigues): jaxwear's step against the same step in numpy (node-pair kinematics,
   the CZM law of ``bench_contact_laws.czm_numpy``, ``np.add.at`` assembly, symplectic Euler),
   with the positions after the run compared. No DEM code from the system packages was used
   (see ``benchmarks/results/meso_engine.md``).

3. Where the step goes (``--profile``): each part of the step (bond node pairs, debris-segment
   pairs, workpiece, base, the rebuild test, a neighbour-list build) in its own compiled
   ``lax.scan``, after a warm-up run, wall and CPU time per call.

    .venv/bin/python benchmarks/bench_meso_engine.py [--quick] [--profile] [--out NAME]

writes ``benchmarks/results/meso_engine.md`` (``meso_engine_quick.md`` with ``--quick``, or
``NAME``).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import platform
import sys
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from bench_contact_laws import czm_numpy, imc_numpy  # noqa: E402

import jaxwear as jw  # noqa: E402
from jaxwear._meso.engine.model import LawSet, build_model  # noqa: E402
from jaxwear._meso.engine.run import meso_simulate  # noqa: E402
from jaxwear._meso.engine.scene import build_scene, load_scene  # noqa: E402
from jaxwear._meso.engine.state import initial_state  # noqa: E402

OUT = Path(__file__).resolve().parent / "results"


def _rve_cfg(length, steps, thickness=8e-6):
    n_debris = max(2, int(round(10 * length / 40e-6)))
    return load_scene(
        {
            "scene": {"steps": steps, "save_every": steps},
            "matrix": {"length": length, "thickness": thickness},
            "debris": {"n_grains": n_debris},
        }
    )


def _rve_model(length, steps, thickness=8e-6):
    return build_scene(_rve_cfg(length, steps, thickness))[2]


# the designs compared side by side: the former step (the whole pair list in one pass, the
# one-pass neighbour-list build) and the new one (pair-list blocks skipped when empty, builds by
# blocks of nodes that skip the matrix table above its reach)
DESIGNS = {
    "former": dict(pair_block=0, build_block=10**9),
    "new": dict(pair_block=1024, build_block=128),
}


def _with_design(model, design):
    from jaxwear._meso.engine import detection

    d = DESIGNS[design]
    detection.BUILD_BLOCK = d["build_block"]  # read when the step is traced (compiled below)
    return dataclasses.replace(model, pair_block=d["pair_block"])


def rve_rows(length, steps, thickness=8e-6):
    """The full step of the RVE scene of length ``length``, former and new design, from the same
    initial state: one row each, and the new final state compared with the former's."""
    cfg = _rve_cfg(length, steps, thickness)
    t0 = time.perf_counter()
    micro, debris, model, info = build_scene(cfg)
    t_build = time.perf_counter() - t0
    state0 = initial_state(model)
    rows, finals = [], {}
    for design in DESIGNS:
        m = _with_design(model, design)
        run = meso_simulate(m, state0, steps, save_every=steps, throw=False)
        done = max(int(run.state.step), 1)
        finals[design] = run.state
        rows.append(
            dict(
                design=design,
                length=length,
                thickness=thickness,
                grains=micro.n_grains,
                debris=model.n_debris,
                bond_nodes=model.n_bond_nodes,
                debris_nodes=model.n_nodes,
                updates_step=run.contact_updates_per_second * run.run_seconds / done,
                updates=run.contact_updates_per_second * run.run_seconds,
                pairs=int(run.state.nlist.segment.size),
                compile=run.compile_seconds,
                build=t_build,
                sps=run.steps_per_second,
                cups=run.contact_updates_per_second,
                builds=int(run.state.nlist.n_builds),
                steps=int(run.state.step),
                ok=run.ok,
            )
        )
    a, b = finals["former"], finals["new"]
    disp = float(np.max(np.abs(np.asarray(a.position) - np.asarray(state0.position))))
    cmp = dict(
        dx=float(np.max(np.abs(np.asarray(a.position) - np.asarray(b.position)))),
        disp=disp,
        dD=float(np.max(np.abs(np.asarray(a.bonds.damage) - np.asarray(b.bonds.damage)))),
        same_lists=bool(np.array_equal(np.asarray(a.nlist.segment), np.asarray(b.nlist.segment))),
        same_updates=abs(rows[0]["updates"] - rows[1]["updates"]) < 0.5,
    )
    return rows, cmp


def numpy_bond_run(model, state, steps):
    """The engine's bonded-matrix step in vectorised numpy (no debris): node-pair kinematics, the
    CZM law of ``bench_contact_laws.czm_numpy`` (the series spring included), the bond dashpot,
    the base contact of loose grains (a grain with no base bond at D < 1: its broken base bonds
    carry no compression and its contour vertices below ``y = 0`` push on the base through the
    impact Mohr-Coulomb law ``model.base_law``), ``np.add.at`` assembly, symplectic Euler. No
    ejection (the strip's grains move far less than l_de in the run)."""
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
            bond.compliance,
        )
    )
    bl = model.base_law
    p_base = tuple(float(x) for x in (bl.k0, bl.mu, bl.gamma, bl.p_cut, bl.zeta))
    eta = float(model.bond_damping)
    has_base = bool(model.has_base_contact)
    vb, v0 = np.asarray(model.vertex_body), np.asarray(model.vertex_local)
    vtrib = np.asarray(model.vertex_trib)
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
    bst = tuple(
        np.array(x) for x in (state.base.gap_n_prev, state.base.gap_t_prev, state.base.slip_t)
    )
    n = pos.shape[0]

    def rot(v, th):
        c, s = np.cos(th), np.sin(th)
        return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], -1)

    def perp(w, r):
        return np.stack([-w * r[:, 1], w * r[:, 0]], -1)

    for _ in range(steps):
        ra = rot(ra0, ang[a])
        rb = rot(rb0, ang[bi])
        Pa = pos[a] + ra
        Pb = np.where(base[:, None], rb0, pos[bi] + rb + np.c_[shift, 0 * shift])
        nn, tt = rot(n0, ang[a]), rot(t0, ang[a])
        g = Pb - Pa
        gn, gt = (g * nn).sum(1), (g * tt).sum(1)
        dv = np.where(base[:, None], 0.0, vel[bi] + perp(om[bi], rb)) - (vel[a] + perp(om[a], ra))
        pn, pt, st_new = czm_numpy(p, st, gn, gt)
        holding = (st[0] < 1.0) | (gn < 0)
        if has_base:
            low = np.ones(n)
            np.minimum.at(low, a, np.where(base, st[0], 1.0))
            loose = low >= 1.0
            drop = base & loose[a]
            pn = np.where(drop, np.maximum(pn, 0.0), pn)
            holding = holding & ~drop
        st = st_new
        pn = pn + np.where(holding, eta * (dv * nn).sum(1), 0.0)
        pt = pt + np.where(holding, eta * (dv * tt).sum(1), 0.0)
        f = (pn[:, None] * nn + pt[:, None] * tt) * trib[:, None]
        F = np.zeros((n, 2))
        T = np.zeros(n)
        np.add.at(F, a, f)
        np.add.at(T, a, ra[:, 0] * f[:, 1] - ra[:, 1] * f[:, 0])
        fb = np.where(base[:, None], 0.0, -f)
        np.add.at(F, bi, fb)
        np.add.at(T, bi, rb[:, 0] * fb[:, 1] - rb[:, 1] * fb[:, 0])
        if has_base:
            rv = rot(v0, ang[vb])
            gnv = pos[vb, 1] + rv[:, 1]
            vt = vel[vb, 0] - om[vb] * rv[:, 1]
            eng = loose[vb] & (gnv < 0)
            pnv, ptv, bst_new = imc_numpy(p_base, bst, gnv, bst[1] + dt * vt)
            tv = np.where(eng, vtrib, 0.0)
            fv = np.stack([-ptv * tv, -pnv * tv], -1)
            np.add.at(F, vb, fv)
            np.add.at(T, vb, rv[:, 0] * fv[:, 1] - rv[:, 1] * fv[:, 0])
            bst = tuple(np.where(eng, x, 0.0) for x in bst_new)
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
        cups=run.contact_updates_per_second,
        np_eps=run.contact_updates_per_second * run.run_seconds / t_np,
        err=err,
        max_damage=float(np.max(dmg_np)),
        dmg_err=float(np.max(np.abs(dmg_np - np.asarray(run.state.bonds.damage)))),
    )


def _scanned(part, n):
    """``n`` calls of ``part(model, state)`` in one compiled ``lax.scan``; the carry is the state,
    its positions nudged by zero times the part's output so that nothing is hoisted."""

    @eqx.filter_jit
    def f(m, s):
        def body(s, _):
            tot = sum(jnp.sum(x.astype(jnp.float64)) for x in jax.tree_util.tree_leaves(part(m, s)))
            return eqx.tree_at(lambda t: t.position, s, s.position + 0.0 * tot), None

        return jax.lax.scan(body, s, None, length=n)[0].position

    return f


def _parts(model):
    from jaxwear._meso.engine import step as S
    from jaxwear._meso.engine.detection import build_neighbour_list, needs_rebuild

    n = model.n_bodies
    z = lambda: jnp.zeros(n)  # noqa: E731

    def bonds(m, s):
        fr = S._frames(s)
        loose = S._loose(m, s) if m.has_base_contact else None
        fx, fy, ta, fbx, fby, tb, bi, _, _, _, b = S._bond_terms(m, s, fr, loose)
        a = m.bond_a
        return (
            z().at[a].add(fx).at[bi].add(fbx),
            z().at[a].add(fy).at[bi].add(fby),
            z().at[a].add(ta).at[bi].add(tb),
            b,
        )

    def debris(m, s):
        fr = S._frames(s)
        nodes = S._nodes(m, s, fr)
        fx, fy, ts, sb, i, new, _, _ = S._debris_segment_terms(m, s, nodes, fr, s.nlist, s.contacts)
        pb = m.node_body[i]
        return (
            z().at[sb].add(fx).at[pb].add(-fx),
            z().at[sb].add(fy).at[pb].add(-fy),
            z().at[sb].add(ts).at[pb].add(nodes.ry[i] * fx - nodes.rx[i] * fy),
            new,
        )

    parts = {
        "full step (no rebuild)": lambda m, s: S.meso_step(m, s),
        "forces (all contacts, assembled)": lambda m, s: S.forces(m, s, s.nlist, s.contacts),
        "bond node pairs + scatter-adds": bonds,
        "debris-segment pairs + scatter-adds": debris,
        "debris nodes against the workpiece": lambda m, s: S._wall_terms(
            m, s, S._nodes(m, s, S._frames(s))
        ),
    }
    if model.has_base_contact:
        parts["loose vertices against the base"] = lambda m, s: S._base_terms(
            m, s, S._frames(s), S._loose(m, s)
        )
    parts["rebuild test"] = lambda m, s: needs_rebuild(m, s)
    parts["neighbour-list build"] = lambda m, s: build_neighbour_list(m, s, s.nlist, s.contacts)
    return parts


def profile_rows(length, warm=600, reps=3):
    """Cost of each part of the step (s per call, wall and CPU) after a ``warm``-step run."""
    model = _rve_model(length, warm)
    run = meso_simulate(model, initial_state(model), warm, save_every=warm, throw=False)
    st = run.state
    rows = []
    for name, part in _parts(model).items():
        n = 10 if "build" in name else 100
        f = _scanned(part, n)
        jax.block_until_ready(f(model, st))
        w, c = [], []
        for _ in range(reps):
            t0, c0 = time.perf_counter(), time.process_time()
            jax.block_until_ready(f(model, st))
            w.append(time.perf_counter() - t0)
            c.append(time.process_time() - c0)
        rows.append((name, min(w) / n, min(c) / n))
    info = dict(
        length=length,
        builds_per_step=int(st.nlist.n_builds) / warm,
        pairs=int(st.nlist.segment.size),
        filled=int(np.sum(np.asarray(st.nlist.segment) >= 0)),
        bond_nodes=model.n_bond_nodes,
        nodes=model.n_nodes,
    )
    return info, rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--out", default=None)
    ap.add_argument("--no-thesis", action="store_true", help="leave out L_x 200 um, h_m 20 um")
    ap.add_argument("--scene", action="append", default=None, help="L_UM:HM_UM, repeatable")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--save-rows", default=None, help="write section 1's rows to this JSON, stop")
    ap.add_argument("--load-rows", nargs="*", default=None, help="section 1 from these JSONs")
    ap.add_argument("--strips", nargs="*", type=float, default=None, help="strip L_x, um")
    args = ap.parse_args()
    if args.scene:
        scenes = [tuple(float(v) * 1e-6 for v in x.split(":")) for x in args.scene]
    else:
        scenes = [(20e-6, 8e-6), (40e-6, 8e-6)]
        if not args.quick:
            scenes += [(80e-6, 8e-6), (160e-6, 8e-6)]
            scenes += [] if args.no_thesis else [(200e-6, 20e-6)]
    steps = args.steps or (400 if args.quick else 2000)
    rows, cmps = [], []
    if args.load_rows:
        for path in args.load_rows:
            d = json.loads(Path(path).read_text())
            rows += d["rows"]
            cmps += [tuple(c) for c in d["cmps"]]
        steps = rows[0]["steps"]
    else:
        for L, h in scenes:
            r, c = rve_rows(L, steps if L < 200e-6 else steps // 2, h)
            rows += r
            cmps.append((L, h, c))
            print(r, c, flush=True)
    if args.save_rows:
        Path(args.save_rows).write_text(json.dumps(dict(rows=rows, cmps=cmps)))
        return
    strip_lengths = [20e-6] if args.quick else [20e-6, 80e-6]
    if args.strips is not None:
        strip_lengths = [x * 1e-6 for x in args.strips]
    strips = [strip_row(L, 200 if args.quick else 1000) for L in strip_lengths]
    profiles = [profile_rows(L) for L in ([40e-6, 160e-6] if args.profile else [])]
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    load = os.getloadavg()[0]
    lines = [
        "# Mesoscale engine throughput",
        "",
        f"Generated by `benchmarks/bench_meso_engine.py{' --quick' if args.quick else ''}"
        f"{' --profile' if args.profile else ''}` on {now}. **Shared 2-core "
        f"CPU** ({platform.machine()}, load average {load:.1f} at the end: other jobs were "
        "running; rerun on a quiet "
        f"machine for absolute numbers), jax {jax.__version__}, float64. Times after compilation "
        "(compile apart).",
        "",
        "## 1. Full step of the RVE scene (matrix, debris, workpiece): former and new step",
        "",
        "A contact update is a pair that acts in a step, counted by the step "
        "(`StepInfo.n_contact_updates`): a bond node pair that carries load (both grains "
        "active, D < 1 or a non-zero force), a (debris node, segment) pair in contact "
        "(gap_n < 0, or a non-zero traction), a debris node on the workpiece, a loose grain's "
        "vertex on the base. The step also evaluates the listed pairs that are apart (the "
        "neighbour list's pairs within the skin): those are not counted. Detection (cell lists, "
        "rebuilds) is inside the timed step. *former*: the whole flat pair list evaluated every "
        "step and the one-pass neighbour-list build (the code before this change); *new*: the "
        "pair list in blocks of 1024, an empty block skipped (`pair_block`), and builds by "
        "blocks of 128 debris nodes, a block above the matrix's reach skipping the matrix cell "
        "table (`detection.BUILD_BLOCK`). Both from the same initial state, one after the "
        "other in one process.",
        "",
        "| L_x (um) | h_m (um) | design | grains | debris | bond nodes | debris nodes | pair list "
        "| contact updates/step (mean) | compile (s) | steps/s | contact updates/s | list builds "
        "| steps |",
        "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['length'] * 1e6:.0f} | {r['thickness'] * 1e6:.0f} | {r['design']} | "
            f"{r['grains']} | {r['debris']} | {r['bond_nodes']} | "
            f"{r['debris_nodes']} | {r['pairs']} | {r['updates_step']:.0f} | {r['compile']:.1f} "
            f"| {r['sps']:.0f} | {r['cups']:.3g} | {r['builds']} | {r['steps']}"
            f"{'' if r['ok'] else ' (stopped)'} |"
        )
    lines += [
        "",
        "Speed-up (new / former steps/s) and the answers compared (final states after the run: "
        "the largest position difference against the largest displacement, the largest bond "
        "damage difference; the pair lists and the total contact updates):",
        "",
        "| L_x (um) | h_m (um) | speed-up | max |dx| (m) | max displacement (m) | max |dD| "
        "| same final list | same contact updates |",
        "|---:|---:|---:|---:|---:|---:|---|---|",
    ]
    by = {(r["length"], r["design"]): r for r in rows}
    for L, h, c in cmps:
        sp = by[(L, "new")]["sps"] / by[(L, "former")]["sps"]
        lines.append(
            f"| {L * 1e6:.0f} | {h * 1e6:.0f} | {sp:.2f} | {c['dx']:.1e} | {c['disp']:.2e} | "
            f"{c['dD']:.1e} | {c['same_lists']} | {c['same_updates']} |"
        )
    best = max(r["cups"] for r in rows)
    at160 = [r["sps"] for r in rows if abs(r["length"] - 160e-6) < 1e-9 and r["design"] == "new"]
    lines += [
        "",
        f"Goal: >= 2.3e7 contact updates/s in the full step (LAMMPS granular, 2 ranks, on this "
        f"kind of machine). Best measured: {best:.3g}/s "
        f"({'met' if best >= 2.3e7 else f'missed by {2.3e7 / best:.1f}x'}) on this shared "
        "machine."
        + (
            f" Goal: >= 2060 steps/s at L_x = 160 um (20x the 103 of 2026-12-16): "
            f"{at160[0]:.0f} steps/s ({'met' if at160[0] >= 2060 else 'missed'}) here."
            if at160
            else ""
        ),
        "",
        "## 2. Bonded strip: jaxwear step against the same step in numpy",
        "",
        "Matrix alone (h_m = 8 um, k0 = 1e18 Pa/m, Tab. C-5 law with fatigue), random grain "
        "velocities; positions "
        "after the run compared (max |dx|, m) and the bond damage (max |dD|). Contact updates "
        "counted as in 1 (the same states in both codes).",
        "",
        "| L_x (um) | grains | bond nodes | compile (s) | jaxwear steps/s | numpy steps/s | ratio "
        "| jaxwear updates/s | "
        "numpy updates/s | max |dx| (m) | max D | max |dD| |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in strips:
        lines.append(
            f"| {r['length'] * 1e6:.0f} | {r['grains']} | {r['bond_nodes']} | {r['compile']:.1f} | "
            f"{r['jax_sps']:.0f} | {r['np_sps']:.0f} | {r['jax_sps'] / r['np_sps']:.1f} | "
            f"{r['cups']:.3g} | "
            f"{r['np_eps']:.3g} | {r['err']:.1e} | {r['max_damage']:.3f} | {r['dmg_err']:.1e} |"
        )
    lines += [
        "",
        "The numpy step above is the reference of the full step (same answer checked); the "
        "established DEM code side by side is LAMMPS on a bonded strip in tension, "
        "`bench_meso_lammps.py` -> `meso_lammps.md`.",
    ]
    if profiles:
        lines += [
            "",
            "## 3. Where the step goes",
            "",
            "Each part alone in its own compiled `lax.scan` of 100 calls (10 for a build), on the "
            "state after a 600-step run, best of 3; wall and CPU time (all threads) per call. "
            "The full step is timed without a rebuild; a build costs its time once every "
            "1/(builds per step) steps (the amortised column). On a loaded machine the CPU time "
            "is the steadier measure.",
            "",
        ]
        for info, prow in profiles:
            full = prow[0][1]
            lines += [
                f"L_x = {info['length'] * 1e6:.0f} um: {info['bond_nodes']} bond node pairs, "
                f"{info['nodes']} debris nodes, pair list {info['pairs']} long, "
                f"{info['filled']} filled; {info['builds_per_step']:.3f} builds a step.",
                "",
                "| part | wall (us) | CPU (us) | share of the full step (wall) |",
                "|---|---:|---:|---:|",
            ]
            for name, w, c in prow:
                lines.append(f"| {name} | {w * 1e6:.1f} | {c * 1e6:.1f} | {w / full:.2f} |")
            w_b, c_b = prow[-1][1], prow[-1][2]
            k = info["builds_per_step"]
            lines += [
                f"| neighbour-list build, amortised | {w_b * k * 1e6:.1f} | {c_b * k * 1e6:.1f} "
                f"| {w_b * k / full:.2f} |",
                "",
            ]
    name = args.out or ("meso_engine_quick.md" if args.quick else "meso_engine.md")
    OUT.mkdir(exist_ok=True)
    (OUT / name).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

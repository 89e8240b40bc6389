"""Fatigue cycle jumping against the unaccelerated run, on a scene both can finish.

The small scene of ``tests/_meso_scene.py`` (22 matrix grains over a 24 um period under 6 debris
grains, k0 = 2e15 Pa/m, v_t = 50 m/s, p_n = 3.4 MPa; one pass = L_x / v_t = 0.48 us, about 1.2e4
steps) with the bonds at p_lim = 800 MPa (delta_res = 2.5 p_lim / k0, so that the first impacts
do not break them: they are damaged by fatigue, dD_f = ``DDF``, p_f = ``PF``). ``SEEDS`` seeds
(the same geometry; each seed gives the debris random initial velocities of ``V_SEED`` m/s rms,
so that the runs diverge as a chaotic granular flow does: their spread is the seed scatter) run
``PASSES`` passes unaccelerated and by cycle jumping (:class:`jaxwear.CycleJump`, ``STRATEGY``).
On a grid of sliding distances, the accelerated runs' mean bond damage, broken bonds and wear
level are compared with the unaccelerated runs' range over the seeds.

    .venv/bin/python benchmarks/bench_meso_cycle_jump.py [--quick]

writes ``benchmarks/results/meso_cycle_jump{,_quick}.md`` / ``.json`` / ``.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import platform
import sys
import time
from pathlib import Path

import equinox as eqx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import jaxwear as jw  # noqa: E402
from jaxwear._meso.engine.acceleration import (  # noqa: E402
    CycleJump,
    cycle_jump_simulate,
    resolved_simulate,
)
from jaxwear._meso.engine.model import build_model  # noqa: E402
from jaxwear._meso.engine.outputs import wear_history  # noqa: E402
from jaxwear._meso.engine.run import scene_checks  # noqa: E402
from jaxwear._meso.engine.state import initial_state  # noqa: E402

OUT = Path(__file__).resolve().parent / "results"
DDF = 1e-6  # 1/Pa (1 MPa^-1)
PF = 1e6  # Pa
P_LIM = 800e6  # Pa
V_SEED = 0.5  # m/s
SEEDS = [0, 1, 2]
PASSES = 5.0
STRATEGY = CycleJump(max_increment=0.05, measure_passes=0.5, settle_passes=0.25,
                     warmup_passes=0.5)
# the variant that lost (stored under "runs_window" when run with --variant window)
VARIANT = {"window": CycleJump(max_increment=0.05, measure_passes=0.5, settle_passes=0.25,
                               warmup_passes=0.5, rate="window")}
QUICK_SEEDS = [0]
QUICK_PASSES = 1.5
CHUNK = 500


def scene():
    from _meso_scene import K0, small_laws, small_matrix_and_layer

    micro, lay = small_matrix_and_layer()
    laws = small_laws()
    bond = jw.CZMParams(k0=K0, p_lim=P_LIM, delta_res=2.5 * P_LIM / K0, p_f=PF, dD_f_n=DDF)
    laws = eqx.tree_at(lambda law: law.bond, laws, bond)
    model = build_model(micro, lay, laws=laws, bond_damping_ratio=0.1, workpiece_mass=1e-7)
    d_m = float(np.mean(np.asarray(micro.diameter)))
    d_d = float(np.mean(np.asarray(lay.diameter)))
    checks = scene_checks(
        model, matrix_density=8900.0, debris_density=27.0, mean_grain_diameter=d_m,
        debris_diameter=d_d, layer_thickness=7e-6,
    )
    return micro, model, checks


def seeded_state(model, seed):
    rng = np.random.default_rng(seed)
    v = np.zeros((model.n_bodies, 2))
    v[model.n_matrix:] = rng.normal(0.0, V_SEED / np.sqrt(2), (model.n_bodies - model.n_matrix, 2))
    return initial_state(model, velocity=v)


def curves(micro, model, run):
    L = float(model.length)
    wh = wear_history(micro, model, run.frames[1:], run.frames[0], n_samples=200)
    D = np.array([f.damage for f in run.frames])
    return dict(
        passes=(run.distance / L).tolist(),
        mean_damage=D.mean(1).tolist(),
        broken=(D >= 1.0).sum(1).tolist(),
        ejected=wh.n_ejected.tolist(),
        wear_level=wh.wear_level.tolist(),
    )


def one(micro, model, checks, seed, passes, accelerated, strategy=STRATEGY):
    s0 = seeded_state(model, seed)
    t0 = time.perf_counter()
    if accelerated:
        run = cycle_jump_simulate(model, s0, strategy, passes, checks=checks, chunk=CHUNK,
                                  throw=False, progress=True)
    else:
        run = resolved_simulate(model, s0, passes, checks=checks, chunk=CHUNK,
                                measure_passes=STRATEGY.measure_passes,
                                warmup_passes=STRATEGY.warmup_passes, throw=False)
    wall = time.perf_counter() - t0
    r = derive(dict(seed=seed, accelerated=accelerated, wall_seconds=wall, **run.summary(),
                    **curves(micro, model, run)))
    print(f"seed {seed} {'jump' if accelerated else 'resolved'}: {run.equivalent_passes:.2f} "
          f"passes, {run.resolved_steps} steps, {wall:.0f} s, speedup {run.speedup:.2f}, "
          f"final mean D {r['mean_damage'][-1]:.4f}", flush=True)
    return r


def on_grid(r, key, grid):
    return np.interp(grid, np.asarray(r["passes"]), np.asarray(r[key], float))


KEYS = [("mean_damage", "mean bond damage", 1.0),
        ("fatigue", "mean bond damage gained after 1 pass", 1.0),
        ("broken", "broken bond node pairs", 1.0), ("wear_level", "wear level z_w (um)", 1e6)]
FIG_KEYS = ("mean_damage", "fatigue", "wear_level")


def derive(r):
    """Add the mean damage gained after the first pass (the first impacts' damage removed)."""
    p = np.asarray(r["passes"])
    d = np.asarray(r["mean_damage"])
    r["fatigue"] = (d - np.interp(1.0, p, d)).tolist()
    return r


def compare(runs, passes):
    grid = np.linspace(0.0, passes, int(round(passes / 0.25)) + 1)
    res = {}
    for key, _, _ in KEYS:
        U = np.array([on_grid(r, key, grid) for r in runs if not r["accelerated"]])
        A = np.array([on_grid(r, key, grid) for r in runs if r["accelerated"]])
        lo, hi = U.min(0), U.max(0)
        am = A.mean(0)
        um = U.mean(0)
        spread = np.maximum(hi - lo, 1e-300)
        res[key] = dict(
            grid=grid.tolist(), unacc_mean=um.tolist(), unacc_min=lo.tolist(),
            unacc_max=hi.tolist(), acc_mean=am.tolist(), acc_min=A.min(0).tolist(),
            acc_max=A.max(0).tolist(),
            inside=bool(np.all((am >= lo - 1e-12) & (am <= hi + 1e-12))),
            inside_fraction=float(np.mean((am >= lo - 1e-12) & (am <= hi + 1e-12))),
            max_dev_over_spread=float(np.max(np.abs(am - um)[1:] / spread[1:])),
        )
    return res


def figure(runs, cmp, path, passes):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k in KEYS if k[0] in FIG_KEYS]
    fig, axs = plt.subplots(1, len(keys), figsize=(5 * len(keys), 4))
    for ax, (key, label, sc) in zip(axs, keys, strict=True):
        c = cmp[key]
        g = np.asarray(c["grid"])
        ax.fill_between(g, np.asarray(c["unacc_min"]) * sc, np.asarray(c["unacc_max"]) * sc,
                        color="0.85", label="unaccelerated, seed range")
        for r in runs:
            p = np.asarray(r["passes"])
            y = np.asarray(r[key], float) * sc
            if r["accelerated"]:
                ax.plot(p, y, "-o", ms=2.5, lw=1.2, label=f"cycle jumping, seed {r['seed']}")
            else:
                ax.plot(p, y, "-", color="0.4", lw=0.8)
        ax.set_xlabel("equivalent sliding distance (passes of L_x = 24 um)")
        ax.set_ylabel(label)
        ax.set_xlim(0, passes)
        if key == "fatigue":
            ax.set_xlim(1.0, passes)
            hi = max(max(np.asarray(r[key])[np.asarray(r["passes"]) >= 1].max() for r in runs),
                     1e-6)
            ax.set_ylim(-0.1 * hi, 1.1 * hi)
    axs[0].legend(fontsize=7)
    fig.suptitle(f"cycle jumping (dD_max = {STRATEGY.max_increment}) against resolved runs; "
                 f"dD_f = {DDF * 1e6:g} MPa^-1, p_lim = {P_LIM / 1e6:g} MPa")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure_reach(data, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = data["reach"]
    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    for ax, (key, label, sc) in zip(axs, KEYS[:2], strict=True):
        if key == "fatigue":
            ax.set_xlim(1.0, r["passes"][-1])
            hi = float(np.max(np.asarray(r[key])[np.asarray(r["passes"]) >= 1]))
            ax.set_ylim(-0.1 * hi, 1.1 * max(hi, 1e-6))
        c = data["compare"][key]
        ax.fill_between(c["grid"], np.asarray(c["unacc_min"]) * sc,
                        np.asarray(c["unacc_max"]) * sc, color="0.8",
                        label="resolved, seed range")
        ax.plot(r["passes"], np.asarray(r[key], float) * sc, "-o", ms=2.5,
                label=f"cycle jumping to {r['equivalent_passes']:.0f} passes")
        ax.set_xlabel("equivalent sliding distance (passes of L_x = 24 um)")
        ax.set_ylabel(label)
    axs[0].legend(fontsize=8)
    fig.suptitle(f"reach: {r['resolved_steps']} resolved steps for "
                 f"{r['equivalent_passes']:.1f} passes (speedup {r['speedup']:.1f})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(data):
    runs, cmp, passes = data["runs"], data["compare"], data["passes"]
    lines = [
        "# Fatigue cycle jumping against the unaccelerated run",
        "",
        f"{data['stamp']}, {data['machine']} (loaded by other jobs: wall times are "
        "indicative; compare the resolved steps). Scene: `tests/_meso_scene.py` (22 grains, "
        f"L_x = 24 um, 1 pass = {data['pass_steps']:.0f} steps of {data['dt']:.3e} s) with "
        f"p_lim = {P_LIM / 1e6:g} MPa, delta_res = 2.5 p_lim/k0, p_f = {PF / 1e6:g} MPa, "
        f"dD_f = {DDF * 1e6:g} MPa^-1; seeds: debris initial velocities of {V_SEED} m/s rms. "
        f"Strategy: dD_max = {STRATEGY.max_increment}, measure {STRATEGY.measure_passes} pass, "
        f"settle {STRATEGY.settle_passes}, warm-up {STRATEGY.warmup_passes}, stop at break "
        f"{STRATEGY.stop_at_break}, hold on event {STRATEGY.hold_on_event}.",
        "",
        "| run | seed | equivalent passes | resolved steps | speedup (passes / resolved) | "
        "wall (s) | jumps (N) | final mean D | gain after 1 pass | broken pairs | ejected | "
        "z_w (um) | invariants |",
        "|---|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in runs:
        inv = r["invariants"]
        js = ", ".join(f"{j['n_passes']} ({j['limited_by']})" for j in r["jumps"]
                       if r["accelerated"]) or "-"
        lines.append(
            f"| {'cycle jumping' if r['accelerated'] else 'resolved'} | {r['seed']} | "
            f"{r['equivalent_passes']:.2f} | {r['resolved_steps']} | {r['speedup']:.2f} | "
            f"{r['wall_seconds']:.0f} | {js} | {r['mean_damage'][-1]:.4f} | "
            f"{r['fatigue'][-1]:.4f} | {r['broken'][-1]} | "
            f"{r['ejected'][-1]} | {r['wear_level'][-1] * 1e6:.4f} | "
            f"{'ok' if inv['ok'] else '; '.join(inv['violations'])} |"
        )
    r0 = runs[0]["invariants"]
    lines += [
        "",
        f"Invariants (first run): v_t/v_waves = {r0['velocity_ratio']:.3g}, I = "
        f"{r0['inertial_number']:.3g}, max overlap / node spacing = {r0['overlap_ratio']:.3g}, "
        f"fatigue dD per pass max {r0['damage_per_pass_max']:.3g}, mean "
        f"{r0['damage_per_pass_mean']:.3g}.",
        "",
        f"Agreement on a grid of 0.25 pass up to {passes:g} passes (accelerated mean over seeds "
        "against the resolved runs' seed range):",
        "",
        "| quantity | acc. mean inside the resolved range (fraction of grid points) | "
        "max abs(acc. mean - resolved mean) / resolved range | at the end: resolved min..max | "
        "acc. mean |",
        "|---|---:|---:|---|---:|",
    ]
    for key, label, sc in KEYS:
        c = cmp[key]
        lines.append(
            f"| {label} | {c['inside_fraction']:.2f} | {c['max_dev_over_spread']:.2f} | "
            f"{c['unacc_min'][-1] * sc:.4g}..{c['unacc_max'][-1] * sc:.4g} | "
            f"{c['acc_mean'][-1] * sc:.4g} |"
        )
    if "runs_window" in data:
        res = [r for r in runs if not r["accelerated"]]
        for r in data["runs_window"]:
            derive(r)
        cw = compare(res + data["runs_window"], passes)
        lines += [
            "",
            "Variant that lost: `rate = \"window\"` (the rate over the whole window "
            "extrapolated), same seeds and windows:",
            "",
            "| seed | resolved steps | speedup | jumps (N) | final mean D | gain after 1 pass |",
            "|---:|---:|---:|---|---:|---:|",
        ]
        for r in data["runs_window"]:
            js = ", ".join(f"{j['n_passes']} ({j['limited_by']})" for j in r["jumps"])
            lines.append(
                f"| {r['seed']} | {r['resolved_steps']} | {r['speedup']:.2f} | {js} | "
                f"{r['mean_damage'][-1]:.4f} | {r['fatigue'][-1]:.4f} |"
            )
        lines += ["", "| quantity | inside (fraction) | max dev / range | acc. mean at the end |",
                  "|---|---:|---:|---:|"]
        for key, label, sc in KEYS:
            c = cw[key]
            lines.append(f"| {label} | {c['inside_fraction']:.2f} | "
                         f"{c['max_dev_over_spread']:.2f} | {c['acc_mean'][-1] * sc:.4g} |")
    if "reach" in data:
        r = data["reach"]
        js = ", ".join(f"{j['n_passes']} ({j['limited_by']})" for j in r["jumps"])
        lines += [
            "",
            f"Reach (seed 0, beyond the resolved runs' horizon): {r['equivalent_passes']:.2f} "
            f"passes from {r['resolved_steps']} resolved steps (speedup {r['speedup']:.2f}, "
            f"{r['wall_seconds']:.0f} s); jumps {js}; at the end mean D "
            f"{r['mean_damage'][-1]:.4f}, {r['broken'][-1]} broken pairs, {r['ejected'][-1]} "
            f"ejected, z_w {r['wear_level'][-1] * 1e6:.4f} um; invariants: "
            f"{'ok' if r['invariants']['ok'] else '; '.join(r['invariants']['violations'])}. "
            f"Figure `{data['figure'].replace('.png', '_reach.png')}`.",
        ]
    lines += ["", f"Figure: `{data['figure']}`.", ""]
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rerun-accelerated", action="store_true",
                    help="keep the stored resolved runs, store the accelerated ones as the "
                    "'window' variant and rerun them with STRATEGY")
    ap.add_argument("--report-only", action="store_true",
                    help="rebuild the table and figures from the stored JSON")
    ap.add_argument("--reach", type=float, default=None,
                    help="add one accelerated run (seed 0) to this many passes to the stored "
                    "study (beyond what the resolved runs can check)")
    a = ap.parse_args(argv)
    tag = "meso_cycle_jump_quick" if a.quick else "meso_cycle_jump"
    seeds = QUICK_SEEDS if a.quick else SEEDS
    passes = QUICK_PASSES if a.quick else PASSES
    micro, model, checks = scene()
    if a.reach is not None or a.report_only or a.rerun_accelerated:
        jpath = OUT / f"{tag}.json"
        data = json.loads(jpath.read_text())
        if a.rerun_accelerated:
            # the stored accelerated runs become the "window" variant; rerun with STRATEGY
            if "runs_window" not in data:
                data["runs_window"] = [r for r in data["runs"] if r["accelerated"]]
            res = [r for r in data["runs"] if not r["accelerated"]]
            acc = [one(micro, model, checks, r["seed"], data["passes"], True) for r in res]
            data["runs"] = [x for pair in zip(res, acc, strict=True) for x in pair]
            data["strategy"] = dataclasses.asdict(STRATEGY)
        if a.reach is not None:
            data["reach"] = one(micro, model, checks, 0, a.reach, True)
        for r in data["runs"] + ([data["reach"]] if "reach" in data else []):
            derive(r)
        data["compare"] = compare(data["runs"], data["passes"])
        figure(data["runs"], data["compare"], OUT / f"{tag}.png", data["passes"])
        if "reach" in data:
            figure_reach(data, OUT / f"{tag}_reach.png")
        jpath.write_text(json.dumps(data))
        lines = report(data)
        (OUT / f"{tag}.md").write_text("\n".join(lines))
        print("\n".join(lines))
        return
    runs = []
    for seed in seeds:
        for acc in (False, True):
            runs.append(one(micro, model, checks, seed, passes, acc))
    L, v, dt = float(model.length), float(model.velocity), float(model.dt)
    data = dict(
        stamp=datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        machine=f"{platform.machine()}, shared 2-core CPU",
        passes=passes, pass_steps=L / v / dt, dt=dt, runs=runs,
        compare=compare(runs, passes), figure=f"{tag}.png",
    )
    OUT.mkdir(exist_ok=True)
    figure(runs, data["compare"], OUT / f"{tag}.png", passes)
    (OUT / f"{tag}.json").write_text(json.dumps(data))
    lines = report(data)
    (OUT / f"{tag}.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""Fatigue cycle jumping against the unaccelerated run, on a scene both can finish: wear.

The small scene of ``tests/_meso_scene.py`` (22 matrix grains over a 24 um period under 6 debris
grains, k0 = 2e15 Pa/m, v_t = 50 m/s, p_n = 3.4 MPa; one pass = L_x / v_t = 0.48 us, about 1.2e4
steps) with the bonds at p_lim = ``P_LIM`` (delta_res = 2.5 p_lim / k0), fatigue dD_f = ``DDF``,
p_f = ``PF``, under a rough workpiece (a sinusoid of amplitude ``AMP`` and wavelength ``WAVE``:
it grips the debris layer, which then drags the detached grains away, so that grains are
ejected, C.19, and the wear level z_w moves within a few passes; under the flat plane the layer
jams and no grain leaves). ``SEEDS`` seeds (the same geometry; each seed gives the debris random
initial velocities of ``V_SEED`` m/s rms, so that the runs diverge as a chaotic granular flow
does: their spread is the seed scatter) run ``PASSES`` passes unaccelerated and by cycle jumping
(:class:`jaxwear.CycleJump`, ``STRATEGY``). On a grid of sliding distances, the accelerated
runs' mean over the seeds of the wear level z_w (the ejection-based level of
``outputs.wear_history``), the ejected grains, the broken bond node pairs and the mean bond
damage are compared with the unaccelerated runs' range over the seeds.

The seeds run one after the other, not as a batch through ``jw.sweep``: cycle jumping is a host
loop (each jump's length is decided from the measured rates), and a vmapped resolved step turns
the neighbour list's ``lax.cond`` rebuild into a build at every step (14.1 ms per state and step
against 0.77 ms alone, docs/mesoscale_engine.md §5).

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
DDF = 0.5e-6  # 1/Pa (0.5 MPa^-1)
PF = 0.0  # Pa
P_LIM = 400e6  # Pa
AMP = 0.5e-6  # m, the workpiece profile's amplitude (slope 2 pi AMP / WAVE = 0.52)
WAVE = 6e-6  # m
V_SEED = 0.5  # m/s
SEEDS = [0, 1, 2]
PASSES = 6.0
STRATEGY = CycleJump(max_increment=0.05, measure_passes=0.5, settle_passes=0.25,
                     warmup_passes=0.5)
# variants of the strategy, run with --variant NAME on the stored resolved runs
VARIANTS = {
    # jumps also after a window in which a bond broke or a grain was ejected: where wear is
    # under way every window holds such an event, and the default never jumps
    "nohold": dataclasses.replace(STRATEGY, hold_on_event=False),
}
QUICK_SEEDS = [0]
QUICK_PASSES = 1.5
CHUNK = 500


def scene():
    from _meso_scene import K0, small_laws, small_matrix_and_layer

    micro, lay = small_matrix_and_layer()
    laws = small_laws()
    bond = jw.CZMParams(k0=K0, p_lim=P_LIM, delta_res=2.5 * P_LIM / K0, p_f=PF, dD_f_n=DDF)
    laws = eqx.tree_at(lambda law: law.bond, laws, bond)
    from jaxwear._meso.engine.profile import sinusoid_profile

    profile = sinusoid_profile(AMP, WAVE, float(micro.length), 32) if AMP > 0 else None
    model = build_model(micro, lay, laws=laws, bond_damping_ratio=0.1, workpiece_mass=1e-7,
                        workpiece_profile=profile)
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
        damage_level=wh.damage_level.tolist(),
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


KEYS = [("wear_level", "wear level z_w (um)", 1e6), ("ejected", "ejected grains", 1.0),
        ("broken", "broken bond node pairs", 1.0), ("mean_damage", "mean bond damage", 1.0),
        ("damage_level", "damage level z_d (um)", 1e6)]
FIG_KEYS = ("wear_level", "broken", "mean_damage")


def derive(r):
    """(Nothing derived: kept for the stored runs' format.)"""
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


def figure(runs, cmp, path, passes, title=""):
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
    axs[0].legend(fontsize=7)
    fig.suptitle(f"cycle jumping (dD_max = {STRATEGY.max_increment}) against resolved runs "
                 f"(grey: each seed; band: their range); dD_f = {DDF * 1e6:g} MPa^-1, "
                 f"p_f = {PF / 1e6:g} MPa, p_lim = {P_LIM / 1e6:g} MPa, rough workpiece"
                 + (f"; {title}" if title else ""), fontsize=9)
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


def _inv(r):
    i = r["invariants"]
    return (f"{i['velocity_ratio']:.3g} | {i['inertial_number']:.3g} | "
            f"{i['overlap_ratio']:.3g} | {i['damage_per_pass_max']:.3g} / "
            f"{i['damage_per_pass_mean']:.3g}")


def report(data):
    runs, cmp, passes = data["runs"], data["compare"], data["passes"]
    lines = [
        "# Fatigue cycle jumping against the unaccelerated run: the wear curve",
        "",
        f"{data['stamp']}, {data['machine']} (loaded by other jobs: wall times are "
        "indicative; compare the resolved steps). Scene: `tests/_meso_scene.py` (22 grains, "
        f"L_x = 24 um, 1 pass = {data['pass_steps']:.0f} steps of {data['dt']:.3e} s) with "
        f"p_lim = {P_LIM / 1e6:g} MPa, delta_res = 2.5 p_lim/k0, p_f = {PF / 1e6:g} MPa, "
        f"dD_f = {DDF * 1e6:g} MPa^-1, under a rough workpiece (sinusoid, amplitude "
        f"{AMP * 1e6:g} um, wavelength {WAVE * 1e6:g} um); seeds: debris initial velocities of "
        f"{V_SEED} m/s rms. Strategy: dD_max = {STRATEGY.max_increment}, measure "
        f"{STRATEGY.measure_passes} pass, settle {STRATEGY.settle_passes}, warm-up "
        f"{STRATEGY.warmup_passes}, stop at break {STRATEGY.stop_at_break}, hold on event "
        f"{STRATEGY.hold_on_event}, break margin {STRATEGY.break_margin}, rate "
        f"`{STRATEGY.rate}`. Wear level z_w: the ejection-based level of "
        "`outputs.wear_history` (the material profile of the grains still in the system, at "
        "their reference poses; it moves only when a grain is ejected).",
        "",
        "| run | seed | equivalent passes | resolved steps | speedup | wall (s) | jumps: N "
        "(limited by) | z_w (um) | ejected | broken pairs | mean D | v_t/v_waves | I | "
        "overlap / node spacing | fatigue dD per pass max / mean |",
        "|---|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in runs:
        js = ", ".join(f"{j['n_passes']} ({j['limited_by']})" for j in r["jumps"]
                       if r["accelerated"]) or "-"
        lines.append(
            f"| {'cycle jumping' if r['accelerated'] else 'resolved'} | {r['seed']} | "
            f"{r['equivalent_passes']:.2f} | {r['resolved_steps']} | {r['speedup']:.2f} | "
            f"{r['wall_seconds']:.0f} | {js} | {r['wear_level'][-1] * 1e6:.3f} | "
            f"{r['ejected'][-1]} | {r['broken'][-1]} | {r['mean_damage'][-1]:.4f} | "
            f"{_inv(r)} |"
        )
    lines += [
        "",
        "Invariants (limits: v_t/v_waves <= 0.1, I in 1e-3..1e-1, overlap <= 0.1 node "
        "spacing, fatigue damage per pass <= 0.1): "
        + "; ".join(sorted({v for r in runs for v in r["invariants"]["violations"]}))
        + ".",
        "",
        f"Agreement on a grid of 0.25 pass up to {passes:g} passes (accelerated mean over seeds "
        "against the resolved runs' seed range):",
        "",
        "| quantity | acc. mean inside the resolved range (fraction of grid points) | "
        "max abs(acc. mean - resolved mean) / resolved range | at the end: resolved min..max | "
        "acc. mean (min..max) |",
        "|---|---:|---:|---|---|",
    ]
    for key, label, sc in KEYS:
        c = cmp[key]
        lines.append(
            f"| {label} | {c['inside_fraction']:.2f} | {c['max_dev_over_spread']:.2f} | "
            f"{c['unacc_min'][-1] * sc:.4g}..{c['unacc_max'][-1] * sc:.4g} | "
            f"{c['acc_mean'][-1] * sc:.4g} ({c['acc_min'][-1] * sc:.4g}.."
            f"{c['acc_max'][-1] * sc:.4g}) |"
        )
    if "reach" in data:
        r = data["reach"]
        js = ", ".join(f"{j['n_passes']} ({j['limited_by']})" for j in r["jumps"])
        lines += [
            "",
            f"Reach (seed 0, beyond the resolved runs' horizon): {r['equivalent_passes']:.2f} "
            f"passes from {r['resolved_steps']} resolved steps (speedup {r['speedup']:.2f}, "
            f"{r['wall_seconds']:.0f} s); jumps {js}; at the end z_w "
            f"{r['wear_level'][-1] * 1e6:.3f} um, {r['ejected'][-1]} ejected, "
            f"{r['broken'][-1]} broken pairs, mean D {r['mean_damage'][-1]:.4f}; invariants: "
            f"{'ok' if r['invariants']['ok'] else '; '.join(r['invariants']['violations'])}. "
            f"Figure `{data['figure'].replace('.png', '_reach.png')}`.",
        ]
    for name, v in data.get("variants", {}).items():
        st = v["strategy"]
        lines += [
            "",
            f"Variant `{name}` (hold on event {st['hold_on_event']}, the rest as above), the "
            "same seeds against the same resolved runs; figure "
            f"`{data['figure'].replace('.png', f'_{name}.png')}`:",
            "",
            "| seed | resolved steps | speedup | jumps: N (limited by) | z_w (um) | ejected | "
            "broken pairs | mean D | fatigue dD per pass max / mean |",
            "|---:|---:|---:|---|---:|---:|---:|---:|---|",
        ]
        for r in v["runs"]:
            js = ", ".join(f"{j['n_passes']} ({j['limited_by']})" for j in r["jumps"]) or "-"
            i = r["invariants"]
            lines.append(
                f"| {r['seed']} | {r['resolved_steps']} | {r['speedup']:.2f} | {js} | "
                f"{r['wear_level'][-1] * 1e6:.3f} | {r['ejected'][-1]} | {r['broken'][-1]} | "
                f"{r['mean_damage'][-1]:.4f} | {i['damage_per_pass_max']:.3g} / "
                f"{i['damage_per_pass_mean']:.3g} |"
            )
        lines += ["", "| quantity | inside (fraction) | max dev / range | at the end: resolved "
                  "min..max | acc. mean (min..max) |", "|---|---:|---:|---|---|"]
        for key, label, sc in KEYS:
            c = v["compare"][key]
            lines.append(
                f"| {label} | {c['inside_fraction']:.2f} | {c['max_dev_over_spread']:.2f} | "
                f"{c['unacc_min'][-1] * sc:.4g}..{c['unacc_max'][-1] * sc:.4g} | "
                f"{c['acc_mean'][-1] * sc:.4g} ({c['acc_min'][-1] * sc:.4g}.."
                f"{c['acc_max'][-1] * sc:.4g}) |"
            )
    lines += ["", f"Figure: `{data['figure']}`.", ""]
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--report-only", action="store_true",
                    help="rebuild the table and figures from the stored JSON")
    ap.add_argument("--reach", type=float, default=None,
                    help="add one accelerated run (seed 0) to this many passes to the stored "
                    "study (beyond what the resolved runs can check)")
    ap.add_argument("--variant", choices=sorted(VARIANTS), default=None,
                    help="rerun the accelerated runs with this strategy variant, beside the "
                    "stored study")
    ap.add_argument("--seeds", type=int, nargs="*", default=None,
                    help="run only these seeds and merge them into the stored study")
    a = ap.parse_args(argv)
    tag = "meso_cycle_jump_quick" if a.quick else "meso_cycle_jump"
    seeds = QUICK_SEEDS if a.quick else SEEDS
    passes = QUICK_PASSES if a.quick else PASSES
    micro, model, checks = scene()
    jpath = OUT / f"{tag}.json"
    if a.reach is not None or a.report_only or a.variant is not None:
        data = json.loads(jpath.read_text())
        if a.reach is not None:
            data["reach"] = one(micro, model, checks, 0, a.reach, True)
        if a.variant is not None:
            strat = VARIANTS[a.variant]
            seeds_v = sorted({r["seed"] for r in data["runs"] if not r["accelerated"]})
            data.setdefault("variants", {})[a.variant] = dict(
                strategy=dataclasses.asdict(strat),
                runs=[one(micro, model, checks, sd, data["passes"], True, strat)
                      for sd in seeds_v],
            )
        _write(data, tag)
        return
    if a.seeds is not None:
        seeds = a.seeds
    runs = []
    for seed in seeds:
        for acc in (False, True):
            runs.append(one(micro, model, checks, seed, passes, acc))
    L, v, dt = float(model.length), float(model.velocity), float(model.dt)
    if a.seeds is not None and jpath.is_file():
        old = json.loads(jpath.read_text())
        runs = [r for r in old["runs"] if r["seed"] not in seeds] + runs
        runs.sort(key=lambda r: (r["seed"], r["accelerated"]))
    data = dict(
        stamp=datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        machine=f"{platform.machine()}, shared 2-core CPU",
        passes=passes, pass_steps=L / v / dt, dt=dt, runs=runs, figure=f"{tag}.png",
        strategy=dataclasses.asdict(STRATEGY),
    )
    _write(data, tag)


def _write(data, tag):
    OUT.mkdir(exist_ok=True)
    have = {r["accelerated"] for r in data["runs"]}
    if have == {True, False}:
        data["compare"] = compare(data["runs"], data["passes"])
        figure(data["runs"], data["compare"], OUT / f"{tag}.png", data["passes"])
        if "reach" in data:
            figure_reach(data, OUT / f"{tag}_reach.png")
        res = [r for r in data["runs"] if not r["accelerated"]]
        for name, v in data.get("variants", {}).items():
            v["compare"] = compare(res + v["runs"], data["passes"])
            figure(res + v["runs"], v["compare"], OUT / f"{tag}_{name}.png", data["passes"],
                   title=f"variant {name}")
    (OUT / f"{tag}.json").write_text(json.dumps(data))
    if "compare" in data:
        lines = report(data)
        (OUT / f"{tag}.md").write_text("\n".join(lines))
        print("\n".join(lines))


if __name__ == "__main__":
    main()

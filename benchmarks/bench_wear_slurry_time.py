"""Run time of the SF 32 % slurry wear transient after compilation, against the 60 s goal.

    python benchmarks/bench_wear_slurry_time.py

The 761 s core-drill transient (generalised film, Papanastasiou(61.01, 5.26, 0.48, 2.0), B.38
printed, `NoCavitation`, PID rtol 1e-3, warm-started film solves) on the graded grids of
`bench_wear.py` (level 0: 48^2, h_min 4 um; level 1: 80^2, h_min 2 um, the first grid whose PWR
and CWR are within 1.0-1.4 % of the finest run on the Newtonian-equivalent study of
`wear_quick.md`). Designs, each timed after its own compilation (first call minus second):
the default (Bosh3, film rtol 1e-10); the film solved to rtol 1e-7 (the transient's own rtol is
1e-3, so the film's 1e-10 is far below what the step control can see); that with Heun (2
stages, one new film solve a step fewer; ``--heun``); Bosh3 with the film at 1e-7 and the
transient at rtol 1e-2 and 3e-2 (on the Newtonian equivalent, `wear_quick.md`, rtol 1e-2 to 1e-4
move PWR and CWR by < 0.2 %: the grid, not the step control, sets the accuracy); and fewer film
points (2 Gauss points per face instead of 3, 4 per film part instead of 6). PWR and CWR
errors are given against the 144^2 run of ``--reference`` (which only runs that, once, into
``wear_slurry_time_reference.json``) when its file exists, else against the 80^2 film-1e-7
rtol-1e-3 run.
Goal: the converged-accuracy transient under 60 s on 2 cores after compilation. Writes
``benchmarks/results/wear_slurry_time.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time
from pathlib import Path

import diffrax as dfx
import jax.numpy as jnp
from bench_wear import SAVE, T_END, T_M, U2, grid  # the same grids and times

import jaxwear as jw
from jaxwear._macro.wear import transient as T

RESULTS = Path(__file__).resolve().parent / "results"


COARSE = "Bosh3, film rtol 1e-7, 2 x 8 points"
COARSER = "Bosh3, film rtol 1e-7, 2 x 6 points"
# design: (solver, film settings, film quadrature across the film, Gauss points per face)
DESIGNS = {
    "Bosh3, film rtol 1e-10 (default)": (dfx.Bosh3(), jw.NewtonSettings(), jw.FilmQuadrature(), 3),
    "Bosh3, film rtol 1e-7": (dfx.Bosh3(), jw.NewtonSettings(rtol=1e-7), jw.FilmQuadrature(), 3),
    "Heun, film rtol 1e-7": (dfx.Heun(), jw.NewtonSettings(rtol=1e-7), jw.FilmQuadrature(), 3),
    # fewer film points: 2 Gauss points per face (3 by default) and 4 per film part (6), so
    # 2 x 8 = 16 stress solves per face instead of 3 x 12 = 36
    COARSE: (dfx.Bosh3(), jw.NewtonSettings(rtol=1e-7), jw.FilmQuadrature(n_points=4), 2),
    # fewer still: 3 per film part, 2 x 6 = 12 stress solves per face
    COARSER: (dfx.Bosh3(), jw.NewtonSettings(rtol=1e-7), jw.FilmQuadrature(n_points=3), 2),
}
# (grid level, design, transient rtol). The transient's tolerances are arrays: a case that only
# changes rtol reuses the program its design compiled (timed once, no compile column).
CASES = (
    [(0, "Bosh3, film rtol 1e-10 (default)", 1e-3)]
    + [(1, d, 1e-3) for d in DESIGNS if not d.startswith("Heun")]
    + [(1, "Bosh3, film rtol 1e-7", 1e-2), (1, "Bosh3, film rtol 1e-7", 3e-2)]
    + [(1, COARSE, 1e-2)]
)
HEUN_EARLIER = (
    "Heun, film rtol 1e-7, 80^2, rtol 1e-3 (measured 2026-12-16 19:26 UTC at load 4.0, not "
    "rerun; ``--heun``): 63 steps, 11 rejected, 414 s after compilation, PWR 0.03140, CWR 0.01522 "
    "um/m: slower than Bosh3 (its 2nd-order error estimate needs about 4x the steps)."
)
# --fine: the fast designs on the reference grid (those not yet in the JSON)
FINE = [(2, COARSE, 1e-2), (2, COARSE, 3e-2), (2, COARSER, 1e-2)]
REFERENCE = (2, "Bosh3, film rtol 1e-7", 1e-3)  # --reference: the 144^2 run


def run(problem, law, design, rtol):
    solver, settings, quadrature, _ = DESIGNS[design]
    ctrl = dfx.PIDController(rtol=jnp.asarray(rtol), atol=jnp.asarray(1e-8), norm=T._worn_rms)
    t0 = time.perf_counter()
    sol = jw.solve_wear(problem, law, T_END, save_times=SAVE, stepsize_controller=ctrl,
                        solver=solver, settings=settings, quadrature=quadrature)
    sol.worn.block_until_ready()
    return sol, time.perf_counter() - t0


def reference():
    """The 144^2 run (film rtol 1e-7, rtol 1e-3), once: the errors' reference."""
    k, design, rtol = REFERENCE
    g = grid(k)
    slurry = jw.Papanastasiou(61.01, 5.26, 0.48, 2.0)
    pr = jw.ReynoldsProblem(g, jw.thesis_gap(), slurry, 0.0, U2, n_quad=DESIGNS[design][3])
    sol, wall = run(pr, jw.MultiscaleWearLaw(attack_angle_law="printed"), design, rtol)
    row = dict(grid=f"{g.nx}x{g.ny}", design=design, rtol=rtol,
               steps=int(sol.stats["num_steps"]), run_s=wall, PWR=sol.pwr(T_M) * 1e6,
               CWR=sol.cwr(T_M) * 1e6, load=os.getloadavg()[0])
    print(row, flush=True)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "wear_slurry_time_reference.json").write_text(json.dumps(row, indent=1))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--heun", action="store_true", help="also time Heun (80^2, film 1e-7)")
    ap.add_argument("--reference", action="store_true",
                    help="run only the 144^2 reference (film rtol 1e-7, rtol 1e-3), once, into "
                    "wear_slurry_time_reference.json; the table's errors are then against it")
    ap.add_argument("--fine", action="store_true",
                    help="time the fewer-points design at rtol 1e-2 on 144^2, add it to the JSON")
    ap.add_argument("--report-only", action="store_true",
                    help="rebuild the table from wear_slurry_time.json (after --reference)")
    args = ap.parse_args(argv)
    if args.reference:
        return reference()
    slurry = jw.Papanastasiou(61.01, 5.26, 0.48, 2.0)
    law = jw.MultiscaleWearLaw(attack_angle_law="printed")
    rows, compiled = [], set()
    RESULTS.mkdir(exist_ok=True)
    if args.report_only or args.fine:
        rows = json.loads((RESULTS / "wear_slurry_time.json").read_text())
    done = {(r["grid"], r["design"], r["rtol"]) for r in rows}
    if args.report_only:
        pass
    else:
        fine = [c for c in FINE if (f"{grid(c[0]).nx}x{grid(c[0]).ny}", c[1], c[2]) not in done]
        cases = (
            fine
            if args.fine
            else CASES + ([(1, "Heun, film rtol 1e-7", 1e-3)] if args.heun else [])
        )
        for k, design, rtol in cases:
            g = grid(k)
            pr = jw.ReynoldsProblem(g, jw.thesis_gap(), slurry, 0.0, U2, n_quad=DESIGNS[design][3])
            first = float("nan")
            if (k, design) not in compiled:
                _, first = run(pr, law, design, rtol)
                compiled.add((k, design))
            sol, wall = run(pr, law, design, rtol)
            st = sol.stats
            rows.append(
                dict(
                    grid=f"{g.nx}x{g.ny}",
                    design=design,
                    rtol=rtol,
                    steps=int(st["num_steps"]),
                    rejected=int(st["num_rejected_steps"]),
                    first_call_s=first,
                    run_s=wall,
                    compile_s=first - wall,
                    PWR=sol.pwr(T_M) * 1e6,
                    CWR=sol.cwr(T_M) * 1e6,
                    load=os.getloadavg()[0],
                )
            )
            print(rows[-1], flush=True)
            (RESULTS / "wear_slurry_time.json").write_text(json.dumps(rows, indent=1))
    ref_file = RESULTS / "wear_slurry_time_reference.json"
    ref = (
        json.loads(ref_file.read_text())
        if ref_file.exists()
        else next(
            r
            for r in rows
            if r["grid"] == "80x80" and r["rtol"] == 1e-3 and r["design"] == REFERENCE[1]
        )
    )
    for r in rows:
        r["dPWR"] = abs(r["PWR"] / ref["PWR"] - 1)
        r["dCWR"] = abs(r["CWR"] / ref["CWR"] - 1)
    (RESULTS / "wear_slurry_time.json").write_text(json.dumps(rows, indent=1))
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# SF 32 % slurry wear transient: run time after compilation",
        "",
        f"Generated by `benchmarks/bench_wear_slurry_time.py` on {date}, {platform.machine()} "
        f"CPU, {os.cpu_count()} cores (shared: the load average is given per row). 761 s, "
        "B.38 printed, NoCavitation, PID controller (rtol per row, atol 10 nm), warm film starts; "
        "Bosh3 makes 3 film solves a step (first-same-as-last: 2 new ones), plus the rejected "
        "steps'; Heun 2 (1 new). Goal: under 60 s after compilation with PWR and CWR within "
        "1 % of the finest run (144^2 here: on the Newtonian equivalent 80^2 is within 1.4 % "
        "of 144^2, `wear_quick.md`, but the slurry's PWR still moves 9 % from 80^2 to 144^2). "
        "The load average counts other jobs run at nice 19 at the same time.",
        "",
        f"PWR and CWR errors against the {ref['grid']} run (film rtol 1e-7, rtol 1e-3)"
        + (
            f" ({ref['steps']} steps, {ref['run_s']:.0f} s incl. compilation, "
            "`--reference`)."
            if ref_file.exists()
            else "; its own row reads 0 (no finer slurry run here)."
        ),
        "",
        "| grid | design | rtol | steps | rejected | first call (s) | compile (s) | run (s) "
        "| PWR (um/m) | CWR (um/m) | PWR err | CWR err | load |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        shared = r["first_call_s"] != r["first_call_s"]  # NaN: the program was compiled above
        first = "shared" if shared else f"{r['first_call_s']:.0f}"
        comp = "-" if shared else f"{r['compile_s']:.0f}"
        lines.append(
            f"| {r['grid']} | {r['design']} | {r['rtol']:g} | {r['steps']} | {r['rejected']} | "
            f"{first} | {comp} | {r['run_s']:.1f} | {r['PWR']:.5f} | {r['CWR']:.5f} | "
            f"{100 * r['dPWR']:.2f} % | {100 * r['dCWR']:.2f} % | {r['load']:.1f} |"
        )
    if not args.heun:
        lines += ["", HEUN_EARLIER]
    (RESULTS / "wear_slurry_time.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()

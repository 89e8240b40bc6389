"""Stress tests of the wear transient.

Long runs, the film's stability extremes under wear, exposure.

    python benchmarks/stress_wear.py --quick   # coarse 24^2 grid, Newtonian and two HBP corners
    python benchmarks/stress_wear.py           # 48^2 grid, the four rheology corners of the sweep

Each case: 2032 m of sliding (761 s at 2.67 m/s), B.38 as printed (the faster-wearing reading);
checks: no NaN, wear never decreasing between saved times, the diamond cells never worn, and
the result code. One case is driven past the exposure limit (fast Archard wear) and must stop
with RESULTS.diamond_exposed. Writes ``benchmarks/results/wear_stress.md``.
"""

from __future__ import annotations

import argparse
import datetime
import time
from pathlib import Path

import numpy as np

import jaxwear as jw
from jaxwear._macro.wear import worn_cap

B = 187.5e-6


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    half = 6 * B
    if args.quick:
        grid = jw.Grid.graded(
            -half, half, -half, half, h_min=8e-6, growth=1.4, h_max=half / 5, multiple=8
        )
        corners = [(0.0, 1.0, 1.0, 2.0), (500.0, 5.26, 0.2, 1000.0)]
    else:
        grid = jw.Grid.graded(-half, half, -half, half, h_min=2e-6, growth=1.3, h_max=half / 8)
        corners = [
            (0.0, 5.26, 0.2, 0.1),
            (500.0, 5.26, 0.2, 1000.0),
            (0.0, 5.26, 1.5, 0.1),
            (500.0, 5.26, 1.5, 1000.0),
        ]
    law = jw.MultiscaleWearLaw(attack_angle_law="printed")
    save = np.linspace(0.0, 761.0, 9)
    cases = [
        ("Newtonian 0.0163 Pa s, delta/h 0.01", jw.Newtonian(0.0163), 0.01),
        ("Newtonian 0.0163 Pa s, delta/h 0.001", jw.Newtonian(0.0163), 0.001),
        ("Newtonian 0.0163 Pa s, delta/h 0.2", jw.Newtonian(0.0163), 0.2),
    ]
    cases += [
        (f"HBP tau_y {t:g} Pa, C {c:g}, n {n:g}, m {m:g} s", jw.Papanastasiou(t, c, n, m), 0.01)
        for t, c, n, m in corners
    ]
    rows = []
    for name, rh, ratio in cases:
        pr = jw.ReynoldsProblem(grid, jw.thesis_gap(delta_ratio=ratio), rh, 0.0, 2.67)
        t0 = time.perf_counter()
        sol = jw.solve_wear(pr, law, 761.0, save_times=save, throw=False)
        w = np.asarray(sol.worn)
        wall = time.perf_counter() - t0
        cap = np.asarray(worn_cap(pr))
        ok_nan = bool(np.all(np.isfinite(w)))
        mono = bool(np.all(np.diff(w, axis=0) >= -1e-15)) if ok_nan else False  # to rounding
        diamond = bool(np.all(w[:, cap == 0] == 0)) if ok_nan else False
        res = "successful" if sol.result == jw.RESULTS.successful else str(sol.result)
        rows.append(
            [
                name,
                res,
                str(ok_nan),
                str(mono),
                str(diamond),
                f"{np.nanmax(w) * 1e6:.1f}",
                str(int(sol.stats["num_steps"])),
                f"{wall:.0f}",
            ]
        )
        print(rows[-1], flush=True)
    pr = jw.ReynoldsProblem(grid, jw.thesis_gap(), jw.Newtonian(0.0163), 0.0, 2.67)
    # Archard 1/H* over 13.4 km plateaus near 60 um of wear (the pressure falls as the gap
    # opens, B.4.3), below the default limit L_D/2; a 120 um limit must stop it and say so
    sol = jw.solve_wear(
        pr,
        jw.ArchardWearLaw(1 / 6.39e9),
        5000.0,
        save_times=[0.0, 5000.0],
        max_protrusion=120e-6,
        throw=False,
    )
    exposed = sol.result == jw.RESULTS.diamond_exposed
    worn = np.asarray(sol.worn)
    rows.append(
        [
            "Archard 1/H*, 13.4 km, max_protrusion 120 um",
            "diamond_exposed" if exposed else "NOT REPORTED",
            "",
            "",
            "",
            f"{np.nanmax(np.where(np.isfinite(worn), worn, np.nan)) * 1e6:.1f}",
            str(int(sol.stats["num_steps"])),
            "",
        ]
    )
    print(rows[-1], flush=True)
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        f"# Wear transient stress ({grid.nx}x{grid.ny}; {date}; loaded 2-core CPU)",
        "",
        "2032 m of sliding (761 s), B.38 as printed, p+; wall includes compilation (one "
        "per film path; rheologies are data).",
        "",
        "| case | result | finite | never decreasing | diamond unworn | max worn (um) | "
        "steps | wall (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    out = Path(__file__).resolve().parent / "results"
    out.mkdir(exist_ok=True)
    name = "wear_stress_quick.md" if args.quick else "wear_stress.md"
    (out / name).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()

"""Stability sweep of the mass-conserving (JFO) Reynolds solve over the stress-test ranges.

Run: ``.venv/bin/python benchmarks/stress_cavitation.py [--base 32] [--sizes 64 128]``.

The 16 corners of n in {0.2, 1.5}, tau_y in {0, 500} Pa, m in {0.1, 1000} s,
delta_D/h_c0 in {1e-3, 0.2} and the centre point (the SF 32 % slurry), C = 5.26 Pa s^n, and a
Newtonian fluid (0.02 Pa s) at delta_D/h_c0 = 1e-3, 0.01, 0.2, all with JFOCavitation() on the
graded N x N grids of ``stress_reynolds.py``; ``throw=False``, so a failure is flagged in the
table, never hidden. ``--sizes``: the centre point and the hardest corners again on larger grids.
Writes ``benchmarks/results/reynolds_cavitation_stress.md``. Shared 2-core CPU: the first solve
on each grid includes the compilation.
"""

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stress_reynolds import CENTRE, CORNERS, graded  # noqa: E402

import jaxwear  # noqa: E402,F401
from jaxwear._macro.cavitation import JFOCavitation  # noqa: E402
from jaxwear._macro.geometry import thesis_gap  # noqa: E402
from jaxwear._macro.reynolds.problem import ReynoldsProblem, solve_reynolds  # noqa: E402
from jaxwear._rheology import Newtonian, Papanastasiou  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
C = 5.26


def run(grid, rheology, dr):
    problem = ReynoldsProblem(grid, thesis_gap(delta_ratio=dr), rheology, 0.0, 2.67)
    t0 = time.perf_counter()
    sol = solve_reynolds(problem, cavitation=JFOCavitation(), throw=False)
    jax.block_until_ready(sol.pressure)
    dt = time.perf_counter() - t0
    nan = not (bool(jnp.all(jnp.isfinite(sol.pressure))) and bool(jnp.isfinite(sol.residual)))
    return dict(conv=bool(sol.converged), newton=int(sol.newton_steps),
                gmres=int(sol.linear_steps), res=float(sol.residual), nan=nan,
                peak=float(sol.peak_pressure), void=float(sol.void_fraction.max()),
                pmin=float(sol.pressure.min()), time=dt)


def line(grid, label, r, first):
    conv = "yes" if r["conv"] else "**NO (flagged)**"
    t = f"{r['time']:.1f}" + (" (incl. compile)" if first else "")
    return (f"| {grid.nx}x{grid.ny} | {label} | {conv} | {r['newton']} | {r['gmres']} | "
            f"{r['res']:.2e} | {r['nan']} | {r['peak']:.4g} | {r['pmin']:.2e} | "
            f"{r['void']:.3f} | {t} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", type=int, default=32)
    ap.add_argument("--sizes", type=int, nargs="*", default=[])
    ap.add_argument("--hard", type=int, default=2)
    args = ap.parse_args()
    lines = ["# JFO cavitation stability sweep", "",
             "JFOCavitation() (cavity at the ambient 0), thesis geometry, u1 = 0, u2 = 2.67 m/s, "
             "graded N x N grids on [-1.5, 1.5] mm squared (stress_reynolds.py's rule), "
             "throw=False. Columns: Newton steps, GMRES steps, residual (the larger of the mass "
             "residual and the complementarity RMS), any NaN, peak and minimum pressure, "
             "largest void fraction. Shared 2-core CPU.", "",
             "| cells | fluid (n, tau_y Pa, m s, delta/h_c0) | converged | Newton | GMRES | "
             "residual | NaN | peak p (Pa) | min p (Pa) | max void | time (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    hbp = [CENTRE] + CORNERS
    grid = graded(args.base)
    results = []
    for i, (n, ty, m, dr) in enumerate(hbp):
        r = run(grid, Papanastasiou(ty, C, n, m), dr)
        results.append(((n, ty, m, dr), r))
        lines.append(line(grid, f"HBP ({n}, {ty:g}, {m:g}, {dr:g})", r, i == 0))
        print(lines[-1], flush=True)
    for i, dr in enumerate([1e-3, 0.01, 0.2]):
        r = run(grid, Newtonian(0.02), dr)
        lines.append(line(grid, f"Newtonian 0.02 Pa s, delta/h_c0 = {dr:g}", r, i == 0))
        print(lines[-1], flush=True)
    ranked = sorted(results[1:], key=lambda cr: (cr[1]["conv"], -cr[1]["newton"]))
    hard = [c for c, _ in ranked[: args.hard]]
    for size in args.sizes:
        grid = graded(size)
        for i, (n, ty, m, dr) in enumerate([CENTRE] + hard):
            r = run(grid, Papanastasiou(ty, C, n, m), dr)
            lines.append(line(grid, f"HBP ({n}, {ty:g}, {m:g}, {dr:g})", r, i == 0))
            print(lines[-1], flush=True)
    bad = [ln for ln in lines if "NO (flagged)" in ln or "| True |" in ln]
    lines += ["", f"{len(bad)} flagged or NaN rows of {len(lines) - 6}."]
    out = ROOT / "benchmarks/results/reynolds_cavitation_stress.md"
    out.write_text("\n".join(lines) + "\n")
    print("wrote", out)


if __name__ == "__main__":
    main()

"""Stability sweep of the generalised Reynolds solve (issue item 8).

Run: ``.venv/bin/python benchmarks/stress_reynolds.py [--quick] [--sizes 32 64 ...]``.

Every corner of n in {0.2, 1.5}, tau_y in {0, 500} Pa, m in {0.1, 1000} s,
delta_D/h_c0 in {1e-3, 0.2} (16 corners) plus the centre point (SF 32 %: n = 0.48,
tau_y = 61.01 Pa, m = 2 s, delta_D/h_c0 = 0.01) on a 32 x 32 grid; on the larger grids the
centre point and the hardest corners of the 32^2 sweep. C = 5.26 Pa s^n throughout, thesis
geometry otherwise, graded grid with exactly N x N cells on [-1.5, 1.5] mm squared (h_min chosen
by bisection, growth 1.3). ``throw=False``: failures are flagged in the table, never hidden.
``--quick``: the centre point and five corners on 32^2 only. ``--start b30`` runs the former
start (classical solution with B.30's single secant viscosity) for comparison.

Writes ``benchmarks/results/reynolds_stress.md`` (or ``--out``). Shared 2-core CPU: the first
solve on each grid includes the compilation (reported separately), the others are run times.
"""

import argparse
import itertools
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxwear  # noqa: F401
from jaxwear._macro.geometry import thesis_gap
from jaxwear._macro.grid import Grid
from jaxwear._macro.reynolds.generalised import NewtonSettings
from jaxwear._macro.reynolds.problem import ReynoldsProblem, solve_reynolds
from jaxwear._rheology import Papanastasiou

ROOT = Path(__file__).resolve().parents[1]
L = 1.5e-3
C = 5.26
CENTRE = (0.48, 61.01, 2.0, 0.01)
CORNERS = list(itertools.product([0.2, 1.5], [0.0, 500.0], [0.1, 1000.0], [1e-3, 0.2]))
QUICK = [CENTRE, (0.2, 500.0, 1000.0, 0.01), (1.5, 500.0, 0.1, 0.01), (0.2, 0.0, 0.1, 1e-3),
         (1.5, 0.0, 1000.0, 0.2), (0.2, 500.0, 1000.0, 0.2)]


def graded(n_cells, growth=1.3):
    """Graded grid around the diamond with exactly n_cells x n_cells cells."""
    h_max = 4.0 * (2 * L) / n_cells
    lo, hi = 1e-3 * (2 * L) / n_cells, h_max
    for _ in range(80):
        mid = np.sqrt(lo * hi)
        g = Grid.graded(-L, L, -L, L, h_min=mid, growth=growth, h_max=h_max, multiple=8)
        if g.nx == n_cells:
            return g
        if g.nx > n_cells:
            lo = mid
        else:
            hi = mid
    return Grid.uniform(-L, L, -L, L, n_cells, n_cells)


def run_case(grid, case, settings):
    n, ty, m, dr = case
    problem = ReynoldsProblem(grid, thesis_gap(delta_ratio=dr), Papanastasiou(ty, C, n, m), 0.0,
                              2.67)
    t0 = time.perf_counter()
    sol = solve_reynolds(problem, settings=settings, throw=False)
    jax.block_until_ready(sol.pressure)
    dt = time.perf_counter() - t0
    nan = bool(jnp.any(~jnp.isfinite(sol.pressure))) or not bool(jnp.isfinite(sol.residual))
    return dict(cells=f"{grid.nx}x{grid.ny}", n=n, ty=ty, m=m, dr=dr,
                conv=bool(sol.converged), newton=int(sol.newton_steps),
                gmres=int(sol.linear_steps), res=float(sol.residual), nan=nan,
                peak=float(sol.peak_pressure), time=dt)


def row(r, first=False):
    conv = "yes" if r["conv"] else "**NO (flagged)**"
    t = f"{r['time']:.1f}" + (" (incl. compile)" if first else "")
    return (f"| {r['cells']} | {r['n']} | {r['ty']:g} | {r['m']:g} | {r['dr']:g} | {conv} | "
            f"{r['newton']} | {r['gmres']} | {r['res']:.2e} | {r['nan']} | {r['peak']:.4g} | "
            f"{t} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", type=int, nargs="*", default=None,
                    help="grids beyond 32^2 (centre point and the hard corners)")
    ap.add_argument("--hard", type=int, default=3, help="hardest 32^2 corners rerun on --sizes")
    ap.add_argument("--start", default="couette", choices=["couette", "b30"])
    ap.add_argument("--base", type=int, default=32)
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/reynolds_stress.md"))
    args = ap.parse_args()
    settings = NewtonSettings(start=args.start)
    sizes = [] if args.quick or args.sizes is None else args.sizes
    cases = QUICK if args.quick else [CENTRE] + CORNERS
    header = ["| cells | n | tau_y (Pa) | m (s) | delta/h_c0 | converged | Newton | GMRES | "
              "residual | NaN | peak p (Pa) | time (s) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    lines = list(header)
    grid = graded(args.base)
    print(f"grid {grid.nx}x{grid.ny}, h_min {float(np.min(grid.dx)) * 1e6:.2f} um", flush=True)
    results = []
    for i, case in enumerate(cases):
        r = run_case(grid, case, settings)
        results.append(r)
        lines.append(row(r, first=(i == 0)))
        print(lines[-1], flush=True)
    # Hardest corners: most Newton steps (non-converged first), rerun on the larger grids.
    ranked = sorted(results[1:], key=lambda r: (r["conv"], -r["newton"], -r["gmres"]))
    hard = [(r["n"], r["ty"], r["m"], r["dr"]) for r in ranked[: args.hard]]
    for size in sizes:
        grid = graded(size)
        print(f"grid {grid.nx}x{grid.ny}, h_min {float(np.min(grid.dx)) * 1e6:.2f} um",
              flush=True)
        for i, case in enumerate([CENTRE] + hard):
            r = run_case(grid, case, settings)
            lines.append(row(r, first=(i == 0)))
            print(lines[-1], flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    print("wrote", out)


if __name__ == "__main__":
    main()

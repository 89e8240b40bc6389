"""Stability sweep of the generalised Reynolds solve (issue item 8).

Run: ``.venv/bin/python benchmarks/stress_reynolds.py [--quick]``. ``--quick`` runs a few corners
of the ranges on a 32 x 32 graded grid; the full sweep runs every corner of n in {0.2, 1.5},
tau_y in {0, 500} Pa, m in {0.1, 1000} s, delta_D/h_c0 in {1e-3, 0.2} and the centre point on
32^2 and 128^2 grids. Writes ``benchmarks/results/reynolds_stress.md``. Shared 2-core CPU.
"""

import argparse
import itertools
import time
from pathlib import Path

import jax
import jax.numpy as jnp

import jaxwear  # noqa: F401
from jaxwear._geometry import thesis_gap
from jaxwear._grid import Grid
from jaxwear._lubrication import ReynoldsProblem, solve_reynolds
from jaxwear._rheology import Papanastasiou

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    L = 1.5e-3
    if args.quick:
        cases = [(0.48, 61.01, 2.0, 0.01), (0.2, 500.0, 1000.0, 0.01), (1.5, 500.0, 0.1, 0.01),
                 (0.2, 0.0, 0.1, 1e-3), (1.5, 0.0, 1000.0, 0.2)]
        sizes = [32]
    else:
        cases = [(0.48, 61.01, 2.0, 0.01)] + list(
            itertools.product([0.2, 1.5], [0.0, 500.0], [0.1, 1000.0], [1e-3, 0.2]))
        sizes = [32, 128]
    lines = ["# Generalised Reynolds stability sweep", "",
             "C = 5.26 Pa s^n, thesis geometry otherwise; graded grid of the given cell count "
             f"on [-{L*1e3:.1f}, {L*1e3:.1f}] mm squared; throw=False so failures are flagged. "
             "Shared 2-core CPU.", "",
             "| cells | n | tau_y (Pa) | m (s) | delta/h_c0 | converged | Newton | GMRES | "
             "residual | NaN | peak p (Pa) | time (s) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for size in sizes:
        for n, ty, m, dr in cases:
            grid = Grid.uniform(-L, L, -L, L, size, size) if False else Grid.graded(
                -L, L, -L, L, h_min=(2 * L) / size / 8, growth=1.5, h_max=(2 * L) / size * 3,
                multiple=8)
            t0 = time.perf_counter()
            sol = solve_reynolds(ReynoldsProblem(grid, thesis_gap(delta_ratio=dr),
                                                 Papanastasiou(ty, 5.26, n, m), 0.0, 2.67),
                                 throw=False)
            jax.block_until_ready(sol.pressure)
            dt = time.perf_counter() - t0
            nan = bool(jnp.any(~jnp.isfinite(sol.pressure)))
            lines.append(
                f"| {grid.nx}x{grid.ny} | {n} | {ty} | {m} | {dr} | {bool(sol.converged)} | "
                f"{int(sol.newton_steps)} | {int(sol.linear_steps)} | {float(sol.residual):.2e} | "
                f"{nan} | {float(sol.peak_pressure):.4g} | {dt:.1f} |")
            print(lines[-1], flush=True)
    (ROOT / "benchmarks/results").mkdir(parents=True, exist_ok=True)
    (ROOT / "benchmarks/results/reynolds_stress.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()

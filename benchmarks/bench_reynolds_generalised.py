"""Generalised (HBP) Reynolds benchmark: time, iterations, classical ratio, mesh study, figures.

Run: ``.venv/bin/python benchmarks/bench_reynolds_generalised.py [--quick]``. Writes
``benchmarks/results/reynolds_generalised.md`` and ``docs/figures/reynolds_hbp_*.png``.
Timings on a shared 2-core CPU (other jobs running): read ratios, not absolute values.
"""

import argparse
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import jaxwear  # noqa: E402,F401
from jaxwear._calibration.rheology import Newtonian, Papanastasiou  # noqa: E402
from jaxwear._macro.geometry import thesis_gap  # noqa: E402
from jaxwear._macro.grid import Grid  # noqa: E402
from jaxwear._macro.reynolds.problem import ReynoldsProblem, solve_reynolds  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SLURRIES = {
    "SF 28 %": (13.23, 1.12, 0.58, 2.0),
    "SF 30 %": (19.79, 2.09, 0.53, 2.0),
    "SF 32 %": (61.01, 5.26, 0.48, 2.0),
}


def timed(problem):
    t0 = time.perf_counter()
    sol = solve_reynolds(problem)
    jax.block_until_ready(sol.pressure)
    t1 = time.perf_counter()
    sol = solve_reynolds(problem)
    jax.block_until_ready(sol.pressure)
    t2 = time.perf_counter()
    return sol, t1 - t0, t2 - t1


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    L = 1.5e-3
    h_mins = [16e-6, 8e-6] if args.quick else [16e-6, 8e-6, 4e-6, 2e-6]
    lines = [
        "# Generalised Reynolds benchmark",
        "",
        "Thesis case (Tab. B-4 geometry, u1 = 0, u2 = 2.67 m/s), domain "
        f"[-{L * 1e3:.1f}, {L * 1e3:.1f}] mm squared, graded grids (growth 1.15). "
        "Timings on a shared 2-core CPU with other jobs running; compile time apart. "
        f"Mode: {'--quick' if args.quick else 'full'}.",
        "",
        "| h_min (um) | cells | fluid | peak p (Pa) | load p+ (N) | Newton | GMRES/CG | "
        "compile+run (s) | run (s) | ratio to classical |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    profiles = {}
    for h_min in h_mins:
        grid = Grid.graded(-L, L, -L, L, h_min=h_min, growth=1.15, multiple=8)
        gap = thesis_gap()
        base = None
        for name, rh in [("Newtonian 0.02 Pa s", Newtonian(0.02))] + [
            (k, Papanastasiou(*v)) for k, v in SLURRIES.items()
        ]:
            sol, tc, tr = timed(ReynoldsProblem(grid, gap, rh, 0.0, 2.67))
            if base is None:
                base = tr
            lines.append(
                f"| {h_min * 1e6:g} | {grid.nx}x{grid.ny} | {name} | "
                f"{float(sol.peak_pressure):.1f} | {float(sol.load):.4g} | "
                f"{int(sol.newton_steps)} | {int(sol.linear_steps)} | "
                f"{tc:.1f} | {tr:.2f} | {tr / base:.1f} |"
            )
            print(lines[-1], flush=True)
            if h_min == h_mins[-1]:
                j = grid.ny // 2
                profiles[name] = (grid.x_centres, sol.pressure[j], sol.pressure, grid)
    (ROOT / "benchmarks/results").mkdir(parents=True, exist_ok=True)
    (ROOT / "benchmarks/results/reynolds_generalised.md").write_text("\n".join(lines) + "\n")
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, (x, pj, _, _) in profiles.items():
        ax.plot(x * 1e6, jnp.maximum(pj, 0.0), label=name)
    ax.set_xlim(-400, 400)
    ax.set_xlabel("x (um), y = centre row")
    ax.set_ylabel("p+ (Pa)")
    ax.set_title("Centre-line pressure, Newtonian vs slurries (Fig. B-15/B-16 analogue)")
    ax.legend()
    fig.tight_layout()
    (ROOT / "docs/figures").mkdir(parents=True, exist_ok=True)
    fig.savefig(ROOT / "docs/figures/reynolds_hbp_centreline.png", dpi=120)
    x, _, P, grid = profiles["SF 32 %"]
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    X, Y = grid.meshgrid()
    m = ax.pcolormesh(X * 1e6, Y * 1e6, jnp.maximum(P, 0.0), shading="auto")
    ax.set_xlim(-400, 400)
    ax.set_ylim(-400, 400)
    ax.set_aspect("equal")
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")
    ax.set_title("p+ (Pa), SF 32 % slurry (HBP)")
    fig.colorbar(m)
    fig.tight_layout()
    fig.savefig(ROOT / "docs/figures/reynolds_hbp_map.png", dpi=120)


if __name__ == "__main__":
    main()

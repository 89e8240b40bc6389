"""Generalised (HBP) Reynolds benchmark: the SF 32 % slurry solve against the classical solve.

Run: ``.venv/bin/python benchmarks/bench_reynolds_generalised.py [--quick]``. Writes
``benchmarks/results/reynolds_generalised.md``.

The thesis case (Tab. B-4 geometry, u1 = 0, u2 = 2.67 m/s, 3 mm x 3 mm domain) on the report's
graded 48^2 grid (h_min = 2 um, growth 1.3) and on the 80^2 grid of the headline pins
(``thesis_grid(1)``: h_min = 1 um, growth 1.15). For each design of the film solve: the slurry
solve from its default start (no warm start), its compile time (first call minus a warm call),
the best of several warm calls timed side by side with the classical (Newtonian) solve on the same
grid in the same process, their ratio, and the peak pressure and p+ load against the reference
(the former path). Goal: the slurry solve within 10x of the classical one, with the same answer
(peak and load within 1e-4 relative of the reference). Timings on a shared 2-core CPU with other
jobs running: read ratios, not absolute values.
"""

import argparse
import time
from pathlib import Path

import jax

import jaxwear as jw

ROOT = Path(__file__).resolve().parents[1]
B = 187.5e-6  # b = L_D / 2 of Tab. B-4, m
HALF = 8 * B
SF32 = (61.01, 5.26, 0.48, 2.0)  # Tab. B-2 / B-6: tau_y Pa, C Pa s^n, n -, m s
REPEATS = 3

REFERENCE = (
    jw.FilmQuadrature(tangents="per_direction", newton="reference", table_points=4097),
    jw.NewtonSettings(predict_stresses=False),
)
DESIGNS = [
    ("reference (former path)", *REFERENCE),
    (
        "(a) one linearised film solve per tangent set",
        jw.FilmQuadrature(newton="reference", table_points=4097),
        jw.NewtonSettings(predict_stresses=False),
    ),
    (
        "(a) + (p) trial films warm-started by the predicted stresses",
        jw.FilmQuadrature(newton="reference", table_points=4097),
        jw.NewtonSettings(),
    ),
    (
        "(a) + (p) + (e) fused residual-and-Jacobian film Newton step",
        jw.FilmQuadrature(table_points=4097),
        jw.NewtonSettings(),
    ),
    (
        "(a) + (p) + (e) + (b) 16385-point table, one polish step (default)",
        jw.FilmQuadrature(),
        jw.NewtonSettings(),
    ),
    (
        "default + (d) 4 Gauss points per panel instead of 6",
        jw.FilmQuadrature(n_points=4),
        jw.NewtonSettings(),
    ),
]
QUICK = [0, 4]


def grids():
    g48 = jw.Grid.graded(-HALF, HALF, -HALF, HALF, h_min=2e-6, growth=1.3, h_max=HALF / 8)
    g80 = jw.Grid.graded(
        -HALF, HALF, -HALF, HALF, h_min=1e-6, growth=1.15, h_max=HALF / 16, multiple=8
    )
    return [("48^2 (h_min 2 um, growth 1.3)", g48), ("80^2 (h_min 1 um, growth 1.15)", g80)]


def call(problem, quad=None, settings=None):
    t0 = time.perf_counter()
    if quad is None:
        sol = jw.solve_reynolds(problem)
    else:
        sol = jw.solve_reynolds(problem, quadrature=quad, settings=settings)
    jax.block_until_ready(sol.pressure)
    return sol, time.perf_counter() - t0


def gradient_first_call(grid, quad, settings):
    """Seconds of the first d load / d (tau_y, C, n, m) call (compile included)."""

    def load(params):
        pr = jw.ReynoldsProblem(grid, jw.thesis_gap(), jw.Papanastasiou(*params), 0.0, 2.67)
        return jw.solve_reynolds(pr, quadrature=quad, settings=settings).load

    t0 = time.perf_counter()
    g = jax.grad(load)(jax.numpy.asarray(SF32))
    jax.block_until_ready(g)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    designs = [DESIGNS[i] for i in QUICK] if args.quick else DESIGNS
    lines = [
        "# Generalised Reynolds benchmark: the SF 32 % slurry against the classical solve",
        "",
        "Thesis case (Tab. B-4 geometry, u1 = 0, u2 = 2.67 m/s, 3 mm x 3 mm domain), SF 32 % "
        "slurry (HBP, Tab. B-2: tau_y = 61.01 Pa, C = 5.26 Pa s^n, n = 0.48, m = 2 s), default "
        "start (no warm start), default `NewtonSettings` (rtol 1e-10). Machine: a shared 2-core "
        "CPU with other jobs running (load average ~8): timings are noisy, read the ratios "
        "measured side by side in one process. `run` is the best of "
        f"{REPEATS} warm calls, `compile` the first call minus `run`, `ratio` = slurry run / "
        "classical run (same grid, same loop). Peak and load differences are relative to the "
        f"reference row. Goal: ratio <= 10 with |d peak|, |d load| <= 1e-4. Mode: "
        f"{'--quick' if args.quick else 'full'}.",
        "",
        "| grid | design | classical run (ms) | slurry run (s) | ratio | compile (s) | "
        "peak (Pa) | d peak | d load | Newton | GMRES |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    gradient_rows = []
    for gname, grid in grids():
        newt = jw.ReynoldsProblem(grid, jw.thesis_gap(), jw.Newtonian(0.02), 0.0, 2.67)
        slurry = jw.ReynoldsProblem(grid, jw.thesis_gap(), jw.Papanastasiou(*SF32), 0.0, 2.67)
        call(newt)
        ref = None
        for name, quad, settings in designs:
            sol, first = call(slurry, quad, settings)
            runs, classical = [], []
            for _ in range(REPEATS):
                classical.append(min(call(newt)[1] for _ in range(3)))
                runs.append(call(slurry, quad, settings)[1])
            run, tc = min(runs), min(classical)
            peak, load = float(sol.peak_pressure), float(sol.load)
            if ref is None:
                ref = (peak, load)
            lines.append(
                f"| {gname} | {name} | {tc * 1e3:.1f} | {run:.2f} | {run / tc:.0f} | "
                f"{first - run:.1f} | {peak:.2f} | {peak / ref[0] - 1:.1e} | "
                f"{load / ref[1] - 1:.1e} | {int(sol.newton_steps)} | {int(sol.linear_steps)} |"
            )
            print(lines[-1], flush=True)
        if not args.quick and grid.shape == (80, 80):
            quad, settings = DESIGNS[4][1], DESIGNS[4][2]
            gradient_rows.append(
                f"| {gname} | default | {gradient_first_call(grid, quad, settings):.1f} |"
            )
            print(gradient_rows[-1], flush=True)
    if gradient_rows:
        lines += [
            "",
            "First call of the gradient of the slurry's load with respect to (tau_y, C, n, m) "
            "(the first `jax.grad` call compiles the forward and backward passes together, "
            "so this is their compile and run; goal: under 20 s):",
            "",
            "| grid | design | first gradient call (s) |",
            "|---|---|---|",
            *gradient_rows,
        ]
    (ROOT / "benchmarks/results").mkdir(parents=True, exist_ok=True)
    (ROOT / "benchmarks/results/reynolds_generalised.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()

"""Generalised (HBP) Reynolds benchmark: the SF 32 % slurry solve against the classical solve.

Run: ``.venv/bin/python benchmarks/bench_reynolds_generalised.py [--quick] [--sizes 48 80 144]``.
Writes ``benchmarks/results/reynolds_generalised.md``.

The thesis case (Tab. B-4 geometry, u1 = 0, u2 = 2.67 m/s, 3 mm x 3 mm domain) on the report's
graded 48^2 grid (h_min = 2 um, growth 1.3), on the 80^2 grid of the headline pins
(``thesis_grid(1)``: h_min = 1 um, growth 1.15) and on a 144^2 grid (h_min = 0.5 um, growth
1.15). For each film coupling of the Newton iteration (``NewtonSettings.films``): the slurry
solve from its default start (cold), its compile time (first call minus a warm call), the best of
several calls timed side by side with the classical (Newtonian) solve on the same grid in the
same process, their ratio; a warm re-solve (a wear step of 0.1 um on a ring of matrix cells,
started from the unworn pressure, ``initial_pressure``) against the classical warm re-solve of
the same step; the counts of Newton steps, GMRES steps and film evaluations (trials; each one
evaluation of the film at every face point); and the peak pressure and p+ load against the
former path (``"nested"``). Goals: cold ratio <= 10, warm ratio <= 2, the same answer (peak
and load within 2e-5 relative, the headline pins' tolerance). Timings on a shared 2-core CPU
with other jobs running: read ratios, not absolute values.
"""

import argparse
import time
from pathlib import Path

import jax
import jax.numpy as jnp

import jaxwear as jw

ROOT = Path(__file__).resolve().parents[1]
B = 187.5e-6  # b = L_D / 2 of Tab. B-4, m
HALF = 8 * B
SF32 = (61.01, 5.26, 0.48, 2.0)  # Tab. B-2 / B-6: tau_y Pa, C Pa s^n, n -, m s
REPEATS = 3

DESIGNS = [
    ("nested (former default)", jw.NewtonSettings(films="nested")),
    ("(2) closed-form tangents, films solved per trial", jw.NewtonSettings(films="closed")),
    ("(1)+(2) joint: wall stresses as unknowns", jw.NewtonSettings(films="joint")),
]


def grids(sizes):
    out = []
    if 48 in sizes:
        g = jw.Grid.graded(-HALF, HALF, -HALF, HALF, h_min=2e-6, growth=1.3, h_max=HALF / 8)
        out.append(("48^2 (h_min 2 um, growth 1.3)", g))
    if 80 in sizes:
        g = jw.Grid.graded(
            -HALF, HALF, -HALF, HALF, h_min=1e-6, growth=1.15, h_max=HALF / 16, multiple=8
        )
        out.append(("80^2 (h_min 1 um, growth 1.15)", g))
    if 144 in sizes:
        g = jw.Grid.graded(
            -HALF, HALF, -HALF, HALF, h_min=0.5e-6, growth=1.15, h_max=HALF / 32, multiple=8
        )
        out.append((f"{g.shape[0]}x{g.shape[1]} (h_min 0.5 um, growth 1.15)", g))
    return out


def wear_step(grid, depth=0.1e-6):
    """0.1 um of wear on the matrix cells of a ring around the diamond."""
    X, Y = grid.meshgrid()
    r = jnp.abs(X) + jnp.abs(Y)
    return jnp.where((r > 0.7 * B) & (r < 3.2 * B), depth, 0.0)


def call(problem, settings=None, initial=None):
    t0 = time.perf_counter()
    kw = {} if settings is None else {"settings": settings}
    sol = jw.solve_reynolds(problem, initial_pressure=initial, **kw)
    jax.block_until_ready(sol.pressure)
    return sol, time.perf_counter() - t0


def film_evaluations(problem, settings):
    """Trials of the coupled iterations (None for the nested path)."""
    from jaxwear._macro.geometry import face_gaps
    from jaxwear._macro.reynolds.generalised import solve_generalised

    fg = face_gaps(problem.gap, problem.grid, problem.worn, problem.n_quad)
    sol = solve_generalised(problem.grid, fg, problem.rheology, 0.0, 2.67, settings=settings)
    return None if sol.film_evaluations is None else int(sol.film_evaluations)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="48^2 only")
    ap.add_argument("--sizes", type=int, nargs="+", default=[48, 80, 144])
    ap.add_argument("--designs", type=int, nargs="+", default=None)
    ap.add_argument("--out", default="benchmarks/results/reynolds_generalised.md")
    args = ap.parse_args()
    sizes = [48] if args.quick else args.sizes
    designs = DESIGNS if args.designs is None else [DESIGNS[i] for i in args.designs]
    lines = [
        "# Generalised Reynolds benchmark: the SF 32 % slurry against the classical solve",
        "",
        "Thesis case (Tab. B-4 geometry, u1 = 0, u2 = 2.67 m/s, 3 mm x 3 mm domain), SF 32 % "
        "slurry (HBP, Tab. B-2: tau_y = 61.01 Pa, C = 5.26 Pa s^n, n = 0.48, m = 2 s), default "
        "start, `NewtonSettings(films=...)` otherwise default (rtol 1e-10). Machine: a 2-core "
        "CPU shared with six other jobs (loaded): timings are noisy, read the ratios measured "
        f"side by side in one process. `run` is the best of {REPEATS} calls after the first, "
        "`compile` the first call minus `run`, `ratio` = slurry run / classical run (same grid, "
        "interleaved). `warm`: a wear step of 0.1 um on a ring of matrix cells, started from "
        "the unworn pressure, against the classical solve of the same step warm-started the same "
        "way. `evals`: film evaluations (trials) of the coupled iterations. Peak and load "
        "differences are relative to the `nested` row of the same grid. Goals: ratio <= 10, "
        f"warm ratio <= 2, |d peak|, |d load| <= 2e-5. Sizes: {sizes}.",
        "",
        "| grid | design | classical (ms) | slurry (s) | ratio | compile (s) | warm classical "
        "(ms) | warm slurry (s) | warm ratio | peak (Pa) | d peak | d load | Newton | GMRES | "
        "evals | warm Newton |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    out = ROOT / args.out
    for gname, grid in grids(sizes):
        zero = jnp.zeros(grid.shape)
        worn = wear_step(grid)
        newt = jw.ReynoldsProblem(grid, jw.thesis_gap(), jw.Newtonian(0.02), 0.0, 2.67, zero)
        newt_w = jw.ReynoldsProblem(grid, jw.thesis_gap(), jw.Newtonian(0.02), 0.0, 2.67, worn)
        law = jw.Papanastasiou(*SF32)
        slurry = jw.ReynoldsProblem(grid, jw.thesis_gap(), law, 0.0, 2.67, zero)
        slurry_w = jw.ReynoldsProblem(grid, jw.thesis_gap(), law, 0.0, 2.67, worn)
        base_n = call(newt)[0]
        call(newt_w, initial=base_n.pressure)
        ref = None
        for name, settings in designs:
            sol, first = call(slurry, settings)
            warm_sol, warm_first = call(slurry_w, settings, sol.pressure)
            runs, classical, warm, warm_cl = [], [], [], []
            for _ in range(REPEATS):
                classical.append(min(call(newt)[1] for _ in range(3)))
                runs.append(call(slurry, settings)[1])
                warm_cl.append(min(call(newt_w, initial=base_n.pressure)[1] for _ in range(3)))
                warm.append(call(slurry_w, settings, sol.pressure)[1])
            run, tc, tw, twc = min(runs), min(classical), min(warm), min(warm_cl)
            peak, load = float(sol.peak_pressure), float(sol.load)
            if ref is None:
                ref = (peak, load)
            evals = film_evaluations(slurry, settings)
            lines.append(
                f"| {gname} | {name} | {tc * 1e3:.1f} | {run:.3f} | {run / tc:.0f} | "
                f"{first - run:.1f} | {twc * 1e3:.1f} | {tw:.3f} | {tw / twc:.0f} | "
                f"{peak:.2f} | {peak / ref[0] - 1:.1e} | {load / ref[1] - 1:.1e} | "
                f"{int(sol.newton_steps)} | {int(sol.linear_steps)} | "
                f"{'-' if evals is None else evals} | {int(warm_sol.newton_steps)} |"
            )
            print(lines[-1], flush=True)
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text("\n".join(lines) + "\n")  # partial table after every row
    out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()

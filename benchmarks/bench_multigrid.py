"""Multigrid-preconditioned CG on graded grids: the V-cycle's cost, against spsolve and pyamg.

Run: `.venv/bin/python benchmarks/bench_multigrid.py [--quick] [--repeats N]`
(pyamg: `pip install -e .[bench]` or `.venv/bin/pip install pyamg`; without it the pyamg
columns are left empty).

Writes `benchmarks/results/multigrid.md` and `multigrid_raw.json`.

Problem: the classical Reynolds equation of the thesis case (Tab. B-4) on [-8b, 8b]^2, on graded
grids of 80^2, 160^2, 256^2 and 320^2 cells chosen so that each one's peak pressure lies within
0.1 % of the converged peak (Richardson-extrapolated peak of the mesh study,
benchmarks/results/reynolds_classical.md: 59426 Pa). Every solver solves the identical matrix
(`diffusion_matrix_scipy` of the same face conductances) to ||b - A p|| <= 1e-10 ||b||.

Measured per grid:
- jaxwear `solve_classical_reynolds` (assembly + multigrid-CG): warm time (best of N after
  compilation) and compile time (first call minus warm time);
- CG steps and the cost of one V-cycle in stencil applications (`apply_diffusion`): the V-cycle
  is timed inside a `fori_loop` (its set-up amortised), the stencil apply alone, both best of N;
- the V-cycle designs side by side: the former one (separate residual and update passes,
  omega = 0.8), the fused line steps with omega = 0.8, and the default (fused, omega = 0.6);
- `scipy.sparse.linalg.spsolve` (SuperLU) and pyamg (smoothed aggregation + CG with the
  symmetric strength measure, theta = 0.25: the default one stalls near 2e-7; set-up
  included, and the solve alone), best of N;
- the peak pressure of each solution against the converged peak.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import scipy
import scipy.sparse.linalg as spla
from jax import lax

import jaxwear  # noqa: F401  (float64)
from jaxwear._macro.finite_volume import apply_diffusion, diffusion_matrix_scipy
from jaxwear._macro.geometry import thesis_gap
from jaxwear._macro.grid import Grid
from jaxwear._macro.reynolds.classical import classical_system, solve_classical_reynolds
from jaxwear._numerics import multigrid as mg
from jaxwear._numerics.cg import pcg

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results")
B = 187.5e-6
L = 8 * B
ETA, U1, U2 = 0.02, 0.0, 2.67
CONVERGED_PEAK = 59426.0  # Pa, Richardson-extrapolated (reynolds_classical.md)
RTOL = 1e-10

# (cells per side, h_min (m), growth, h_max (m)): graded grids whose peak is within 0.1 %
GRIDS = [
    (80, 0.2e-6, 1.2, L / 4),
    (160, 0.15e-6, 1.1, L / 32),
    (256, 0.15e-6, 1.05, L / 8),
    (320, 0.25e-6, 1.0375, L / 64),  # level k = 3 of the mesh study
]


def make_grid(h_min, growth, h_max):
    return Grid.graded(-L, L, -L, L, h_min=h_min, growth=growth, h_max=h_max, multiple=8)


# -- the former V-cycle (residual pass, Thomas solve, update pass), for the comparison ---------
def former_preconditioner(Kx, Ky, omega=0.8):
    """The V-cycle before the fused line steps: each line step forms the residual r - A z with
    a stencil apply, solves the line blocks, and adds omega times the solve."""
    levels = mg._build_levels(Kx, Ky)
    coarse_inv = jnp.linalg.inv(mg._dense_operator(levels[-1]))

    def relax(lev, r, z, d):
        res = r - apply_diffusion(None, lev.Kx, lev.Ky, z)
        if d == "x":
            return z + omega * mg._thomas_solve(lev.xlines, res.T).T
        return z + omega * mg._thomas_solve(lev.ylines, res)

    def vcycle(level, r):
        if level == len(levels) - 1:
            return (coarse_inv @ r.ravel()).reshape(r.shape)
        lev = levels[level]
        z = jnp.zeros_like(r)
        for d in ("x", "y"):
            z = relax(lev, r, z, d)
        res = r - apply_diffusion(None, lev.Kx, lev.Ky, z)
        z = z + mg._prolong(vcycle(level + 1, mg._restrict(res)), r.shape)
        for d in ("y", "x"):
            z = relax(lev, r, z, d)
        return z

    return lambda r: vcycle(0, r)


DESIGNS = {
    "former (residual + update passes, omega 0.8)": lambda Kx, Ky: former_preconditioner(Kx, Ky),
    "fused line steps, omega 0.8": lambda Kx, Ky: mg.multigrid_preconditioner(
        None, Kx, Ky, omega=0.8
    ),
    "fused line steps, omega 0.6 (default)": lambda Kx, Ky: mg.multigrid_preconditioner(
        None, Kx, Ky
    ),
}


def interleaved_best(fns, repeats):
    """Compile (first call) every callable of `fns`, then time them in turns, `repeats`
    rounds: the best time of each (s), the compile time (first call minus best, s) and the
    last outputs. Taking turns exposes every callable to the same load of the shared machine."""
    first, outs = {}, {}
    for k, f in fns.items():
        t0 = time.perf_counter()
        outs[k] = jax.block_until_ready(f())
        first[k] = time.perf_counter() - t0
    best = dict.fromkeys(fns, np.inf)
    for _ in range(repeats):
        for k, f in fns.items():
            t0 = time.perf_counter()
            outs[k] = jax.block_until_ready(f())
            best[k] = min(best[k], time.perf_counter() - t0)
    return best, {k: first[k] - best[k] for k in fns}, outs


def design_callables(Kx, Ky, b, name, make_precond):
    """The PCG solve, one and 21 V-cycles (set-up included) of one design, as callables."""

    def solve(Kx, Ky, b):
        res = pcg(
            lambda p: apply_diffusion(None, Kx, Ky, p),
            b,
            make_precond(Kx, Ky),
            rtol=RTOL,
            max_iter=200,
        )
        return res.x, res.iterations

    def cycles(Kx, Ky, b, n):
        M = make_precond(Kx, Ky)
        return lax.fori_loop(0, n, lambda i, r: b + 1e-12 * M(r), b)

    solve_j = jax.jit(solve)
    cyc = jax.jit(cycles, static_argnums=3)
    return {
        (name, "solve"): lambda: solve_j(Kx, Ky, b),
        (name, "cycles1"): lambda: cyc(Kx, Ky, b, 1),
        (name, "cycles21"): lambda: cyc(Kx, Ky, b, 21),
    }


def pyamg_figures(A, b, repeats):
    """Smoothed aggregation + CG. pyamg's default strength of connection stalls on this matrix
    (relative residual ~2e-7 after 200 CG steps at 80^2: the 1e6 jumps of h^3 and the cell
    aspect ratios); the symmetric strength measure with theta = 0.25 converges, and is used."""
    try:
        import pyamg
    except ImportError:
        return None
    A = A.tocsr()
    best_total, best_solve = np.inf, np.inf
    for _ in range(max(repeats, 1)):
        t0 = time.perf_counter()
        ml = pyamg.smoothed_aggregation_solver(A, strength=("symmetric", {"theta": 0.25}))
        t1 = time.perf_counter()
        res = []
        x = ml.solve(b, tol=RTOL, accel="cg", maxiter=200, residuals=res)
        t2 = time.perf_counter()
        best_total = min(best_total, t2 - t0)
        best_solve = min(best_solve, t2 - t1)
    rel = np.linalg.norm(b - A @ x) / np.linalg.norm(b)
    return dict(
        pyamg_s=best_total,
        pyamg_solve_s=best_solve,
        pyamg_iterations=len(res) - 1,
        pyamg_residual=float(rel),
        x=x,
        version=pyamg.__version__,
    )


def run(grids, repeats):
    rows, designs = [], []
    # stencil applies in a loop, like the V-cycles (t(21) - t(1)) / 20: the same method for both
    applies = jax.jit(
        lambda Kx, Ky, b, n: lax.fori_loop(
            0, n, lambda i, p: b + 1e-12 * apply_diffusion(None, Kx, Ky, p), b
        ),
        static_argnums=3,
    )
    for _n, h_min, growth, h_max in grids:
        grid = make_grid(h_min, growth, h_max)
        gap = thesis_gap()
        sys_ = jax.jit(lambda g, gap=gap: classical_system(g, gap, ETA, U1, U2))(grid)
        Kx, Ky, b = sys_.Kx, sys_.Ky, sys_.rhs
        A = diffusion_matrix_scipy(Kx, Ky).tocsc()
        bn = np.asarray(b).ravel()
        fns = {
            "jaxwear": lambda grid=grid, gap=gap: solve_classical_reynolds(grid, gap, ETA, U1, U2),
            "apply1": lambda Kx=Kx, Ky=Ky, b=b: applies(Kx, Ky, b, 1),
            "apply21": lambda Kx=Kx, Ky=Ky, b=b: applies(Kx, Ky, b, 21),
            "spsolve": lambda A=A, bn=bn: spla.spsolve(A, bn),
        }
        for name, make in DESIGNS.items():
            fns |= design_callables(Kx, Ky, b, name, make)
        best, comp, outs = interleaved_best(fns, repeats)
        t_jw, t_sp = best["jaxwear"], best["spsolve"]
        t_apply = (best["apply21"] - best["apply1"]) / 20
        sol, x_sp = outs["jaxwear"], outs["spsolve"]
        amg = pyamg_figures(A, bn, max(repeats // 2, 1))
        dflt = next(k for k in DESIGNS if k.endswith("(default)"))

        def vcycle(name, best=best):
            t_v = max(best[(name, "cycles21")] - best[(name, "cycles1")], 0.0) / 20
            return t_v, max(best[(name, "cycles1")] - t_v, 0.0)

        p = np.asarray(sol.pressure)
        t_v, t_setup = vcycle(dflt)
        row = dict(
            n=grid.nx,
            unknowns=grid.nx * grid.ny,
            h_min_um=h_min * 1e6,
            growth=growth,
            iterations=int(sol.iterations),
            compile_s=comp["jaxwear"],
            jaxwear_s=t_jw,
            apply_ms=t_apply * 1e3,
            vcycle_applies=t_v / t_apply,
            setup_applies=t_setup / t_apply,
            spsolve_s=t_sp,
            ratio_spsolve=t_sp / t_jw,
            peak_jw_Pa=float(p.max()),
            peak_err_jw=abs(float(p.max()) / CONVERGED_PEAK - 1),
            peak_sp_Pa=float(x_sp.max()),
            peak_err_sp=abs(float(x_sp.max()) / CONVERGED_PEAK - 1),
            rel_diff_spsolve=float(np.linalg.norm(p.ravel() - x_sp) / np.linalg.norm(x_sp)),
        )
        if amg is not None:
            row |= dict(
                pyamg_s=amg["pyamg_s"],
                pyamg_solve_s=amg["pyamg_solve_s"],
                pyamg_iterations=amg["pyamg_iterations"],
                pyamg_residual=amg["pyamg_residual"],
                ratio_pyamg=amg["pyamg_s"] / t_jw,
                ratio_pyamg_solve=amg["pyamg_solve_s"] / t_jw,
                peak_amg_Pa=float(amg["x"].max()),
                peak_err_amg=abs(float(amg["x"].max()) / CONVERGED_PEAK - 1),
                pyamg_version=amg["version"],
            )
        rows.append(row)
        print("grid", row, flush=True)
        for name in DESIGNS:
            x, its = outs[(name, "solve")]
            t_s = best[(name, "solve")]
            t_v, _ = vcycle(name)
            d = dict(
                n=grid.nx,
                design=name,
                iterations=int(its),
                vcycle_applies=t_v / t_apply,
                vcycle_ms=t_v * 1e3,
                solve_s=t_s,
                compile_s=comp[(name, "solve")],
                ratio_spsolve=t_sp / t_s,
                ratio_pyamg=(amg["pyamg_s"] / t_s) if amg else float("nan"),
                rel_diff_spsolve=float(
                    np.linalg.norm(np.asarray(x).ravel() - x_sp) / np.linalg.norm(x_sp)
                ),
            )
            designs.append(d)
            print("design", d, flush=True)
    return rows, designs


def md_table(rows, cols, fmt):
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(fmt.get(c, "{}").format(r.get(c, "")) for c in cols) + " |")
    return "\n".join(out)


def write_report(state):
    env = (
        f"jax {jax.__version__}, scipy {scipy.__version__}, numpy {np.__version__}, "
        f"Python {platform.python_version()}, {platform.machine()}"
    )
    rows, designs = state["rows"], state["designs"]
    amg_v = next((r["pyamg_version"] for r in rows if "pyamg_version" in r), None)
    fmt = {
        "h_min_um": "{:.3g}",
        "growth": "{:.4g}",
        "compile_s": "{:.1f}",
        "jaxwear_s": "{:.4f}",
        "apply_ms": "{:.3f}",
        "vcycle_applies": "{:.1f}",
        "setup_applies": "{:.1f}",
        "spsolve_s": "{:.4f}",
        "pyamg_s": "{:.3f}",
        "pyamg_solve_s": "{:.3f}",
        "ratio_spsolve": "{:.2f}",
        "ratio_pyamg": "{:.2f}",
        "ratio_pyamg_solve": "{:.2f}",
        "peak_jw_Pa": "{:.1f}",
        "peak_sp_Pa": "{:.1f}",
        "peak_amg_Pa": "{:.1f}",
        "peak_err_jw": "{:.1e}",
        "peak_err_sp": "{:.1e}",
        "peak_err_amg": "{:.1e}",
        "pyamg_residual": "{:.1e}",
        "rel_diff_spsolve": "{:.1e}",
        "vcycle_ms": "{:.3f}",
        "solve_s": "{:.4f}",
    }
    lines = [
        "# Multigrid-CG on graded grids: V-cycle cost, spsolve, pyamg",
        "",
        f"Generated by `benchmarks/bench_multigrid.py`{' --quick' if state['quick'] else ''} "
        f"(best of {state['repeats']} after warm-up, the solvers timed in turns). {env}; pyamg "
        f"{amg_v or 'not installed (pip install -e .[bench])'}. **Timings on a shared 2-core "
        "CPU with other jobs running**: absolute times are noisy; every ratio compares runs "
        "made next to each other in the same process.",
        "",
        "Thesis case Tab. B-4 on [-8b, 8b]^2 (b = 187.5 um), classical Reynolds, "
        f"||b - A p|| <= {RTOL:g} ||b|| for every solver, on the identical matrix. Grids: "
        "graded, chosen so that the peak is within 0.1 % of the converged peak "
        f"({CONVERGED_PEAK:.0f} Pa, Richardson-extrapolated, reynolds_classical.md).",
        "",
        "Goals: jaxwear >= 10x faster than `scipy.sparse.linalg.spsolve`, faster than pyamg "
        "(smoothed aggregation + CG, set-up included); one V-cycle <= 10 stencil applies.",
        "",
        "## jaxwear (default V-cycle) against spsolve and pyamg",
        "",
        "jaxwear_s: `solve_classical_reynolds` (assembly + set-up + CG), warm; compile_s apart. "
        "vcycle_applies: one V-cycle / one `apply_diffusion` (each timed in a `fori_loop`, "
        "(t(21) - t(1)) / 20, so the V-cycle's set-up drops out); apply_ms: one apply; "
        "setup_applies: the hierarchy and line factorisations, once per solve. "
        "ratio_* = other time / jaxwear time.",
        "",
        md_table(
            rows,
            [
                "n",
                "unknowns",
                "h_min_um",
                "growth",
                "iterations",
                "compile_s",
                "jaxwear_s",
                "apply_ms",
                "vcycle_applies",
                "setup_applies",
                "spsolve_s",
                "ratio_spsolve",
                "pyamg_s",
                "pyamg_solve_s",
                "pyamg_iterations",
                "ratio_pyamg",
                "ratio_pyamg_solve",
            ],
            fmt,
        ),
        "",
        "Peak pressure of each solution (Pa) and the relative difference to spsolve:",
        "",
        md_table(
            rows,
            [
                "n",
                "peak_jw_Pa",
                "peak_err_jw",
                "peak_sp_Pa",
                "peak_err_sp",
                "peak_amg_Pa",
                "peak_err_amg",
                "pyamg_residual",
                "rel_diff_spsolve",
            ],
            fmt,
        ),
        "",
        "## V-cycle designs (the same CG, the same matrix)",
        "",
        "solve_s: the jitted PCG alone (no assembly); ratio_spsolve / ratio_pyamg against the "
        "spsolve time and the pyamg time (set-up included) of the table above.",
        "",
        md_table(
            designs,
            [
                "n",
                "design",
                "iterations",
                "vcycle_ms",
                "vcycle_applies",
                "solve_s",
                "compile_s",
                "ratio_spsolve",
                "ratio_pyamg",
                "rel_diff_spsolve",
            ],
            fmt,
        ),
        "",
    ]
    lines += state.get("notes", [])
    with open(os.path.join(RESULTS, "multigrid.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


NOTES = [
    "## Designs tried and not kept (measured while profiling, 320^2 graded, same machine)",
    "",
    "- Profile of the former V-cycle at 320^2: 25-29 stencil applies per V-cycle, of which the "
    "finest level takes ~87 % (coarser levels: 2.4, 0.7, 0.2 applies...); one line step "
    "(residual apply, transposes, Thomas scans, update) ~3.4 applies, the Thomas scans alone "
    "1.2-2.2; restriction + prolongation 0.3. The time is memory traffic on the finest level, "
    "not scan latency: unrolling the scans (2-32 steps) does not help (x6 worse at 16).",
    "- The same profiling runs with the fused line steps (kept): 20-24 applies per V-cycle "
    "(set-up included: 19.8-23.3); one line step 1.8 applies (y lines), 2.2-2.6 (x lines, with "
    "their two transposes); the parts of the finest level add up to ~10 applies, the whole "
    "V-cycle measures about twice that. The V-cycle figures of the tables above scatter with "
    "the load of the shared machine (10-29 applies); the CG steps do not.",
    "- Cyclic reduction for the line blocks (factors kept per reduction level, strided slices, "
    "no transposes): same solution (3.7e-16), but ~71 applies per V-cycle (set-up included) "
    "and 66 s compile: many small strided kernels; rejected.",
    "- LAPACK batched gtsv (`lax.linalg.tridiagonal_solve`): 2.2 ms per x-line solve against "
    "0.6 ms for the Thomas scans.",
    "- Exact coarse solve on a larger coarsest level (<= 600 cells, dense inverse): one CG step "
    "fewer, but the inverse's set-up costs more than the V-cycles it saves.",
    "- Scaling the coarse correction by 1.2-1.7 (with omega = 0.6): 21-48 CG steps against 17.",
    "- One line direction per level (x on even levels, y on odd): no convergence in 200 steps.",
    "- Damping: CG steps at 320^2 for omega = 0.4, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8: "
    "26, 19, 17, 17, 17, 18, 20, 23 (80^2 of the refinement sequence: 21, 16, 15, 14, 14, 15, "
    "16, 18); omega = 1: 70.",
    "",
]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="80^2 and 160^2 only")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    os.makedirs(RESULTS, exist_ok=True)
    grids = GRIDS[:2] if args.quick else GRIDS
    rows, designs = run(grids, args.repeats)
    state = dict(rows=rows, designs=designs, quick=args.quick, repeats=args.repeats, notes=NOTES)
    with open(os.path.join(RESULTS, "multigrid_raw.json"), "w") as f:
        json.dump(state, f, indent=1)
    write_report(state)


if __name__ == "__main__":
    sys.exit(main())

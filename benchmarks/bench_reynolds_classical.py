"""Classical (Newtonian) Reynolds: mesh study of the thesis case, and multigrid-CG against scipy.

Run: `.venv/bin/python benchmarks/bench_reynolds_classical.py [--quick] [--part all|mesh|timing]`

Writes `benchmarks/results/reynolds_classical.md` (tables), `reynolds_classical_*.csv`, and the
figures `docs/figures/reynolds_newtonian_map.png`, `reynolds_newtonian_profile.png`,
`mesh_study_newtonian.png`.

Thesis case (Tab. B-4): h_c0 = 80 um, delta_D/h_c0 = 0.01, L_D = 375 um (b = 187.5 um),
u1 = 0, u2 = 2.67 m/s, eta = 0.02 Pa s, p = 0 on the boundary of the square [-L, L]^2.
"""

from __future__ import annotations

import argparse
import csv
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

import jaxwear  # noqa: F401  (float64)
from jaxwear._macro.finite_volume import diffusion_matrix_scipy
from jaxwear._macro.geometry import thesis_gap
from jaxwear._macro.grid import Grid
from jaxwear._macro.reynolds.classical import classical_system, load, solve_classical_reynolds

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results")
FIGURES = os.path.join(HERE, "..", "docs", "figures")
B = 187.5e-6
ETA, U1, U2 = 0.02, 0.0, 2.67
THESIS_PEAK = 10977.0  # Pa, Tab. B-5 mesh 4 (10.98 kPa)
THESIS_MESH = [(36, 2694), (18, 5609), (10, 8916), (9, 10977), (8.33, 10963), (8, 10981),
               (6.36, 10678)]  # Tab. B-5: min element size (um), p_max (Pa)


def graded(L, k, h0=2e-6, g0=0.3, hmax_frac=1 / 8):
    """Graded grid number k of the refinement sequence (the same map, spacing / 2^k)."""
    s = 2.0**k
    return Grid.graded(-L, L, -L, L, h_min=h0 / s, growth=1 + g0 / s, h_max=L * hmax_frac / s,
                       x_focus=(0.0,), y_focus=(0.0,), multiple=8)


def timed_solve(grid, gap=None, repeats=3):
    gap = thesis_gap() if gap is None else gap
    t0 = time.perf_counter()
    sol = solve_classical_reynolds(grid, gap, ETA, U1, U2)
    jax.block_until_ready(sol.pressure)
    first = time.perf_counter() - t0
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        sol = solve_classical_reynolds(grid, gap, ETA, U1, U2)
        jax.block_until_ready(sol.pressure)
        best = min(best, time.perf_counter() - t0)
    return sol, first - best, best


def summary(grid, sol):
    p = sol.pressure
    return dict(nx=grid.nx, ny=grid.ny, h_min_um=float(jnp.min(grid.dx)) * 1e6,
                peak_Pa=float(jnp.max(p)), load_pos_N=float(load(grid, p, positive_only=True)),
                iterations=int(sol.iterations), residual=float(sol.residual))


def write_csv(name, rows):
    if not rows:
        return
    with open(os.path.join(RESULTS, name), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def md_table(rows, cols, fmt):
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(fmt.get(c, "{}").format(r[c]) for c in cols) + " |")
    return "\n".join(out)


# ------------------------------------------------------------------------------------------
def mesh_study(quick):
    out = {}
    L = 8 * B
    ks = range(3) if quick else range(5)
    rows = []
    for k in ks:
        grid = graded(L, k)
        sol, tc, tr = timed_solve(grid, repeats=1)
        r = summary(grid, sol) | dict(k=k, run_s=tr, compile_s=tc)
        rows.append(r)
        print("graded", r, flush=True)
    # Richardson extrapolation of the peak (observed order from the last three levels)
    pk = np.array([r["peak_Pa"] for r in rows])
    d1, d2 = pk[-2] - pk[-3], pk[-1] - pk[-2]
    order = np.log2(abs(d1 / d2)) if d2 != 0 else np.nan
    extrap = pk[-1] + d2 / (2**order - 1) if np.isfinite(order) and order > 0.5 else pk[-1]
    out["graded"] = rows
    out["peak_order"] = float(order)
    out["peak_extrapolated"] = float(extrap)
    write_csv("reynolds_classical_mesh_graded.csv", rows)

    # domain size at a fixed tip resolution (level 3 spacing law)
    rows_d = []
    for Lb in ((2, 4, 8) if quick else (2, 4, 8, 16)):
        Ld = Lb * B
        grid = Grid.graded(-Ld, Ld, -Ld, Ld, h_min=2e-6 / 8, growth=1 + 0.3 / 8,
                           h_max=8 * B / 8 / 8, multiple=8)
        sol, tc, tr = timed_solve(grid, repeats=0)
        r = summary(grid, sol) | dict(L_over_b=Lb)
        rows_d.append(r)
        print("domain", r, flush=True)
    out["domain"] = rows_d
    write_csv("reynolds_classical_domain.csv", rows_d)

    # uniform grids of the thesis's element sizes on [-4b, 4b]^2
    rows_u = []
    Lu = 4 * B
    sizes = (36, 18, 9) if quick else [s for s, _ in THESIS_MESH] + [4, 2]
    for size in sizes:
        n = int(round(2 * Lu / (size * 1e-6)))
        grid = Grid.uniform(-Lu, Lu, -Lu, Lu, n, n)
        sol, tc, tr = timed_solve(grid, repeats=0)
        r = summary(grid, sol) | dict(size_um=size, dx_um=2 * Lu / n * 1e6)
        rows_u.append(r)
        print("uniform", r, flush=True)
    out["uniform"] = rows_u
    write_csv("reynolds_classical_mesh_uniform.csv", rows_u)

    # Fig. B-18 trend: peak pressure against delta_D / h_c0 on one fine graded grid (one
    # compilation: delta_D is an array)
    grid = Grid.graded(-L, L, -L, L, h_min=0.05e-6, growth=1.04, h_max=L / 64, multiple=8)
    rows_b = []
    for ratio in ((0.005, 0.01, 0.05) if quick else (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1,
                                                      0.2)):
        sol, tc, tr = timed_solve(grid, thesis_gap(80e-6, ratio, 375e-6), repeats=0)
        r = summary(grid, sol) | dict(delta_ratio=ratio)
        rows_b.append(r)
        print("B-18", r, flush=True)
    out["delta"] = rows_b
    write_csv("reynolds_classical_delta.csv", rows_b)

    out["gradients"] = gradients(graded(L, 2))
    make_figures(out, ks[-1])
    return out


def gradients(grid):
    """Implicit gradients of the peak and the p+ load w.r.t. eta, h_c0, L_D vs central FD."""

    def outputs(eta, h_c0, L_D):
        sol = solve_classical_reynolds(grid, thesis_gap(h_c0, 0.01, L_D), eta, U1, U2)
        return jnp.stack([jnp.max(sol.pressure), load(grid, sol.pressure, positive_only=True)])

    x0 = np.array([ETA, 80e-6, 375e-6])
    jac = jax.jit(jax.jacrev(outputs, argnums=(0, 1, 2)))
    t0 = time.perf_counter()
    J = np.stack(jax.block_until_ready(jac(*x0)), axis=1)
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(jac(*x0))
    t_grad = time.perf_counter() - t0
    rows = []
    for k, name in enumerate(("eta", "h_c0", "L_D")):
        e = np.zeros(3)
        e[k] = 1e-6 * x0[k]
        fd = (np.asarray(outputs(*(x0 + e))) - np.asarray(outputs(*(x0 - e)))) / (2 * e[k])
        for i, out_name in enumerate(("peak_Pa", "load_pos_N")):
            rows.append(dict(output=out_name, parameter=name, implicit=float(J[i, k]),
                             central_fd=float(fd[i]),
                             rel_diff=float(abs(J[i, k] / fd[i] - 1))))
    print("gradients", rows, t_first, t_grad, flush=True)
    return dict(rows=rows, nx=grid.nx, jacobian_s=t_grad, jacobian_compile_s=t_first - t_grad)


def make_figures(out, k):
    """Figures from the graded solve of level k and the mesh-study tables."""
    grid = graded(8 * B, k)
    sol = solve_classical_reynolds(grid, thesis_gap(), ETA, U1, U2)
    figures(grid, np.asarray(sol.pressure), out)


def figures(grid, p, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(FIGURES, exist_ok=True)
    xc, yc = np.asarray(grid.x_centres) / B, np.asarray(grid.y_centres) / B
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8))
    vmax = np.abs(p).max() / 1e3
    r = 0.99  # the pyramid meets the matrix on |X| + |Y| = 1 - delta_D/h_c0
    for ax, lim, title in zip(
        axes, (2.0, 0.05), ("X, Y in [-2, 2]", "zoom on the tip"), strict=False
    ):
        m = ax.pcolormesh(np.asarray(grid.x_faces) / B, np.asarray(grid.y_faces) / B, p / 1e3,
                          cmap="RdBu_r", vmin=-vmax, vmax=vmax, shading="flat")
        ax.plot([r, 0, -r, 0, r], [0, r, 0, -r, 0], "k-", lw=0.8, label="diamond border")
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_xlabel("X = x / b")
        ax.set_ylabel("Y = y / b")
        ax.set_title(f"Newtonian film, Tab. B-4 ({title})", fontsize=10)
    axes[0].legend(loc="lower right", fontsize=8)
    fig.colorbar(m, ax=axes, label="p (kPa); sliding along +x")
    fig.savefig(os.path.join(FIGURES, "reynolds_newtonian_map.png"), dpi=130)
    plt.close(fig)

    j = int(np.argmin(np.abs(yc)))
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for a, lim in zip(ax, (2.0, 0.05), strict=False):
        sel = np.abs(xc) <= lim
        a.plot(xc[sel], p[j, sel] / 1e3, "C0.-", ms=3, label="jaxwear, graded grid")
        a.axhline(THESIS_PEAK / 1e3, color="C3", ls="--", label="thesis peak 10.98 kPa")
        a.set_xlabel("X = x / b")
        a.set_ylabel("p (kPa), cell row nearest to y = 0")
        a.grid(alpha=0.3)
    ax[0].set_title("centre line y = 0")
    ax[1].set_title("zoom on the tip (tip scale delta/tan(beta) = 0.01 b)")
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(FIGURES, "reynolds_newtonian_profile.png"), dpi=130)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    g = out["graded"]
    ax.semilogx([r["h_min_um"] for r in g], [r["peak_Pa"] / 1e3 for r in g], "C0o-",
                label="jaxwear graded, domain 16b x 16b")
    u = out["uniform"]
    ax.semilogx([r["dx_um"] for r in u], [r["peak_Pa"] / 1e3 for r in u], "C1s-",
                label="jaxwear uniform, domain 8b x 8b")
    ax.semilogx([s for s, _ in THESIS_MESH], [v / 1e3 for _, v in THESIS_MESH], "C3^--",
                label="thesis Tab. B-5 (COMSOL)")
    ax.axhline(out["peak_extrapolated"] / 1e3, color="C0", ls=":",
               label="jaxwear extrapolated %.1f kPa" % (out["peak_extrapolated"] / 1e3))
    ax.axvline(1.875, color="k", lw=0.6, ls="--")
    ax.text(1.9, 5, "tip scale\n1.9 um", fontsize=8)
    ax.set_xlabel("smallest cell / element size (um)")
    ax.set_ylabel("peak pressure (kPa)")
    ax.invert_xaxis()
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title("Mesh study, Newtonian thesis case (Tab. B-4)")
    fig.tight_layout()
    fig.savefig(os.path.join(FIGURES, "mesh_study_newtonian.png"), dpi=130)
    plt.close(fig)


# ------------------------------------------------------------------------------------------
def timing(quick):
    L = 8 * B
    grids = [("uniform", n, Grid.uniform(-L, L, -L, L, n, n))
             for n in ((64, 128) if quick else (64, 128, 256, 512))]
    grids += [("graded", k, graded(L, k)) for k in ((0, 1) if quick else (0, 1, 2, 3))]
    # reference for the error: the finest graded grid of the mesh study sequence
    rows = []
    for kind, tag, grid in grids:
        sol, tc, tr = timed_solve(grid)
        gap = thesis_gap()
        sys_ = jax.jit(lambda g, gap=gap: classical_system(g, gap, ETA, U1, U2))(grid)
        A = diffusion_matrix_scipy(sys_.Kx, sys_.Ky).tocsc()
        b = np.asarray(sys_.rhs).ravel()
        t_sp = np.inf
        for _ in range(2):
            t0 = time.perf_counter()
            x = spla.spsolve(A, b)
            t_sp = min(t_sp, time.perf_counter() - t0)
        p = np.asarray(sol.pressure).ravel()
        rel = np.linalg.norm(p - x) / np.linalg.norm(x)
        r = summary(grid, sol) | dict(kind=kind, tag=tag, unknowns=grid.nx * grid.ny,
                                      compile_s=tc, run_s=tr, spsolve_s=t_sp,
                                      ratio=t_sp / tr, rel_diff_spsolve=rel)
        rows.append(r)
        print("timing", r, flush=True)
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--part", default="all", choices=["all", "mesh", "timing", "figures"])
    args = ap.parse_args()
    os.makedirs(RESULTS, exist_ok=True)
    state_file = os.path.join(RESULTS, "reynolds_classical_raw.json")
    state = {}
    if os.path.exists(state_file) and args.part != "all":
        with open(state_file) as f:
            state = json.load(f)
    if args.part in ("all", "mesh"):
        state["mesh"] = mesh_study(args.quick)
    if args.part in ("all", "timing"):
        state["timing"] = timing(args.quick)
    if args.part == "figures":
        make_figures(state["mesh"], state["mesh"]["graded"][-1]["k"])
    state["quick"] = args.quick
    with open(state_file, "w") as f:
        json.dump(state, f, indent=1)
    write_report(state)


def write_report(state):
    env = (f"jax {jax.__version__}, scipy {scipy.__version__}, numpy {np.__version__}, "
           f"Python {platform.python_version()}, {platform.machine()}; "
           "timings on a shared 2-core CPU with other jobs running (best of 3 after warm-up; "
           "compile time = first call minus best run)")
    lines = ["# Classical (Newtonian) Reynolds: mesh study and benchmark", "",
             f"Generated by `benchmarks/bench_reynolds_classical.py`"
             f"{' --quick' if state.get('quick') else ''}. {env}.", "",
             "Thesis case Tab. B-4: h_c0 = 80 um, delta_D/h_c0 = 0.01, L_D = 375 um "
             "(b = 187.5 um), u1 = 0, u2 = 2.67 m/s, eta = 0.02 Pa s; p = 0 on the boundary of "
             "the square [-L, L]^2. Linear solve: CG + multigrid V-cycle, "
             "||b - A p|| <= 1e-10 ||b||.", ""]
    fmt = {"peak_Pa": "{:.1f}", "load_pos_N": "{:.4e}", "h_min_um": "{:.3g}",
           "residual": "{:.1e}", "run_s": "{:.3f}", "compile_s": "{:.1f}",
           "spsolve_s": "{:.3f}", "ratio": "{:.2f}", "rel_diff_spsolve": "{:.1e}",
           "dx_um": "{:.2f}"}
    if "mesh" in state:
        m = state["mesh"]
        lines += ["## Mesh study on graded grids (domain L = 8b, 3 mm x 3 mm)", "",
                  "Level k: h_min = 2 um / 2^k, growth = 1 + 0.3 / 2^k, h_max = L / 8 / 2^k "
                  "(the same grid map refined).", "",
                  md_table(m["graded"], ["k", "nx", "ny", "h_min_um", "peak_Pa", "load_pos_N",
                                         "iterations", "run_s", "compile_s"], fmt), "",
                  f"Observed order of the peak (last three levels): {m['peak_order']:.2f}; "
                  f"Richardson-extrapolated peak: **{m['peak_extrapolated']:.0f} Pa** "
                  f"(thesis: 10977 Pa, Tab. B-5).", "",
                  "## Influence of the domain size (h_min = 0.25 um, growth 1.0375)", "",
                  md_table(m["domain"], ["L_over_b", "nx", "peak_Pa", "load_pos_N",
                                         "iterations"], fmt), "",
                  "## Uniform grids of the thesis's element sizes (domain L = 4b)", "",
                  md_table(m["uniform"], ["size_um", "dx_um", "nx", "peak_Pa", "load_pos_N",
                                          "iterations"], fmt), "",
                  "Thesis Tab. B-5 (COMSOL, min element size -> p_max): " + ", ".join(
                      f"{s} um -> {v} Pa" for s, v in THESIS_MESH) + ".", "",
                  "## Peak pressure against delta_D / h_c0 (Fig. B-18 trend; graded grid "
                  "h_min = 0.05 um, growth 1.04, L = 8b)", "",
                  md_table(m["delta"], ["delta_ratio", "nx", "peak_Pa", "load_pos_N",
                                        "iterations"], fmt), ""]
        if "gradients" in m:
            gr = m["gradients"]
            lines += [f"## Gradients (graded level k = 2, {gr['nx']}^2), implicit vs central "
                      "differences (relative step 1e-6)", "",
                      f"Jacobian (2 outputs x 3 parameters, reverse mode): "
                      f"{gr['jacobian_s']:.3f} s after a compile of "
                      f"{gr['jacobian_compile_s']:.1f} s.", "",
                      md_table(gr["rows"], ["output", "parameter", "implicit", "central_fd",
                                            "rel_diff"],
                               {"implicit": "{:.6e}", "central_fd": "{:.6e}",
                                "rel_diff": "{:.1e}"}), ""]
    if "timing" in state:
        lines += ["## Run time, accuracy and scipy spsolve on the same matrix (L = 8b)", "",
                  "`spsolve` (SuperLU, scipy default) solves the identical matrix assembled "
                  "with scipy.sparse from the same face conductances; `rel_diff_spsolve` = "
                  "||p_mg - p_spsolve|| / ||p_spsolve||; ratio = spsolve time / jaxwear time "
                  "(after compilation). Peak error: against the Richardson-extrapolated peak "
                  "of the mesh study.", ""]
        rows = state["timing"]
        ext = state.get("mesh", {}).get("peak_extrapolated")
        for r in rows:
            r["peak_err"] = abs(r["peak_Pa"] / ext - 1) if ext else float("nan")
        fmt["peak_err"] = "{:.1e}"
        lines += [md_table(rows, ["kind", "nx", "ny", "unknowns", "iterations", "compile_s",
                                  "run_s", "spsolve_s", "ratio", "rel_diff_spsolve",
                                  "peak_Pa", "peak_err"], fmt), ""]
    with open(os.path.join(RESULTS, "reynolds_classical.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())

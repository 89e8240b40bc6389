"""Mass-conserving (JFO) cavitation: accuracy against a closed form, the thesis case, figures.

Run: ``.venv/bin/python benchmarks/bench_reynolds_cavitation.py [--quick]``. Writes
``benchmarks/results/reynolds_cavitation.md`` and ``docs/figures/cavitation_*.png``.

1. Accuracy and run time against grid size: a quasi-1D converging-diverging film
   (h = h0 (1 + 0.5 cos(2 pi x / lx))) against its exact JFO solution (Swift-Stieber rupture,
   no re-formation; scipy quadrature), observed orders of pressure and void fraction.
2. The thesis case (Tab. B-4 geometry, u1 = 0, u2 = 2.67 m/s) on the graded sequence of the
   classical mesh study, Newtonian 0.02 Pa s and the SF 32 % slurry: peak pressure, p+ load and
   cavity area with the thesis's NoCavitation and with JFOCavitation, iterations, compile and
   run time (JFO includes its flooded start).
3. The domain's influence on the JFO peak and load (Newtonian).
Timings on a shared 2-core CPU (other jobs running): read ratios, not absolute values.
"""

import argparse
import sys
import time
from pathlib import Path

import jax
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import Normalize, SymLogNorm  # noqa: E402

import jaxwear  # noqa: E402,F401
from jaxwear._macro.cavitation import JFOCavitation, NoCavitation  # noqa: E402
from jaxwear._macro.geometry import thesis_gap  # noqa: E402
from jaxwear._macro.grid import Grid  # noqa: E402
from jaxwear._macro.reynolds.problem import ReynoldsProblem, solve_reynolds  # noqa: E402
from jaxwear._rheology import Newtonian, Papanastasiou  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from _jfo_reference import CosineGap, swift_stieber  # noqa: E402

B = 375e-6 / 2  # b = L_D / 2, m
SF32 = (61.01, 5.26, 0.48, 2.0)


def timed(problem, cavitation):
    t0 = time.perf_counter()
    sol = solve_reynolds(problem, cavitation=cavitation, throw=False)
    jax.block_until_ready(sol.pressure)
    t1 = time.perf_counter()
    sol = solve_reynolds(problem, cavitation=cavitation, throw=False)
    jax.block_until_ready(sol.pressure)
    t2 = time.perf_counter()
    return sol, t1 - t0, t2 - t1


def study_1d(sizes, lines):
    h0, eps, lx, eta, u = 10e-6, 0.5, 1e-3, 0.02, 2.0
    xc, p_ref, s_ref = swift_stieber(eps, eta, u, h0, lx)
    xs = np.linspace(0, lx, 2001)
    pr_fine = np.array([p_ref(x) for x in xs])
    peak = pr_fine.max()
    lines += [
        "## 1. Quasi-1D film against the exact JFO solution",
        "",
        f"h = h0 (1 + 0.5 cos(2 pi x / lx)), h0 = 10 um, lx = 1 mm, eta = 0.02 Pa s, u2 = 2 m/s; "
        f"y in [-4 lx, 4 lx] with 32 cells (side leakage at the centre line ~exp(-4 pi)). "
        f"Exact: rupture at x_c = {xc / lx:.6f} lx, peak {peak:.6g} Pa. Errors on the centre "
        "line: max |p - p_ref| / peak; max and mean |s - s_ref|.",
        "",
        "| nx | Newton | GMRES | p error | order | s error (max) | s error (mean) | order (mean) "
        "| rupture cell x / lx | compile+run (s) | run (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    prev = None
    last = None
    for nx in sizes:
        grid = Grid(np.linspace(0, lx, nx + 1), np.linspace(-4 * lx, 4 * lx, 33))
        problem = ReynoldsProblem(grid, CosineGap(h0, eps, lx), Newtonian(eta), 0.0, u)
        sol, t_first, t_run = timed(problem, JFOCavitation())
        j = grid.ny // 2
        x = np.asarray(grid.x_centres)
        p = np.asarray(sol.pressure[j])
        s = np.asarray(sol.void_fraction[j])
        pe = np.abs(p - np.array([p_ref(xi) for xi in x])).max() / peak
        se = np.abs(s - s_ref(x))
        o_p = o_s = ""
        if prev is not None:
            o_p = f"{np.log(prev[0] / pe) / np.log(nx / prev[2]):.2f}"
            o_s = f"{np.log(prev[1] / se.mean()) / np.log(nx / prev[2]):.2f}"
        prev = (pe, se.mean(), nx)
        lines.append(
            f"| {nx} | {int(sol.newton_steps)} | {int(sol.linear_steps)} | {pe:.2e} | {o_p} "
            f"| {se.max():.2e} | {se.mean():.2e} | {o_s} | {x[np.argmax(s > 1e-9)] / lx:.4f} | "
            f"{t_first:.1f} | {t_run:.2f} |"
        )
        print(lines[-1], flush=True)
        last = (x, p, s)
    x, p, s = last
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    ax[0].plot(xs / lx, pr_fine / 1e3, "k-", lw=1, label="exact (Swift-Stieber)")
    ax[0].plot(x / lx, p / 1e3, ".", ms=3, label=f"jaxwear JFO, {len(x)} cells")
    ax[0].set(xlabel="x / lx", ylabel="p (kPa)", title="pressure, centre line")
    ax[1].plot(xs / lx, s_ref(xs), "k-", lw=1, label="exact 1 - h*/h")
    ax[1].plot(x / lx, s, ".", ms=3, label="jaxwear JFO")
    ax[1].set(xlabel="x / lx", ylabel="void fraction 1 - theta", title="void fraction")
    for a in ax:
        a.axvline(xc / lx, color="0.6", ls=":", lw=1)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(ROOT / "docs/figures/cavitation_1d.png", dpi=130)
    plt.close(fig)


def thesis_grid(k, L=8 * B):
    return Grid.graded(
        -L, L, -L, L, h_min=2e-6 / 2**k, growth=1 + 0.3 / 2**k, h_max=L / 8 / 2**k, multiple=8
    )


def study_thesis(levels, slurry_levels, lines):
    lines += [
        "",
        "## 2. Thesis case: NoCavitation against JFOCavitation",
        "",
        "Domain [-8b, 8b]^2 (3 mm x 3 mm), graded grids h_min = 2 um / 2^k, growth "
        "1 + 0.3/2^k, h_max = L/8/2^k (the classical mesh study's sequence). Load = "
        "integral of p+ (both strategies). JFO times include its start (a classical solve).",
        "",
        "| k | cells | fluid | strategy | peak p (Pa) | load (N) | cavity area (mm^2) | "
        "max void | Newton | GMRES/CG | converged | compile+run (s) | run (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    fields = {}
    for name, rh, ks in [
        ("Newtonian 0.02 Pa s", Newtonian(0.02), levels),
        ("SF 32 %", Papanastasiou(*SF32), slurry_levels),
    ]:
        for k in ks:
            grid = thesis_grid(k)
            problem = ReynoldsProblem(grid, thesis_gap(), rh, 0.0, 2.67)
            for cav in (NoCavitation(), JFOCavitation()):
                sol, t_first, t_run = timed(problem, cav)
                lines.append(
                    f"| {k} | {grid.nx}x{grid.ny} | {name} | {type(cav).__name__} | "
                    f"{float(sol.peak_pressure):.6g} | {float(sol.load):.4e} | "
                    f"{float(sol.cavity_area) * 1e6:.4f} | {float(sol.void_fraction.max()):.3f} | "
                    f"{int(sol.newton_steps)} | {int(sol.linear_steps)} | {bool(sol.converged)} | "
                    f"{t_first:.1f} | {t_run:.2f} |"
                )
                print(lines[-1], flush=True)
                fields[(name, type(cav).__name__)] = (grid, sol)
    return fields


def study_domain(lines, k=1):
    lines += [
        "",
        "## 3. Domain influence (Newtonian, JFO)",
        "",
        f"Grids as level k = {k} with h_max = L/8/2^k scaled with L.",
        "",
        "| L / b | cells | peak p (Pa) | load (N) | cavity area (mm^2) | NoCavitation load (N) |",
        "|---|---|---|---|---|---|",
    ]
    for m in (4, 8, 16):
        grid = thesis_grid(k, L=m * B)
        problem = ReynoldsProblem(grid, thesis_gap(), Newtonian(0.02), 0.0, 2.67)
        jfo = solve_reynolds(problem, cavitation=JFOCavitation(), throw=False)
        nc = solve_reynolds(problem, throw=False)
        lines.append(
            f"| {m} | {grid.nx}x{grid.ny} | {float(jfo.peak_pressure):.6g} | "
            f"{float(jfo.load):.4e} | {float(jfo.cavity_area) * 1e6:.4f} | "
            f"{float(nc.load):.4e} |"
        )
        print(lines[-1], flush=True)


def figure_thesis(fields):
    names = ["Newtonian 0.02 Pa s", "SF 32 %"]
    fig, ax = plt.subplots(2, 4, figsize=(17, 7.5))
    for row, name in enumerate(names):
        grid, nc = fields[(name, "NoCavitation")]
        _, jfo = fields[(name, "JFOCavitation")]
        X, Y = (np.asarray(a) / B for a in grid.meshgrid())
        lim = float(max(np.abs(nc.pressure).max(), jfo.pressure.max())) / 1e3
        press = SymLogNorm(linthresh=lim / 100, vmin=-lim, vmax=lim)
        for col, (f, title, cmap, norm) in enumerate(
            [
                (nc.pressure / 1e3, "NoCavitation: p (kPa)", "RdBu_r", press),
                (jfo.pressure / 1e3, "JFO: p (kPa)", "RdBu_r", press),
                (jfo.void_fraction, "JFO: void fraction 1 - theta", "viridis", Normalize(0.0, 1.0)),
            ]
        ):
            a = ax[row, col]
            m = a.pcolormesh(X, Y, np.asarray(f), shading="auto", cmap=cmap, norm=norm)
            ticks = [-lim, -lim / 10, 0, lim / 10, lim] if col < 2 else None
            cb = fig.colorbar(m, ax=a, shrink=0.8, ticks=ticks)
            if col < 2:
                cb.ax.set_yticklabels([f"{t:.3g}" for t in ticks])
            a.set(
                xlim=(-1, 2),
                ylim=(-1, 1),
                title=title,
                xlabel="x / b",
                ylabel=f"{name}\ny / b" if col == 0 else "y / b",
            )
            a.set_aspect("equal")
        j = grid.ny // 2
        a = ax[row, 3]
        xc = np.asarray(grid.x_centres) / B
        a.plot(xc, np.asarray(nc.pressure[j]) / 1e3, label="NoCavitation p")
        a.plot(xc, np.asarray(nc.wear_pressure[j]) / 1e3, ":", label="NoCavitation p+")
        a.plot(xc, np.asarray(jfo.pressure[j]) / 1e3, label="JFO p")
        a2 = a.twinx()
        a2.plot(xc, np.asarray(jfo.void_fraction[j]), "k--", lw=0.8, label="JFO void")
        a2.set_ylabel("void fraction")
        a2.set_ylim(0, 1)
        a.set(xlim=(-1, 2), xlabel="x / b (y = 0)", ylabel="p (kPa)", title="centre line")
        a.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(ROOT / "docs/figures/cavitation_thesis.png", dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    lines = [
        "# Mass-conserving (JFO) cavitation benchmark",
        "",
        f"Mode: {'--quick' if args.quick else 'full'}. Shared 2-core CPU with other jobs "
        "running: read ratios, not absolute times. Compile time is the first call minus the "
        "second.",
        "",
    ]
    study_1d([32, 64, 128] if args.quick else [32, 64, 128, 256, 512], lines)
    fields = study_thesis([0] if args.quick else [0, 1, 2], [0] if args.quick else [0, 1], lines)
    figure_thesis(fields)
    if not args.quick:
        study_domain(lines)
    out = ROOT / "benchmarks/results/reynolds_cavitation.md"
    out.write_text("\n".join(lines) + "\n")
    print("wrote", out)


if __name__ == "__main__":
    main()

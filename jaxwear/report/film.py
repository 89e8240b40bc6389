"""Section 4: the core-drill film around one protruding diamond (Tab. B-4 to B-7)."""

from __future__ import annotations

import math
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxwear as jw  # noqa: E402

from ._document import _Report

_B = 187.5e-6  # b = L_D / 2 of Tab. B-4, m
_THESIS_PEAK = 10977.0  # Pa, Tab. B-5 mesh 4 (the thesis's retained mesh gives 10981 Pa)
# the slurry films' points across the film: 4 Gauss-Legendre points per film part instead of 6
# moves the SF 32 % peak by 1.4e-5 (48^2) and 1.9e-5 (80^2) relative and the load by < 3e-5
# (benchmarks/results/reynolds_generalised.md, design (d)) and makes the solve 4x faster
FILM_QUADRATURE = jw.FilmQuadrature(n_points=4)


def _solve(rep, key, problem, cavitation=None):
    """One film solve of the report, done once: sections 4 and 5 share the same grids."""
    cache = rep.__dict__.setdefault("film_solves", {})
    if key not in cache:
        kw = {} if cavitation is None else {"cavitation": cavitation}
        t0 = time.perf_counter()
        sol = jw.solve_reynolds(problem, quadrature=FILM_QUADRATURE, **kw)
        sol.pressure.block_until_ready()
        cache[key] = (sol, time.perf_counter() - t0)
    return cache[key]


def _film_grid(h_min: float, growth: float, half: float = 8 * _B, h_max: float | None = None):
    h_max = half / 16 if h_max is None else h_max
    return jw.Grid.graded(-half, half, -half, half, h_min=h_min, growth=growth, h_max=h_max)


def _centre_line(grid, p):
    j = int(np.argmin(np.abs(np.asarray(grid.y_centres))))
    return np.asarray(grid.x_centres), np.asarray(p)[j]


def _section_film(rep: _Report) -> None:
    quick = getattr(rep, "quick", False)
    gap = jw.thesis_gap()
    rep.md(
        "## 4. The core-drill film around one protruding diamond (B.2, Tab. B-4 to B-7)",
        "",
        "Square-pyramid diamond, h_c0 = 80 um, delta_D/h_c0 = 0.01, L_D = 375 um, u1 = 0, "
        "u2 = 2.67 m/s; p = 0 on the boundary of a 3 mm x 3 mm square (16 b), finite volumes on "
        "a tensor grid graded towards the diamond tip (the tip length scale delta_D / tan beta_D "
        "is 1.9 um). No cavitation condition (the thesis's choice); loads integrate p+.",
        "",
    )
    # Newtonian: a short mesh study on nested graded grids
    # one smooth grid map refined: h_min, growth - 1 and h_max all halve from level to level
    levels = range(3) if quick else range(4)
    rows, newt = [], []
    for k in levels:
        h_min = 2e-6 / 2**k
        grid = _film_grid(h_min, 1.0 + 0.3 / 2**k, h_max=8 * _B / 8 / 2**k)
        sol, dt = _solve(rep, ("Newtonian 0.02 Pa s", "NoCavitation", k),
                         jw.ReynoldsProblem(grid, gap, jw.Newtonian(0.02), 0.0, 2.67))
        peak = float(sol.peak_pressure)
        newt.append((grid, sol, peak))
        rows.append([f"{grid.nx} x {grid.ny}", f"{h_min * 1e6:.2f}", f"{peak / 1e3:.2f}",
                     f"{float(sol.load) * 1e3:.4f}", str(int(sol.linear_steps)), f"{dt:.2f}"])
    p1, p2, p3 = (x[2] for x in newt[-3:])
    monotone = (p2 - p1) * (p3 - p2) > 0 and abs(p3 - p2) < abs(p2 - p1)
    order = math.log(abs(p2 - p1) / abs(p3 - p2)) / math.log(2.0) if monotone else float("nan")
    p_rich = p3 + (p3 - p2) / (2.0**order - 1.0) if monotone else p3
    rep.md("**Newtonian fluid of Tab. B-4 (eta = 0.02 Pa s)**, nested graded grids:", "")
    rep.table(["grid", "h_min (um)", "peak (kPa)", "load of p+ (mN)", "CG iterations",
               "wall (s, incl. compile)"], rows)
    conv = (f"Observed order of the peak {order:.2f}, Richardson-extrapolated peak "
            f"**{p_rich / 1e3:.1f} kPa**" if monotone else
            f"The last levels do not converge monotonically (the peak is a cell value and the "
            f"cell centres move relative to the tip), so no extrapolation: the last three levels "
            f"agree within {100 * (max(p1, p2, p3) - min(p1, p2, p3)) / p3:.1f} %, finest peak "
            f"**{p3 / 1e3:.1f} kPa**")
    rep.md(
        f"{conv} against the thesis's {_THESIS_PEAK / 1e3:.2f} kPa (Tab. B-5). "
        "The thesis's finest elements (6–36 um) are 3–20 times the tip length scale: on uniform "
        "grids of those sizes the same discretisation reports 10–39 kPa (see "
        "docs/reynolds_classical.md), so Tab. B-5's plateau is an unresolved one. The Newtonian "
        "peak scales like eta u2 / (delta_D tan beta_D).",
        "",
    )
    # Slurries (generalised Reynolds, HBP), on the nested grid k = 1 (k = 0 with --quick)
    k_s = 0 if quick else 1
    h_min, growth = 2e-6 / 2**k_s, 1.0 + 0.3 / 2**k_s
    grid = _film_grid(h_min, growth, h_max=8 * _B / 8 / 2**k_s)
    slurries = {sf: jw.Papanastasiou(v["hb"]["tau_y"], v["hb"]["C"], v["hb"]["n"], 2.0)
                for sf, v in jw.TAB_B2.items()}
    eta_n = float(jw.newtonian_equivalent_viscosity(slurries[32], 0.0, 2.67, 80e-6))
    cases = [("Newtonian 0.02 Pa s", jw.Newtonian(0.02)),
             (f"Newtonian-equivalent {eta_n:.4f} Pa s", jw.Newtonian(eta_n))]
    cases += [(f"HBP SF {sf} %", slurries[sf]) for sf in (32, 30, 27)]
    rows, lines, sols = [], [], {}
    for name, rh in cases:
        sol, dt = _solve(rep, (name, "NoCavitation", k_s),
                         jw.ReynoldsProblem(grid, gap, rh, 0.0, 2.67))
        sols[name] = sol
        rows.append([name, f"{float(sol.peak_pressure) / 1e3:.2f}", f"{float(sol.load) * 1e3:.4f}",
                     str(int(sol.newton_steps)), str(int(sol.linear_steps)), f"{dt:.1f}"])
        lines.append((name, *_centre_line(grid, sol.wear_pressure)))
    rep.md(f"**Slurries (generalised Reynolds, Papanastasiou m = 2 s)** on the {grid.nx} x "
           f"{grid.ny} graded grid (h_min = {h_min * 1e6:.1f} um):", "")
    rep.table(["fluid", "peak (kPa)", "load of p+ (mN)", "Newton steps", "linear steps",
               "wall (s, incl. compile)"], rows)
    # the SF 32 % slurry on the nested grids of the Newtonian study, k = 0, 1, 2, with
    # --converged only: each level is a new grid shape and so a new compiled generalised
    # program (~30 s on 2 quiet cores), and the peak's grid error is known (48^2 -> 80^2:
    # +0.10 %, benchmarks/results/reynolds_generalised.md); by default the table's solve
    converged = getattr(rep, "converged", False)
    hbp_rows, hbp_mesh = [], []
    for k in range(3) if converged else (k_s,):
        g_k = _film_grid(2e-6 / 2**k, 1.0 + 0.3 / 2**k, h_max=8 * _B / 8 / 2**k)
        s_k, dt = _solve(rep, ("HBP SF 32 %", "NoCavitation", k),
                         jw.ReynoldsProblem(g_k, gap, slurries[32], 0.0, 2.67))
        hbp_mesh.append((g_k.nx, float(s_k.peak_pressure), float(s_k.load)))
        hbp_rows.append([f"{g_k.nx} x {g_k.ny}", f"{2e-6 / 2**k * 1e6:.2f}",
                         f"{float(s_k.peak_pressure) / 1e3:.2f}", f"{float(s_k.load) * 1e3:.4f}",
                         str(int(s_k.newton_steps)), f"{dt:.1f}"])
    hp = [x[1] for x in hbp_mesh]
    if converged:
        rep.md("**SF 32 % slurry on the nested grids** of the Newtonian study (4 Gauss points "
               "per film part, design (d) of benchmarks/results/reynolds_generalised.md: 2e-5 "
               "from 6; a solve shared with the table above shows its time there):", "")
        rep.table(["grid", "h_min (um)", "peak (kPa)", "load of p+ (mN)", "Newton steps",
                   "wall (s, incl. compile)"], hbp_rows)
        spread = 100 * (max(hp) - min(hp)) / hp[-1]
        grid_note = (f"The slurry's peak varies by {spread:.2f} % over these grids and ends at "
                     f"{hp[-1] / 1e3:.2f} kPa")
    else:
        grid_note = (f"The SF 32 % slurry's peak, {hp[-1] / 1e3:.2f} kPa on {hbp_mesh[-1][0]}^2, "
                     "is within 0.1 % of its grid limit: on the nested grids of the Newtonian "
                     "study it moves from 11352.0 Pa (48^2) to 11363.6 Pa (80^2), +0.10 % "
                     "(benchmarks/results/reynolds_generalised.md; `--converged` reruns 48^2, "
                     "80^2 and 160^2 here)")
    rep.md(
        f"{grid_note}, {100 * (hp[-1] / _THESIS_PEAK - 1):+.1f} % from the thesis's "
        f"{_THESIS_PEAK / 1e3:.2f} kPa. Shear thinning removes the Newtonian film's steep growth "
        "at the tip, so the slurry's peak is already resolved by grids the Newtonian peak is "
        "not. The Newtonian fluid that Tab. B-4 lists for the mesh study cannot give 10.98 kPa on "
        "a resolving grid; the SF 32 % slurry does. One reading consistent with both is that "
        "Tab. B-5 was computed with the slurry; the thesis does not say.",
        "",
    )
    pk = {k: float(v.peak_pressure) for k, v in sols.items()}
    trend = pk["HBP SF 32 %"] > pk["HBP SF 30 %"] > pk["HBP SF 27 %"]
    rep.md(
        f"On this grid the SF 32 % slurry peaks at {pk['HBP SF 32 %'] / 1e3:.2f} kPa, "
        f"{pk['Newtonian 0.02 Pa s'] / pk['HBP SF 32 %']:.1f} times below the Newtonian fluid of "
        "Tab. B-4: at the tip the shear rate approaches u2/delta_D ~ 3e6 1/s, where the "
        "shear-thinning slurry is much less viscous than its Newtonian equivalent at "
        "gdot* = 6.7e4 1/s. Fig. B-15's trend (higher solid fraction, higher peak pressure) "
        + ("holds" if trend else "does NOT hold") + " here: "
        + ", ".join(f"SF {sf} %: {pk[f'HBP SF {sf} %'] / 1e3:.2f} kPa" for sf in (32, 30, 27))
        + ". "
        + _viscosity_crossing_note(slurries),
        "",
    )
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.4), layout="constrained")
    um = 1e6
    for ax, (title, sol) in zip(axes[:2], [("Newtonian 0.02 Pa s", newt[-1][1]),
                                           ("HBP SF 32 %", sols["HBP SF 32 %"])], strict=False):
        g_ = sol.problem.grid
        X, Y = (np.asarray(a) * um for a in g_.meshgrid())
        pc = ax.pcolormesh(X, Y, np.asarray(sol.pressure) / 1e3, cmap="RdBu_r", shading="auto",
                           vmin=-float(_abs_max(sol.pressure)) / 1e3,
                           vmax=float(_abs_max(sol.pressure)) / 1e3)
        fig.colorbar(pc, ax=ax, label="p (kPa)")
        ax.set_xlim(-0.6 * _B * um, 0.6 * _B * um)
        ax.set_ylim(-0.6 * _B * um, 0.6 * _B * um)
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("x (um), sliding +x")
        ax.set_ylabel("y (um)")
    ax = axes[2]
    for name, x, p in lines:
        ax.plot(x * um, p / 1e3, label=name)
    ax.axhline(_THESIS_PEAK / 1e3, color="k", ls=":", lw=0.8, label="thesis peak 10.98 kPa")
    ax.set_xlim(-1.5 * _B * um, 0.5 * _B * um)
    ax.set_xlabel("x (um) at y = 0")
    ax.set_ylabel("p+ (kPa)")
    ax.legend(fontsize=7)
    rep.figure(fig, "film_pressure.png", "Pressure around the diamond (maps; centre line y = 0, "
               "p >= 0 as in Fig. B-15/B-16)")
    rep.results["film"] = {
        "newtonian_mesh": [{"nx": g_.nx, "peak_Pa": pk, "load_N": float(s_.load)}
                           for g_, s_, pk in newt],
        "newtonian_order": order, "newtonian_peak_extrapolated_Pa": p_rich,
        "slurries": {k: {"peak_Pa": float(v.peak_pressure), "load_N": float(v.load),
                         "newton_steps": int(v.newton_steps)} for k, v in sols.items()},
        "hbp_sf32_mesh": [{"nx": n, "peak_Pa": pk_, "load_N": ld} for n, pk_, ld in hbp_mesh],
        "thesis_peak_Pa": _THESIS_PEAK,
    }


def _viscosity_crossing_note(slurries) -> str:
    """Where the apparent viscosities of the SF 30 % and 27 % slurries cross (1/s)."""
    g = np.logspace(2, 8, 2001)
    e30 = np.asarray(slurries[30].viscosity(g))
    e27 = np.asarray(slurries[27].viscosity(g))
    above = np.nonzero(e27 > e30)[0]
    if above.size == 0:
        return "The SF 27 % slurry is less viscous than the SF 30 % one up to 1e8 1/s."
    return (f"The Tab. B-2 laws of SF 30 % (n = 0.53) and SF 27 % (n = 0.58) cross at "
            f"{g[above[0]]:.2g} 1/s: above it the thinner-by-composition slurry is the more "
            "viscous one, and the tip shear rates lie above it. The trend is a property of the "
            "fitted laws extrapolated beyond the rheometer's 2000 1/s, not of the solver.")


def _abs_max(a) -> float:
    return float(np.max(np.abs(np.asarray(a))))

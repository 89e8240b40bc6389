"""The main job: the thesis's calibration and core-drill inputs end to end, as a report with figures.

``python -m jaxwear.report [--out DIR] [--quick]`` writes ``DIR/report.md`` (default
``report/``), its figures under ``DIR/figures/`` and every number of the report in
``DIR/results.json``. Sections:

1. slurry rheology: the three reconstructed flow curves of Tab. B-2 fitted by Herschel–Bulkley,
   power law and Bingham (R², AIC, standard errors) next to the thesis's parameters;
2. scratch test: the B.7 hardening law fitted to the reconstructed Fig. B-9 series, and the
   3D -> 2D Hertz equivalence of the numerical scratch (C.19–C.23, corrected);
3. real flow curves: digitised emulsion measurements (Dinkgreve et al. 2015) fitted by jaxwear
   and by ``scipy.optimize.curve_fit`` on the same residual;
4. the core-drill film: pressure around the protruding diamond of Tab. B-4 for the Newtonian fluid
   and the SF 32 % slurry, with the thesis's 10.98 kPa for comparison;
5. cavitation: the thesis's p+ against the mass-conserving JFO condition on the same case;
6. the mesoscale matrix: a Voronoi microstructure and the cohesive-zone law.

Units inside are SI; the report converts only for display (um, kPa, GPa).
A folder that exists and was not written by this job is never written into.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxwear as jw  # noqa: E402

MARKER = ".jaxwear-report"

__all__ = ["main", "build_report"]


class _Report:
    """Collects markdown, figures and numbers; writes them into ``out``."""

    def __init__(self, out: Path):
        self.out = out
        self.figures = out / "figures"
        self.lines: list[str] = []
        self.results: dict[str, Any] = {}

    def md(self, *lines: str) -> None:
        self.lines.extend(lines)

    def table(self, header: list[str], rows: list[list[str]]) -> None:
        self.lines.append("| " + " | ".join(header) + " |")
        self.lines.append("|" + "---|" * len(header))
        for r in rows:
            self.lines.append("| " + " | ".join(r) + " |")
        self.lines.append("")

    def figure(self, fig, name: str, caption: str) -> None:
        self.figures.mkdir(parents=True, exist_ok=True)
        fig.savefig(self.figures / name, dpi=130, bbox_inches="tight")
        plt.close(fig)
        self.lines.append(f"![{caption}](figures/{name})")
        self.lines.append(f"*{caption}*")
        self.lines.append("")

    def write(self) -> None:
        (self.out / "report.md").write_text("\n".join(self.lines) + "\n")
        (self.out / "results.json").write_text(json.dumps(self.results, indent=2, default=float))


def _prepare_out(out: Path) -> None:
    if out.exists():
        if not out.is_dir():
            raise FileExistsError(f"--out {out} exists and is not a folder; choose another path")
        if any(out.iterdir()) and not (out / MARKER).exists():
            raise FileExistsError(
                f"--out {out} exists, is not empty and was not written by jaxwear.report; "
                "refusing to write into it (choose a new or empty folder)"
            )
    out.mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("written by python -m jaxwear.report; safe to overwrite\n")


def _g(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}"


# ---------------------------------------------------------------------------------------------
# 1. rheology
# ---------------------------------------------------------------------------------------------


def _section_rheology(rep: _Report) -> None:
    rep.md(
        "## 1. Slurry rheology (B.1.1, Tab. B-2)",
        "",
        "The thesis prints fitted laws, not rheometer data, so jaxwear ships flow curves "
        "*reconstructed* from Tab. B-2's Herschel–Bulkley fits (25 log-spaced shear rates over "
        "0.1–2000 1/s, two repeats, 2 % multiplicative noise, seed 0; see `jaxwear/data/README.md`). "
        "Each is fitted here by the three models of the thesis with optax L-BFGS on linear "
        "residuals, parameters log-parametrised to stay positive.",
        "",
    )
    rows = []
    res: dict[str, Any] = {}
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=False)
    for ax, sf in zip(axes, (32, 30, 27)):
        data = jw.load_flow_curve(sf)
        g, t = data["shear_rate"], data["shear_stress"]
        fits = jw.compare_flow_curve_models(g, t, models=("hb", "power", "bingham"))
        res[f"sf{sf}"] = {m: {"params": f.params, "stderr": f.stderr, "r2": f.r2, "aic": f.aic}
                          for m, f in fits.items()}
        ax.loglog(g, t, "k.", ms=4, label="reconstructed data")
        gg = np.logspace(-1, math.log10(2000), 200)
        for m, style in (("hb", "C0-"), ("power", "C1--"), ("bingham", "C2:")):
            f = fits[m]
            ax.loglog(gg, f.predict(gg), style, label=f"{m} (R²={f.r2:.4f})")
            thesis = jw.TAB_B2[sf][m]
            pars = ", ".join(f"{k}={_g(v)}" for k, v in f.params.items())
            tpars = ", ".join(f"{k}={_g(v)}" for k, v in thesis.items() if k != "r2")
            rows.append([f"{sf} %", m, pars, tpars, f"{f.r2:.4f}", f"{thesis['r2']:.4f}",
                         _g(f.aic, 5)])
        ax.set_title(f"SF {sf} %")
        ax.set_xlabel("shear rate (1/s)")
        ax.set_ylabel("shear stress (Pa)")
        ax.legend(fontsize=7)
    rep.table(["slurry", "model", "jaxwear fit (SI)", "Tab. B-2", "R²", "R² thesis", "AIC"], rows)
    rep.md(
        "The Herschel–Bulkley rows are the check: the data were generated from Tab. B-2's HB laws, "
        "so the fit must return them within the noise. The power-law and Bingham rows are not "
        "expected to match the thesis's: those were fitted to the real measurements, these to "
        "HB-generated data; their ranking (HB best by R² and AIC) is what carries over.",
        "",
    )
    rep.figure(fig, "flow_curves.png", "Reconstructed flow curves and the three fitted models")
    sf32 = res["sf32"]["hb"]["params"]
    hbp = jw.Papanastasiou(tau_y=sf32["tau_y"], C=sf32["C"], n=sf32["n"], m=2.0)
    eta_n = float(jw.newtonian_equivalent_viscosity(hbp, 0.0, 2.67, 80e-6))
    tab = jw.TAB_B2[32]["hb"]
    hbp_thesis = jw.Papanastasiou(tau_y=tab["tau_y"], C=tab["C"], n=tab["n"], m=2.0)
    eta_t = float(jw.newtonian_equivalent_viscosity(hbp_thesis, 0.0, 2.67, 80e-6))
    rep.md(
        "Newtonian-equivalent viscosity at the core-drill film (B.30: eta_N = C gdot*^(n-1), "
        "gdot* = (u2 - u1)/(h/2), h = 80 um, u2 = 2.67 m/s): "
        f"{eta_t:.4g} Pa s with Tab. B-2's parameters (thesis: 0.0163 Pa s), {eta_n:.4g} Pa s with "
        "the parameters fitted here (the difference is the fit's n, extrapolated to "
        "gdot* = 6.7e4 1/s, far beyond the rheometer's 2000 1/s).",
        "",
    )
    res["eta_N_sf32_thesis_params"] = eta_t
    res["eta_N_sf32"] = eta_n
    rep.results["rheology"] = res


# ---------------------------------------------------------------------------------------------
# 2. scratch
# ---------------------------------------------------------------------------------------------


def _section_scratch(rep: _Report) -> None:
    data = jw.load_scratch_series()
    fit = jw.fit_scratch_hardness(data["pass"], data["scratch_hardness"])
    ref = jw.FIG_B9
    rep.md(
        "## 2. Scratch test (B.1.2, Fig. B-9) and the 2D numerical scratch load (C.19–C.23)",
        "",
        "Scratch hardness H_s = F_s / (pi a_s^2 / 2) with a_s = sqrt(2 R_s h_r - h_r^2), "
        "F_s = 10 N, R_s = 100 um, from a residual-depth series reconstructed from the thesis's "
        "law (0.1 % noise on h_r, seed 0). Fit of H_s = H* + dH exp(-kappa n), pass 1 ignored:",
        "",
    )
    rep.table(
        ["parameter", "jaxwear", "std. error", "Fig. B-9"],
        [
            ["H* (GPa)", f"{fit.params['H_star'] / 1e9:.4f}", f"{fit.stderr['H_star'] / 1e9:.3g}",
             f"{ref['H_star'] / 1e9:.3f}"],
            ["dH (GPa)", f"{fit.params['delta_H'] / 1e9:.4f}", f"{fit.stderr['delta_H'] / 1e9:.3g}",
             f"{ref['delta_H'] / 1e9:.3f}"],
            ["kappa (-)", f"{fit.params['kappa']:.4f}", f"{fit.stderr['kappa']:.3g}",
             f"{ref['kappa']:.3f}"],
            ["R²", f"{fit.r2:.5f}", "", f"{ref['r2']:.4f}"],
        ],
    )
    fig, ax = plt.subplots(figsize=(5, 3.6))
    n_all = data["pass"]
    ax.plot(n_all, data["scratch_hardness"] / 1e9, "ko", label="reconstructed data")
    nn = np.linspace(1, 10, 200)
    ax.plot(nn, fit.predict(nn) / 1e9, "C0-", label="jaxwear fit (pass 1 ignored)")
    ax.axhline(fit.params["H_star"] / 1e9, color="C0", ls=":", label="H*")
    ax.set_xlabel("pass n_s")
    ax.set_ylabel("scratch hardness H_s (GPa)")
    ax.legend(fontsize=8)
    rep.figure(fig, "scratch_hardness.png", "Scratch hardness against pass number (Fig. B-9)")
    hz = jw.hertz_equivalent_load_2d()
    rep.md(
        "3D -> 2D Hertz equivalence of the numerical scratch (E = 210 GPa, nu = 0.31, rigid "
        f"indenter): 3D half-width a = {hz.a_3d * 1e6:.2f} um, p_max = {hz.p_max / 1e6:.4g} MPa, "
        f"2D load {hz.load_2d:.4g} N/m, 2D half-width {hz.a_2d * 1e6:.2f} um. Tab. C-8 prints "
        "a = 10.48 um, which does not follow from its own inputs; 14.8 um does and reproduces "
        "its p_max = 2.18e4 MPa (see docs/scratch.md).",
        "",
    )
    rep.results["scratch"] = {"params": fit.params, "stderr": fit.stderr, "r2": fit.r2,
                              "hertz": hz.__dict__}


# ---------------------------------------------------------------------------------------------
# 3. real flow curves
# ---------------------------------------------------------------------------------------------


def _section_real(rep: _Report) -> None:
    from scipy.optimize import curve_fit as scipy_curve_fit

    curves = jw.load_real_flow_curves()
    rep.md(
        "## 3. Real flow curves (Dinkgreve et al. 2015, digitised)",
        "",
        "Measured flow curves of concentrated emulsions; Herschel–Bulkley fitted by jaxwear and by "
        "`scipy.optimize.curve_fit` (trust-region reflective, same linear residual, same start).",
        "",
    )
    rows = []
    fig, ax = plt.subplots(figsize=(5.5, 4))
    res = {}
    for phi in (0.8, 0.72, 0.66):
        d = curves[phi]
        g, t = d["shear_rate"], d["shear_stress"]
        f = jw.fit_flow_curve(g, t, "hb")
        p0 = [f.params["tau_y"], f.params["C"], f.params["n"]]
        p0 = [1.1 * v for v in p0]

        def hb(x, ty, c, n):
            return ty + c * x**n

        ps, _ = scipy_curve_fit(hb, g, t, p0=p0, bounds=([0, 0, 0], [np.inf] * 3),
                                ftol=1e-14, xtol=1e-14, gtol=1e-14, max_nfev=20000)
        rel = max(abs(f.params[k] / v - 1) for k, v in zip(("tau_y", "C", "n"), ps))
        rows.append([f"{phi:.2f}", _g(f.params["tau_y"]), _g(f.params["C"]), _g(f.params["n"]),
                     f"{f.r2:.4f}", f"{rel:.1e}"])
        res[str(phi)] = {"jaxwear": f.params, "scipy": dict(zip(("tau_y", "C", "n"), ps.tolist())),
                         "max_rel_diff": rel, "r2": f.r2}
        line, = ax.loglog(g, t, "o", ms=4, label=f"phi = {phi}")
        gg = np.logspace(math.log10(g.min()), math.log10(g.max()), 200)
        ax.loglog(gg, f.predict(gg), "-", color=line.get_color())
    rep.table(["volume fraction", "tau_y (Pa)", "C (Pa s^n)", "n", "R²",
               "max rel. diff. to scipy"], rows)
    ax.set_xlabel("shear rate (1/s)")
    ax.set_ylabel("shear stress (Pa)")
    ax.legend(fontsize=8)
    rep.figure(fig, "real_flow_curves.png", "Emulsion flow curves with jaxwear HB fits")
    rep.results["real_flow_curves"] = res


# ---------------------------------------------------------------------------------------------
# 4. the core-drill film
# ---------------------------------------------------------------------------------------------

_B = 187.5e-6  # b = L_D / 2 of Tab. B-4, m
_THESIS_PEAK = 10977.0  # Pa, Tab. B-5 mesh 4 (the thesis's retained mesh gives 10981 Pa)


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
        t0 = time.perf_counter()
        sol = jw.solve_reynolds(jw.ReynoldsProblem(grid, gap, jw.Newtonian(0.02), 0.0, 2.67))
        peak = float(sol.peak_pressure)
        dt = time.perf_counter() - t0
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
    # Slurries (generalised Reynolds, HBP), on the coarser grid
    h_min, growth = (2e-6, 1.3) if quick else (1e-6, 1.15)
    grid = _film_grid(h_min, growth)
    slurries = {sf: jw.Papanastasiou(v["hb"]["tau_y"], v["hb"]["C"], v["hb"]["n"], 2.0)
                for sf, v in jw.TAB_B2.items()}
    eta_n = float(jw.newtonian_equivalent_viscosity(slurries[32], 0.0, 2.67, 80e-6))
    cases = [("Newtonian 0.02 Pa s", jw.Newtonian(0.02)),
             (f"Newtonian-equivalent {eta_n:.4f} Pa s", jw.Newtonian(eta_n))]
    cases += [(f"HBP SF {sf} %", slurries[sf]) for sf in (32, 30, 27)]
    rows, lines, sols = [], [], {}
    for name, rh in cases:
        t0 = time.perf_counter()
        sol = jw.solve_reynolds(jw.ReynoldsProblem(grid, gap, rh, 0.0, 2.67))
        dt = time.perf_counter() - t0
        sols[name] = sol
        rows.append([name, f"{float(sol.peak_pressure) / 1e3:.2f}", f"{float(sol.load) * 1e3:.4f}",
                     str(int(sol.newton_steps)), str(int(sol.linear_steps)), f"{dt:.1f}"])
        lines.append((name, *_centre_line(grid, sol.wear_pressure)))
    rep.md(f"**Slurries (generalised Reynolds, Papanastasiou m = 2 s)** on the {grid.nx} x "
           f"{grid.ny} graded grid (h_min = {h_min * 1e6:.1f} um):", "")
    rep.table(["fluid", "peak (kPa)", "load of p+ (mN)", "Newton steps", "linear steps",
               "wall (s, incl. compile)"], rows)
    # the SF 32 % slurry on the nested grids of the Newtonian study
    hbp_rows, hbp_mesh = [], []
    for k in range(2) if quick else range(3):
        g_k = _film_grid(2e-6 / 2**k, 1.0 + 0.3 / 2**k, h_max=8 * _B / 8 / 2**k)
        t0 = time.perf_counter()
        s_k = jw.solve_reynolds(jw.ReynoldsProblem(g_k, gap, slurries[32], 0.0, 2.67))
        dt = time.perf_counter() - t0
        hbp_mesh.append((g_k.nx, float(s_k.peak_pressure), float(s_k.load)))
        hbp_rows.append([f"{g_k.nx} x {g_k.ny}", f"{2e-6 / 2**k * 1e6:.2f}",
                         f"{float(s_k.peak_pressure) / 1e3:.2f}", f"{float(s_k.load) * 1e3:.4f}",
                         str(int(s_k.newton_steps)), f"{dt:.1f}"])
    rep.md("**SF 32 % slurry on the nested grids** of the Newtonian study:", "")
    rep.table(["grid", "h_min (um)", "peak (kPa)", "load of p+ (mN)", "Newton steps",
               "wall (s, incl. compile)"], hbp_rows)
    hp = [x[1] for x in hbp_mesh]
    spread = 100 * (max(hp) - min(hp)) / hp[-1]
    rep.md(
        f"The slurry's peak varies by {spread:.2f} % over these grids and ends at "
        f"{hp[-1] / 1e3:.2f} kPa, {100 * (hp[-1] / _THESIS_PEAK - 1):+.1f} % from the thesis's "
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
                                           ("HBP SF 32 %", sols["HBP SF 32 %"])]):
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


def _section_cavitation(rep: _Report) -> None:
    quick = getattr(rep, "quick", False)
    gap = jw.thesis_gap()
    k = 0 if quick else 1
    grid = _film_grid(2e-6 / 2**k, 1.0 + 0.3 / 2**k, h_max=8 * _B / 8 / 2**k)
    sf32 = jw.TAB_B2[32]["hb"]
    fluids = [("Newtonian 0.02 Pa s", jw.Newtonian(0.02)),
              ("HBP SF 32 %", jw.Papanastasiou(sf32["tau_y"], sf32["C"], sf32["n"], 2.0))]
    rep.md(
        "## 5. Cavitation: the thesis's p+ against mass-conserving JFO",
        "",
        "The thesis solves for a pressure of either sign and loads and wears with p+ "
        "(`NoCavitation`). `JFOCavitation` instead lets the film rupture where the pressure "
        "would fall below the ambient 0 and carries only the liquid of the Couette flow through "
        "the cavity (Elrod-Adams void fraction, Fischer-Burmeister complementarity; "
        f"docs/cavitation.md). Same case, {grid.nx} x {grid.ny} graded grid "
        f"(h_min = {2e-6 / 2**k * 1e6:.1f} um), 3 mm x 3 mm domain:",
        "",
    )
    rows, sols = [], {}
    for name, rh in fluids:
        problem = jw.ReynoldsProblem(grid, gap, rh, 0.0, 2.67)
        for cav in (jw.NoCavitation(), jw.JFOCavitation()):
            t0 = time.perf_counter()
            sol = jw.solve_reynolds(problem, cavitation=cav)
            dt = time.perf_counter() - t0
            sols[(name, type(cav).__name__)] = sol
            rows.append([name, type(cav).__name__, f"{float(sol.peak_pressure) / 1e3:.2f}",
                         f"{float(sol.load) * 1e3:.4f}", f"{float(sol.cavity_area) * 1e6:.4f}",
                         str(int(sol.newton_steps)), f"{dt:.1f}"])
    rep.table(["fluid", "cavitation", "peak (kPa)", "load of p+ (mN)", "cavity area (mm^2)",
               "Newton steps", "wall (s, incl. compile)"], rows)
    ratios = []
    for name, _ in fluids:
        nc, jfo = sols[(name, "NoCavitation")], sols[(name, "JFOCavitation")]
        ratios.append(f"{name}: peak x{float(jfo.peak_pressure / nc.peak_pressure):.2f}, "
                      f"load x{float(jfo.load / nc.load):.2f}")
    rep.md(
        "With JFO the cavity is a wake behind the tip (void fraction up to "
        f"{float(sols[(fluids[0][0], 'JFOCavitation')].void_fraction.max()):.2f}) and the "
        "diverging side can no longer draw the liquid through the tip by suction, so the "
        "converging side carries more pressure: " + "; ".join(ratios) + ". The p+ of the "
        "thesis is therefore not a bound on the mass-conserving film's load; which one the "
        "slurry follows depends on the cavitation pressure, which the thesis does not give "
        "(with a cavity pressure below the flooded minimum, JFO returns the flooded field).",
        "",
    )
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.4), layout="constrained")
    um = 1e6
    X, Y = (np.asarray(a) * um for a in grid.meshgrid())
    for ax, (name, _) in zip(axes[:2], fluids):
        jfo = sols[(name, "JFOCavitation")]
        pc = ax.pcolormesh(X, Y, np.asarray(jfo.void_fraction), cmap="viridis", shading="auto",
                           vmin=0.0, vmax=1.0)
        fig.colorbar(pc, ax=ax, label="void fraction 1 - theta")
        peak_kpa = float(jfo.peak_pressure) / 1e3
        ax.contour(X, Y, np.asarray(jfo.pressure) / 1e3, colors="w", linewidths=0.6,
                   levels=[peak_kpa * f for f in (0.02, 0.05, 0.1, 0.2, 0.5)])
        ax.set_xlim(-1.0 * _B * um, 2.0 * _B * um)
        ax.set_ylim(-1.0 * _B * um, 1.0 * _B * um)
        ax.set_aspect("equal")
        ax.set_title(f"{name}, JFO: void fraction", fontsize=9)
        ax.set_xlabel("x (um), sliding +x")
        ax.set_ylabel("y (um)")
    ax = axes[2]
    for name, _ in fluids:
        for cav, ls in (("NoCavitation", ":"), ("JFOCavitation", "-")):
            x, p = _centre_line(grid, sols[(name, cav)].pressure)
            ax.plot(x * um, p / 1e3, ls, label=f"{name}, {cav}")
    ax.set_xlim(-1.0 * _B * um, 1.0 * _B * um)
    ax.set_xlabel("x (um) at y = 0")
    ax.set_ylabel("p (kPa)")
    ax.legend(fontsize=7)
    rep.figure(fig, "film_cavitation.png", "JFO cavity behind the diamond (white: pressure "
               "contours at 2, 5, 10, 20, 50 % of the peak) and the centre-line pressure with "
               "and without the mass-conserving condition")
    rep.results["cavitation"] = {
        f"{name} / {cav}": {"peak_Pa": float(s_.peak_pressure), "load_N": float(s_.load),
                            "cavity_area_m2": float(s_.cavity_area),
                            "newton_steps": int(s_.newton_steps)}
        for (name, cav), s_ in sols.items()} | {"grid": [grid.nx, grid.ny]}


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


# ---------------------------------------------------------------------------------------------
# 5. mesoscale
# ---------------------------------------------------------------------------------------------


def _section_mesoscale(rep: _Report) -> None:
    import jax.numpy as jnp
    import scipy.stats
    from matplotlib.collections import PolyCollection

    quick = getattr(rep, "quick", False)
    length = 60e-6 if quick else 200e-6
    t0 = time.perf_counter()
    micro = jw.generate_microstructure(0, length=length)
    t_gen = time.perf_counter() - t0
    gr = micro.report
    d = np.asarray(micro.diameter)
    mu, sigma = jw.lognormal_parameters(2.3e-6, 0.54)
    ks = scipy.stats.kstest(d, scipy.stats.lognorm(s=sigma, scale=math.exp(mu)).cdf)
    rep.md(
        "## 6. Mesoscale matrix (C.1.1.2, C.1.2, Annex III)",
        "",
        f"Voronoi matrix strip {length * 1e6:.0f} um x 20 um over a 30 um base, periodic in x, "
        "seeds moved by inverse Monte Carlo until the equivalent-diameter distribution matches the "
        f"target lognormal (d_m = 2.3 um, CV = 0.54): {micro.n_grains} grains, "
        f"{int(micro.bond_a.shape[0])} bonds, {int(micro.node_position.shape[0])} contact nodes, "
        f"KS statistic {ks.statistic:.4f} (p = {ks.pvalue:.2f}, scipy.stats.kstest), "
        f"mean diameter {d.mean() * 1e6:.3f} um, CV {d.std() / d.mean():.3f}; generated in "
        f"{t_gen:.1f} s.",
        "",
    )
    fig, axes = plt.subplots(1, 2, figsize=(13, 3.4), gridspec_kw={"width_ratios": [3, 1]})
    verts = np.asarray(micro.vertices) * 1e6
    nv = np.asarray(micro.n_vertices)
    polys = [verts[i, : nv[i]] for i in range(micro.n_grains)]
    ax = axes[0]
    colours = plt.cm.viridis((d - d.min()) / (d.max() - d.min()))
    for shift in (-length * 1e6, 0.0, length * 1e6):  # periodic copies close the x-edges
        ax.add_collection(PolyCollection([q + [shift, 0.0] for q in polys], facecolors=colours,
                                         edgecolors="k", linewidths=0.3))
    ax.set_xlim(0, length * 1e6)
    ax.set_ylim(0, 20)
    ax.set_aspect("equal")
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")
    ax.set_title("grains coloured by equivalent diameter", fontsize=9)
    ax = axes[1]
    ax.hist(d * 1e6, bins=30, density=True, color="0.7", label="grains")
    dd = np.linspace(0.05, d.max() * 1e6, 200)
    ax.plot(dd, scipy.stats.lognorm(s=sigma, scale=math.exp(mu) * 1e6).pdf(dd), "C3-",
            label="target lognormal")
    ax.set_xlabel("equivalent diameter (um)")
    ax.legend(fontsize=8)
    rep.figure(fig, "microstructure.png", "Matrix microstructure and its grain-size distribution "
               "(Fig. C-4/C-5 analogue)")

    # cohesive law of Tab. C-5 on every bond node: a monotonic opening, and fatigue cycles
    params = jw.CZMParams()
    no_fatigue = jw.CZMParams(dD_f_n=0.0, dD_f_t=0.0)
    d_lim = float(params.p_lim / params.k0)
    gaps = jnp.linspace(0.0, 1.2 * float(params.delta_res), 601)
    zeros = jnp.zeros_like(gaps)
    pn, _, _ = jw.drive_contact(jw.czm_fatigue, no_fatigue, jw.czm_initial_state(), gaps, zeros)
    pn_f, _, _ = jw.drive_contact(jw.czm_fatigue, params, jw.czm_initial_state(), gaps, zeros)
    g_c = float(jnp.trapezoid(pn, gaps))
    g_c_f = float(jnp.trapezoid(pn_f, gaps))
    cyc = 0.5 * d_lim * (1 - jnp.cos(jnp.linspace(0, 2 * jnp.pi * 40, 4000)))
    _, _, states = jw.drive_contact(jw.czm_fatigue, params, jw.czm_initial_state(), cyc,
                                    jnp.zeros_like(cyc))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
    axes[0].plot(np.asarray(gaps) * 1e9, np.asarray(pn) / 1e6, "C0-", label="dD_f = 0")
    axes[0].plot(np.asarray(gaps) * 1e9, np.asarray(pn_f) / 1e6, "C1--",
                 label="dD_f = 1e-3 1/MPa (fatigue while loading)")
    axes[0].legend(fontsize=7)
    axes[0].set_xlabel("normal opening (nm)")
    axes[0].set_ylabel("normal traction (MPa)")
    axes[0].set_title(f"monotonic opening: G_c = {g_c:.3f} J/m^2", fontsize=9)
    axes[1].plot(np.arange(cyc.shape[0]) / 100, np.asarray(states.damage), "C3-")
    axes[1].set_xlabel("cycles at 0.5 delta_lim amplitude")
    axes[1].set_ylabel("damage D")
    axes[1].set_title("fatigue damage (C.17)", fontsize=9)
    rep.figure(fig, "czm.png", "CZM with fatigue, Tab. C-5 parameters (p_lim = 800 MPa, "
               "delta_res = 2 nm, p_f = 10 MPa, dD_f = 1e-3 1/MPa)")
    rep.md(
        f"Fracture energy of the monotonic curve without fatigue {g_c:.4f} J/m^2 against "
        f"G_c = p_lim delta_res / 2 = {float(params.p_lim * params.delta_res) / 2:.4f} J/m^2 (C.14). "
        "With Tab. C-5's fatigue rate the law also accumulates fatigue damage during a monotonic "
        "ramp: C.17 makes the increment proportional to the rise of the traction above p_f, "
        f"whatever the history, so the same opening dissipates {g_c_f:.4f} J/m^2 (Annex III "
        "applies fatigue in the elastic branch A1 on every rising step).",
        "",
    )
    rep.results["mesoscale"] = {
        "n_grains": int(micro.n_grains), "ks": float(ks.statistic), "ks_pvalue": float(ks.pvalue),
        "mean_diameter_m": float(d.mean()), "cv": float(d.std() / d.mean()),
        "generation_s": t_gen, "G_c_numeric": g_c, "G_c_with_fatigue": g_c_f,
        "G_c_closed_form": float(params.p_lim * params.delta_res) / 2,
        "damage_after_40_cycles": float(states.damage[-1]),
        "imc_converged": bool(getattr(gr, "converged", True)),
    }


# ---------------------------------------------------------------------------------------------
# driver
# ---------------------------------------------------------------------------------------------

SECTIONS: list[tuple[str, Callable[[_Report], None]]] = [
    ("rheology", _section_rheology),
    ("scratch", _section_scratch),
    ("real flow curves", _section_real),
    ("core-drill film", _section_film),
    ("cavitation", _section_cavitation),
    ("mesoscale", _section_mesoscale),
]


def build_report(
    out: str | Path = "report", *, quick: bool = False, sections: list[str] | None = None
) -> Path:
    """Run the sections and write the report.

    **Arguments:** ``out``: output folder (created; an existing non-empty folder is used only if
    an earlier run of this job wrote it); ``quick``: coarser grids for a fast smoke run;
    ``sections``: names of the sections to run (default all: see ``SECTIONS``).

    **Returns:** the path of ``report.md``.
    """
    names = [n for n, _ in SECTIONS]
    chosen = names if sections is None else list(sections)
    unknown = sorted(set(chosen) - set(names))
    if unknown:
        raise ValueError(f"sections = {unknown}: choose among {names}")
    out = Path(out)
    _prepare_out(out)
    rep = _Report(out)
    rep.quick = quick  # type: ignore[attr-defined]
    rep.md(
        "# jaxwear report: calibration and core-drill inputs of the thesis case",
        "",
        "Generated by `python -m jaxwear.report`. All computations in SI, float64; displayed "
        "units are converted. Thesis: A. Quacquarelli, *A multi-scale modeling approach for "
        "diamond tools wear*, INSA Lyon 2021.",
        "",
    )
    timings = {}
    for name, section in SECTIONS:
        if name not in chosen:
            continue
        t0 = time.perf_counter()
        print(f"[report] {name} ...", flush=True)
        section(rep)
        timings[name] = time.perf_counter() - t0
        print(f"[report] {name}: {timings[name]:.1f} s", flush=True)
    rep.md("## Run time", "")
    rep.table(["section", "wall time (s)"], [[k, f"{v:.1f}"] for k, v in timings.items()])
    rep.results["timings_s"] = timings
    rep.write()
    return out / "report.md"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m jaxwear.report",
        description="Run the thesis case end to end and write a markdown report with figures.",
    )
    parser.add_argument("--out", default="report",
                        help="output folder (default: report/); never an existing foreign folder")
    parser.add_argument("--quick", action="store_true",
                        help="coarser grids for a fast smoke run (numbers less converged)")
    args = parser.parse_args(argv)
    try:
        path = build_report(args.out, quick=args.quick)
    except FileExistsError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"[report] written {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

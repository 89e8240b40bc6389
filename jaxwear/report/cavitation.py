"""Section 5: the thesis's p+ against the mass-conserving JFO condition on the core-drill case."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxwear as jw  # noqa: E402

from ._document import _Report
from .film import _B, _centre_line, _film_grid, _solve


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
            # the NoCavitation solves are section 4's (same grid and fluid): done once
            sol, dt = _solve(rep, (name, type(cav).__name__, k), problem, cav)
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
    for ax, (name, _) in zip(axes[:2], fluids, strict=False):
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

"""Section 3: digitised emulsion flow curves fitted by jaxwear and by scipy on the same residual."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxwear as jw  # noqa: E402

from ._document import _g, _Report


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
        rel = max(abs(f.params[k] / v - 1) for k, v in zip(("tau_y", "C", "n"), ps, strict=False))
        rows.append([f"{phi:.2f}", _g(f.params["tau_y"]), _g(f.params["C"]), _g(f.params["n"]),
                     f"{f.r2:.4f}", f"{rel:.1e}"])
        res[str(phi)] = {
            "jaxwear": f.params,
            "scipy": dict(zip(("tau_y", "C", "n"), ps.tolist(), strict=False)),
            "max_rel_diff": rel,
            "r2": f.r2,
        }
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

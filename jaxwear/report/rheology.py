"""Section 1: the three reconstructed flow curves of Tab. B-2 fitted by HB, power law and
Bingham."""

from __future__ import annotations

import math
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxwear as jw  # noqa: E402

from ._document import _g, _Report


def _section_rheology(rep: _Report) -> None:
    rep.md(
        "## 1. Slurry rheology (B.1.1, Tab. B-2)",
        "",
        "The thesis prints fitted laws, not rheometer data, so jaxwear ships flow curves "
        "*reconstructed* from Tab. B-2's Herschel–Bulkley fits (25 log-spaced shear rates over "
        "0.1–2000 1/s, two repeats, 2 % multiplicative noise, seed 0; "
        "see `jaxwear/data/README.md`). "
        "Each is fitted here by the three models of the thesis with optax L-BFGS on linear "
        "residuals, parameters log-parametrised to stay positive.",
        "",
    )
    rows = []
    res: dict[str, Any] = {}
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=False)
    for ax, sf in zip(axes, (32, 30, 27), strict=False):
        data = jw.load_flow_curve(sf)
        g, t = data["shear_rate"], data["shear_stress"]
        fits = jw.compare_flow_curve_models(g, t, models=("hb", "power", "bingham"))
        res[f"sf{sf}"] = {
            m: {"params": f.params, "stderr": f.stderr, "r2": f.r2, "aic": f.aic}
            for m, f in fits.items()
        }
        ax.loglog(g, t, "k.", ms=4, label="reconstructed data")
        gg = np.logspace(-1, math.log10(2000), 200)
        for m, style in (("hb", "C0-"), ("power", "C1--"), ("bingham", "C2:")):
            f = fits[m]
            ax.loglog(gg, f.predict(gg), style, label=f"{m} (R²={f.r2:.4f})")
            thesis = jw.TAB_B2[sf][m]
            pars = ", ".join(f"{k}={_g(v)}" for k, v in f.params.items())
            tpars = ", ".join(f"{k}={_g(v)}" for k, v in thesis.items() if k != "r2")
            rows.append(
                [f"{sf} %", m, pars, tpars, f"{f.r2:.4f}", f"{thesis['r2']:.4f}", _g(f.aic, 5)]
            )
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

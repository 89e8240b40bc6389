"""Section 2: the B.7 hardening law fitted to Fig. B-9 and the 3D -> 2D Hertz equivalence."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxwear as jw  # noqa: E402

from ._document import _Report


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

"""Section 6: a Voronoi microstructure of the matrix and the cohesive-zone law."""

from __future__ import annotations

import math
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxwear as jw  # noqa: E402

from ._document import _Report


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
        ax.add_collection(
            PolyCollection(
                [q + [shift, 0.0] for q in polys],
                facecolors=colours,
                edgecolors="k",
                linewidths=0.3,
            )
        )
    ax.set_xlim(0, length * 1e6)
    ax.set_ylim(0, 20)
    ax.set_aspect("equal")
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")
    ax.set_title("grains coloured by equivalent diameter", fontsize=9)
    ax = axes[1]
    ax.hist(d * 1e6, bins=30, density=True, color="0.7", label="grains")
    dd = np.linspace(0.05, d.max() * 1e6, 200)
    ax.plot(
        dd,
        scipy.stats.lognorm(s=sigma, scale=math.exp(mu) * 1e6).pdf(dd),
        "C3-",
        label="target lognormal",
    )
    ax.set_xlabel("equivalent diameter (um)")
    ax.legend(fontsize=8)
    rep.figure(
        fig,
        "microstructure.png",
        "Matrix microstructure and its grain-size distribution (Fig. C-4/C-5 analogue)",
    )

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
    _, _, states = jw.drive_contact(
        jw.czm_fatigue, params, jw.czm_initial_state(), cyc, jnp.zeros_like(cyc)
    )
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
    axes[0].plot(np.asarray(gaps) * 1e9, np.asarray(pn) / 1e6, "C0-", label="dD_f = 0")
    axes[0].plot(
        np.asarray(gaps) * 1e9,
        np.asarray(pn_f) / 1e6,
        "C1--",
        label="dD_f = 1e-3 1/MPa (fatigue while loading)",
    )
    axes[0].legend(fontsize=7)
    axes[0].set_xlabel("normal opening (nm)")
    axes[0].set_ylabel("normal traction (MPa)")
    axes[0].set_title(f"monotonic opening: G_c = {g_c:.3f} J/m^2", fontsize=9)
    axes[1].plot(np.arange(cyc.shape[0]) / 100, np.asarray(states.damage), "C3-")
    axes[1].set_xlabel("cycles at 0.5 delta_lim amplitude")
    axes[1].set_ylabel("damage D")
    axes[1].set_title("fatigue damage (C.17)", fontsize=9)
    rep.figure(
        fig,
        "czm.png",
        "CZM with fatigue, Tab. C-5 parameters (p_lim = 800 MPa, "
        "delta_res = 2 nm, p_f = 10 MPa, dD_f = 1e-3 1/MPa)",
    )
    rep.md(
        f"Fracture energy of the monotonic curve without fatigue {g_c:.4f} J/m^2 against "
        f"G_c = p_lim delta_res / 2 = {float(params.p_lim * params.delta_res) / 2:.4f} J/m^2 "
        "(C.14). "
        "With Tab. C-5's fatigue rate the law also accumulates fatigue damage during a monotonic "
        "ramp: C.17 makes the increment proportional to the rise of the traction above p_f, "
        f"whatever the history, so the same opening dissipates {g_c_f:.4f} J/m^2 (Annex III "
        "applies fatigue in the elastic branch A1 on every rising step).",
        "",
    )
    rep.results["mesoscale"] = {
        "n_grains": int(micro.n_grains),
        "ks": float(ks.statistic),
        "ks_pvalue": float(ks.pvalue),
        "mean_diameter_m": float(d.mean()),
        "cv": float(d.std() / d.mean()),
        "generation_s": t_gen,
        "G_c_numeric": g_c,
        "G_c_with_fatigue": g_c_f,
        "G_c_closed_form": float(params.p_lim * params.delta_res) / 2,
        "damage_after_40_cycles": float(states.damage[-1]),
        "imc_converged": bool(getattr(gr, "converged", True)),
    }

"""Generation time of the mesoscale geometry: a 200 um x 20 um matrix microstructure (full
Inverse Monte Carlo, cleaning, bond list) and a layer of 200 debris grains.

    .venv/bin/python benchmarks/bench_mesoscale_generation.py            # full sizes, 3 seeds
    .venv/bin/python benchmarks/bench_mesoscale_generation.py --quick    # small, 1 seed
    .venv/bin/python benchmarks/bench_mesoscale_generation.py --figures  # also docs/figures/*.png

The baselines are what a user would otherwise do: a plain Voronoi strip (scipy.spatial, no size
matching) for the matrix, and the descriptor sums of Annex II evaluated term by term (numpy) for
the debris contours. Host-side numpy/scipy code: there is no JIT, so no compile time to report.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
import scipy.spatial
import scipy.stats

import jaxwear
from jaxwear import (
    FourierSpectrum,
    debris_contours,
    generate_debris_layer,
    generate_microstructure,
    lognormal_parameters,
)
from jaxwear._meso.microstructure.inverse_monte_carlo import _inverse_monte_carlo
from jaxwear._meso.microstructure.mesh import _extend

ROOT = Path(__file__).resolve().parents[1]


def plain_voronoi(seed, length, thickness, mean_diameter, cv):
    """Baseline: random seeds, one bounded periodic Voronoi, areas of the cells (no IMC)."""
    n = round(length * thickness / (0.25 * math.pi * mean_diameter**2 * (1 + cv * cv)))
    rng = np.random.default_rng(seed)
    seeds = rng.random((n, 2)) * [length, thickness]
    pts, _, _, _ = _extend(seeds, length, thickness, 6 * math.sqrt(length * thickness / n))
    vor = scipy.spatial.Voronoi(pts)
    areas = []
    for i in range(n):
        xy = vor.vertices[vor.regions[vor.point_region[i]]]
        x, y = xy[:, 0], xy[:, 1]
        areas.append(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    return np.sqrt(4 * np.array(areas) / np.pi)


def imc_only(seed, length, thickness, mean_diameter=2.3e-6, cv=0.54):
    """The Inverse Monte Carlo stage of generate_microstructure alone (same random numbers)."""
    n = round(length * thickness / (0.25 * math.pi * mean_diameter**2 * (1 + cv * cv)))
    rng = np.random.default_rng(seed)
    seeds = rng.random((n, 2)) * [length, thickness]
    sp = math.sqrt(length * thickness / n)
    mu, sigma = lognormal_parameters(mean_diameter, cv)
    tol = 0.68 / math.sqrt(n)  # the default of generate_microstructure
    return _inverse_monte_carlo(
        rng, seeds, length, thickness, min(6 * sp, length / 2), mu, sigma, tol, 20000, 0.5 * sp, sp
    )


def direct_contours(seed, diameters, spectrum):
    """Baseline: r_i = r0 (1 + 2 sum_n D_n cos(n theta_i - phi_n)) summed mode by mode."""
    rng = np.random.default_rng(seed)
    amp = spectrum.amplitudes()
    N = spectrum.n_nodes
    theta = 2 * np.pi * np.arange(N) / N
    out = np.empty((len(diameters), N))
    for g in range(len(diameters)):
        phi = rng.random(amp.size) * 2 * np.pi
        r = np.ones(N)
        for n in range(1, N // 2):
            r += 2 * amp[n] * np.cos(n * theta - phi[n])
        out[g] = r
    return out


def timed(fn, *args, repeat=1, **kw):
    """Result and best wall-clock time of `repeat` calls (the best is the least disturbed by the
    other jobs on the shared machine)."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn(*args, **kw)
        best = min(best, time.perf_counter() - t)
    return out, best


def figures(micro, layer, d_random, outdir: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    um = 1e6
    outdir.mkdir(parents=True, exist_ok=True)
    verts = np.asarray(micro.vertices) * um
    nv = np.asarray(micro.n_vertices)
    polys = [verts[i, : nv[i]] for i in range(micro.n_grains)]
    rng = np.random.default_rng(0)
    colors = plt.cm.tab20(rng.integers(0, 20, micro.n_grains))

    # cells, seeds and bonds (Fig. C-5 like) over the whole strip, and a zoom with the contact nodes
    fig, axes = plt.subplots(2, 1, figsize=(12, 6.0), gridspec_kw={"height_ratios": [1.3, 1.6]})
    ax = axes[0]
    ax.add_collection(
        PolyCollection(polys, facecolors=colors, edgecolors="k", linewidths=0.3, alpha=0.8)
    )
    ax.add_patch(
        plt.Rectangle(
            (0, -micro.base_thickness * um),
            micro.length * um,
            micro.base_thickness * um,
            color="0.75",
            lw=0,
        )
    )
    s = np.asarray(micro.seeds) * um
    ax.plot(s[:, 0], s[:, 1], ".", color="tab:blue", ms=1.5)
    ax.set_xlim(-2, micro.length * um + 2)
    ax.set_ylim(-4, micro.thickness * um + 1)
    ax.text(
        micro.length * um / 2,
        -2,
        f"non-degradable base (h_b = {micro.base_thickness * um:.0f} um, cut)",
        ha="center",
        va="center",
        fontsize=8,
    )
    ax.set_aspect("equal")
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")
    ax.set_title(
        f"{micro.n_grains} grains over the base (grey), seeds after IMC (blue); x-periodic, "
        f"L_x = {micro.length * um:.0f} um, h_m = {micro.thickness * um:.0f} um, h_b = "
        f"{micro.base_thickness * um:.0f} um",
        fontsize=9,
    )
    ax = axes[1]
    ax.add_collection(
        PolyCollection(
            [p for p in polys], facecolors=colors, edgecolors="k", linewidths=0.6, alpha=0.6
        )
    )
    nodes = np.asarray(micro.node_position) * um
    nb = np.asarray(micro.node_bond)
    base = np.asarray(micro.bond_b)[nb] == jaxwear.BASE
    ax.plot(
        nodes[~base, 0],
        nodes[~base, 1],
        ".",
        color="tab:red",
        ms=1.2,
        label="grain-grain contact nodes",
    )
    ax.plot(
        nodes[base, 0],
        nodes[base, 1],
        ".",
        color="tab:green",
        ms=1.2,
        label="grain-base contact nodes",
    )
    for s_ in (-1, 1):
        ax.add_collection(
            PolyCollection(
                [p + [s_ * micro.length * um, 0] for p in polys],
                facecolors="none",
                edgecolors="0.6",
                linewidths=0.4,
                linestyles=":",
            )
        )
    ax.axvline(0.0, color="k", lw=0.8, ls="--")
    ax.set_xlim(-6, 14)
    ax.set_ylim(-1.5, micro.thickness * um + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")
    ax.legend(loc="upper right", fontsize=7, markerscale=6)
    ax.set_title(
        "zoom on the periodic boundary x = 0 (dotted: periodic images); node spacing "
        f"{micro.node_spacing * um:.2f} um",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(outdir / "microstructure_cells.png", dpi=150)
    plt.close(fig)

    # size histogram against the target lognormal (Fig. C-4 like)
    d = np.asarray(micro.diameter) * um
    mu, sigma = lognormal_parameters(2.3, 0.54)
    fig, ax = plt.subplots(figsize=(6, 4))
    bins = np.linspace(0, max(d.max(), d_random.max()) * 1.02, 36)
    ax.hist(
        d,
        bins=bins,
        density=True,
        color="tab:red",
        alpha=0.6,
        label=f"after IMC ({micro.n_grains} grains)",
    )
    ax.hist(
        d_random * um,
        bins=bins,
        density=True,
        histtype="step",
        color="0.3",
        label="random seeds (no IMC)",
    )
    x = np.linspace(0.01, d.max() * 1.1, 400)
    ax.plot(
        x,
        scipy.stats.lognorm(s=sigma, scale=math.exp(mu)).pdf(x),
        "b-",
        label="target lognormal d_m = 2.3 um, CV = 0.54",
    )
    r = micro.report
    ax.set_xlabel("equivalent diameter d (um)")
    ax.set_ylabel("probability density (1/um)")
    ax.set_title(
        f"KS = {r.ks_final:.4f} (p = {r.ks_pvalue:.2f}); random seeds: KS = {r.ks_initial:.3f}",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(outdir / "microstructure_sizes.png", dpi=150)
    plt.close(fig)

    # debris layer and a few contours with their spectra
    v = np.asarray(layer.vertices) * um
    fig, axes = plt.subplots(2, 1, figsize=(12, 6.2), gridspec_kw={"height_ratios": [1.4, 1.0]})
    ax = axes[0]
    L = layer.length * um
    col = plt.cm.viridis(np.linspace(0.1, 0.9, len(v)))
    for s_ in (-1, 0, 1):
        ax.add_collection(
            PolyCollection(
                [p + [s_ * L, 0] for p in v], facecolors=col, edgecolors="k", linewidths=0.3
            )
        )
    ax.axhline(layer.bottom * um, color="k", lw=0.8)
    ax.axhline((layer.bottom + layer.thickness) * um, color="k", lw=0.8)
    ax.axvline(0, color="k", ls="--", lw=0.6)
    ax.axvline(L, color="k", ls="--", lw=0.6)
    ax.set_xlim(-3, L + 3)
    ax.set_ylim(layer.bottom * um - 2, (layer.bottom + layer.thickness) * um + 2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")
    rep = layer.report
    ax.set_title(
        f"{rep.n_placed} debris grains, layer h_TB = {layer.thickness * um:.0f} um: "
        f"SF = {rep.solid_fraction:.3f} (target {rep.target_solid_fraction}), "
        f"d_d = {rep.mean_diameter * um:.2f} um, C_u = {rep.uniformity:.2f}",
        fontsize=9,
    )
    ax = axes[1]
    sp = FourierSpectrum()
    radii = np.asarray(layer.radii)
    D = jaxwear.fourier_descriptors(radii)
    n = np.arange(D.shape[1])
    for g in range(5):
        ax.loglog(n[1:], np.maximum(D[g, 1:], 1e-6), ".", ms=4, alpha=0.6)
    ax.loglog(
        n[2:], np.maximum(sp.amplitudes()[2:], 1e-6), "k-", lw=1, label="target spectrum (Tab. C-2)"
    )
    ax.set_xlabel("mode n")
    ax.set_ylabel("D_n (floored at 1e-6)")
    ax.set_title(
        "descriptors measured back from 5 generated contours (dots) against the target", fontsize=9
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(outdir / "debris_layer.png", dpi=150)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="small strip and layer, one seed")
    ap.add_argument(
        "--figures",
        action="store_true",
        help="write docs/figures/microstructure*.png and debris*.png",
    )
    args = ap.parse_args()
    if args.quick:
        geo = dict(length=60e-6, thickness=10e-6)
        deb = dict(n_grains=50, length=100e-6, thickness=25e-6)
        seeds = [0]
    else:
        geo = dict(length=200e-6, thickness=20e-6)
        deb = dict(n_grains=200, length=200e-6, thickness=50e-6)
        seeds = [0, 1, 2]

    rows_m, rows_d = [], []
    micro0 = layer0 = d0 = None
    for s in seeds:
        base_d, t_base = timed(
            plain_voronoi, s, geo["length"], geo["thickness"], 2.3e-6, 0.54, repeat=5
        )
        mu, sigma = lognormal_parameters(2.3e-6, 0.54)
        ks_base = scipy.stats.kstest(
            base_d, scipy.stats.lognorm(s=sigma, scale=math.exp(mu)).cdf
        ).statistic
        micro, t_m = timed(generate_microstructure, s, repeat=2, **geo)
        imc, t_imc = timed(imc_only, s, geo["length"], geo["thickness"], repeat=2)
        assert imc[4] == micro.report.n_accepted  # the same IMC run
        rows_m.append((s, micro, t_m, t_base, ks_base, t_imc, imc[5]))
        if micro0 is None:
            micro0, d0 = micro, base_d

        sp = FourierSpectrum()
        d = np.full(deb["n_grains"], 10e-6)
        _, t_fft = timed(debris_contours, s, d, sp, repeat=5)
        _, t_dir = timed(direct_contours, s, d, sp, repeat=5)
        layer, t_l = timed(generate_debris_layer, s, repeat=3, **deb)
        rows_d.append((s, layer, t_l, t_fft, t_dir))
        if layer0 is None:
            layer0 = layer

    lines = [
        "# Mesoscale geometry generation time",
        "",
        "Command: `.venv/bin/python benchmarks/bench_mesoscale_generation.py"
        f"{' --quick' if args.quick else ''}`. "
        f"Timings taken on a shared 2-core CPU ({platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} logical cores visible, other jobs running at the same time): "
        "wall-clock seconds of the best of 2 (microstructure, IMC), 3 (debris layer) or 5 "
        "(baselines, contours) calls, host-side numpy/scipy (no JIT, so no compile time). "
        "Expect the numbers to vary by 2x from run to run with the load.",
        "",
        f"## Matrix microstructure {geo['length'] * 1e6:.0f} um x {geo['thickness'] * 1e6:.0f} um "
        "(target lognormal d_m = 2.3 um, CV = 0.54; default KS tolerance 0.68/sqrt(n))",
        "",
        "| seed | grains | bonds | contact nodes | IMC moves (accepted) | KS random seeds "
        "| KS final | p-value | edges collapsed | corners opened (left) | min angle (deg) "
        "| time jaxwear (s) | of which IMC (s) | full rebuilds in IMC | plain Voronoi, no IMC (s) "
        "| ratio jaxwear / plain |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s, m, t_m, t_b, ks_b, t_imc, rebuilds in rows_m:
        r = m.report
        lines.append(
            f"| {s} | {r.n_grains} | {m.n_bonds} | {m.node_position.shape[0]} | "
            f"{r.n_moves} ({r.n_accepted}) | {ks_b:.3f} | {r.ks_final:.4f} | {r.ks_pvalue:.2f} | "
            f"{r.n_edges_collapsed} | {r.n_angles_opened} ({r.n_angles_left}) | "
            f"{r.min_angle:.1f} | {t_m:.2f} | {t_imc:.2f} | {rebuilds} | {t_b:.3f} | "
            f"{t_m / t_b:.0f} |"
        )
    lines += [
        "",
        "The plain Voronoi baseline does no size matching: its KS statistic (column "
        "'KS random seeds' is the same seed cloud before the IMC) is an order of magnitude "
        "above the target.",
        "",
        f"## Debris: {deb['n_grains']} grains, layer {deb['length'] * 1e6:.0f} um x "
        f"{deb['thickness'] * 1e6:.0f} um, target SF 0.5, Tab. C-2 spectrum",
        "",
        "| seed | placed | SF reached | d_d (um) | C_u | candidate positions "
        "| layer (contours + packing) (s) | contours, FFT (s) "
        "| contours, Annex II sums mode by mode (s) | ratio sums / FFT |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s, lay, t_l, t_f, t_d in rows_d:
        r = lay.report
        lines.append(
            f"| {s} | {r.n_placed}/{r.n_requested} | {r.solid_fraction:.4f} | "
            f"{r.mean_diameter * 1e6:.2f} | {r.uniformity:.2f} | {r.attempts} | {t_l:.2f} | "
            f"{t_f:.4f} | {t_d:.4f} | {t_d / t_f:.0f} |"
        )
    out = (
        ROOT
        / "benchmarks"
        / "results"
        / ("mesoscale_generation_quick.md" if args.quick else "mesoscale_generation.md")
    )
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    if args.figures:
        figures(micro0, layer0, d0, ROOT / "docs" / "figures")


if __name__ == "__main__":
    main()

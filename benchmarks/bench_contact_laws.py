"""Throughput of the contact-law kernels: jit + vmap JAX against a vectorised numpy reference.

For 1e3 ... 1e6 contacts in mixed states (intact, damaged, broken; tension, compression and
shear), one step of each law is timed after JIT warm-up (compile time reported apart), as one
call per step and as 20 steps fused in one ``lax.scan``; the numpy reference computes the same
law with the same vectorised arithmetic. Peak memory: ``tracemalloc`` for numpy, XLA's compiled
memory analysis (arguments, outputs, temporaries) for JAX, and the state bytes per contact.

    .venv/bin/python benchmarks/bench_contact_laws.py [--quick]

writes ``benchmarks/results/contact_laws.md`` (``contact_laws_quick.md`` with ``--quick``).
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time
import tracemalloc
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxwear as jw

OUT = Path(__file__).resolve().parent / "results"
SCAN_STEPS = 20


# ------------------------------------------------------------------ numpy reference (same law)
def czm_numpy(p, st, gn, gt):
    """CZM-fatigue (Annex III, the decisions of docs/contact_laws.md) in vectorised numpy, with the
    grain's elastic spring in series (``CZMParams(k_e=...)``, condensed per pair as in
    ``jaxwear._meso.contact.czm``).

    ``p = (k0, p_lim, delta_res, p_res, p_f, dD_f_n, dD_f_t, nt_ratio[, compliance])``: the
    compliance ``1 / k_e`` (m/Pa) is 0 when left out (the interface law alone). The operations
    are the package's, in its order, so the two agree to rounding."""
    k0, plim, dres, pres, pf, dDn, dDt, nt = p[:8]
    c_e = p[8] if len(p) > 8 else 0.0
    D, pn_prev, pt_prev, slip = st
    dlim = plim / k0
    k_c = k0 / (1.0 + k0 * c_e)  # compression: k0 in series with the spring
    gmax = dlim * (1 - D) + dres * D
    pmax = plim * (1 - D) + pres * D
    k = pmax / gmax
    G = np.maximum(gn, np.abs(gt) / nt)
    r = G / (1.0 + k * c_e)  # the interface's share of the governing gap

    def tractions(ks, pm):
        return (
            np.where(gn > 0, np.minimum(ks * gn, pm), k_c * gn),
            np.clip(ks * gt, -nt * pm, nt * pm),
        )

    pn1, pt1 = tractions(k / (1.0 + k * c_e), pmax)

    def fat(pp, prev, pm, dd):
        span = pm - pf
        ok = span > 0
        ratio = np.where(ok, np.maximum(pp - pf, 0) / np.where(ok, span, 1.0), 0.0)
        return ratio * dd * np.maximum(pp - prev, 0)

    D1 = np.minimum(
        D + fat(np.maximum(pn1, 0), pn_prev, pmax, dDn) + fat(np.abs(pt1), pt_prev, nt * pmax, dDt),
        1.0,
    )
    # monotonic damage: the interface's opening on the softening line (stable softening), or a
    # break in this step (snap-back)
    slope = (plim - pres) / (dres - dlim)
    den = 1.0 - slope * c_e
    stable = den > 0
    x = np.where(stable, gmax + (G - gmax - c_e * pmax) / np.where(stable, den, 1.0), dres)
    Dm = np.minimum(np.maximum(np.clip((x - dlim) / (dres - dlim), 0, 1), D), 1.0)
    gm = dlim * (1 - Dm) + dres * Dm
    pm = plim * (1 - Dm) + pres * Dm
    km = pm / gm
    pnm, ptm = tractions(km / (1.0 + km * c_e), pm)
    over = r > gmax
    pna, pta, Da = np.where(over, pnm, pn1), np.where(over, ptm, pt1), np.where(over, Dm, D1)
    pnb = np.where(gn > 0, np.minimum(k_c * gn, pres), k_c * gn)
    ptb = np.clip(k_c * (gt - slip), -nt * pres, nt * pres)
    broken = D >= 1
    pn = np.where(broken, pnb, pna)
    pt = np.where(broken, ptb, pta)
    return (
        pn,
        pt,
        (
            np.where(broken, D, Da),
            np.maximum(pn, 0),
            np.abs(pt),
            np.where(broken, gt - ptb / k_c, slip),
        ),
    )


def mc_numpy(p, st, gn, gt):
    k0, mu, gamma, pcut = p
    (slip,) = st
    pn = np.minimum(k0 * gn, pcut)
    cap = np.maximum(gamma - mu * pn, 0)
    pt = np.clip(k0 * (gt - slip), -cap, cap)
    return pn, pt, (gt - pt / k0,)


def imc_numpy(p, st, gn, gt):
    k0, mu, gamma, pcut, zeta = p
    gnp, gtp, slip = st
    kn = np.where(np.abs(gn) < np.abs(gnp), zeta * k0, k0)
    pn = np.minimum(kn * gn, pcut)
    u = gt - slip
    kt = np.where(np.abs(u) < np.abs(gtp - slip), zeta * k0, k0)
    cap = np.maximum(gamma - mu * pn, 0)
    pt = np.clip(kt * u, -cap, cap)
    return pn, pt, (gn, gt, gt - pt / kt)


# ------------------------------------------------------------------ inputs
def make_case(law: str, n: int, rng):
    gn = rng.normal(0.3e-9, 0.6e-9, n)
    gt = rng.normal(0.0, 0.6e-9, n)
    if law == "czm":
        p = jw.CZMParams(p_res=50e6, nt_ratio=0.8)
        D = np.where(rng.random(n) < 0.1, 1.0, rng.random(n) * 0.9)
        st = jw.CZMState(
            damage=jnp.asarray(D),
            p_n_prev=jnp.asarray(rng.random(n) * 4e8),
            p_t_prev=jnp.asarray(rng.random(n) * 4e8),
            slip_t=jnp.asarray(np.where(D >= 1, rng.normal(0, 1e-9, n), 0.0)),
        )
        pn_ = tuple(
            float(x)
            for x in (p.k0, p.p_lim, p.delta_res, p.p_res, p.p_f, p.dD_f_n, p.dD_f_t, p.nt_ratio)
        )
        return p, st, jw.czm_fatigue_contacts, czm_numpy, pn_
    if law == "mc":
        p = jw.MohrCoulombParams(gamma=20e6, p_cut=10e6)
        st = jw.MohrCoulombState(slip_t=jnp.asarray(rng.normal(0, 0.3e-9, n)))
        return p, st, jw.mohr_coulomb_contacts, mc_numpy, (1e18, 0.3, 20e6, 10e6)
    p = jw.ImpactMohrCoulombParams(gamma=20e6, p_cut=10e6)
    st = jw.ImpactMohrCoulombState(
        gap_n_prev=jnp.asarray(gn + rng.normal(0, 0.1e-9, n)),
        gap_t_prev=jnp.asarray(gt + rng.normal(0, 0.1e-9, n)),
        slip_t=jnp.asarray(rng.normal(0, 0.3e-9, n)),
    )
    return p, st, jw.impact_mohr_coulomb_contacts, imc_numpy, (1e18, 0.3, 20e6, 10e6, 0.1)


def best_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), float(np.min(ts))


def bench(law: str, n: int, repeats: int):
    rng = np.random.default_rng(0)
    p, st, kernel, ref, p_np = make_case(law, n, rng)
    gn = jnp.asarray(rng.normal(0.3e-9, 0.6e-9, n))
    gt = jnp.asarray(rng.normal(0.0, 0.6e-9, n))

    step = jax.jit(kernel)
    t0 = time.perf_counter()
    compiled = step.lower(p, st, gn, gt).compile()
    t_compile = time.perf_counter() - t0
    mem = compiled.memory_analysis()
    xla_bytes = (
        (mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)
        if mem is not None
        else float("nan")
    )
    out = jax.block_until_ready(compiled(p, st, gn, gt))

    def run_jax():
        jax.block_until_ready(compiled(p, st, gn, gt))

    t_jax, _ = best_time(run_jax, repeats)

    # SCAN_STEPS steps fused in one call: the state is carried, the normal gaps change a little
    # each step, and the tractions are summed so that none of the work can be optimised away
    @jax.jit
    def many(p, st, gn, gt):
        def body(c, i):
            s, acc = c
            a, b, s = kernel(p, s, gn * (1.0 + 0.01 * i), gt, jw.ExactRelaxation())
            return (s, acc + a + b), None

        c, _ = jax.lax.scan(
            body, (st, jnp.zeros_like(gn)), jnp.arange(SCAN_STEPS, dtype=jnp.float64)
        )
        return c

    jax.block_until_ready(many(p, st, gn, gt))
    t_scan, _ = best_time(lambda: jax.block_until_ready(many(p, st, gn, gt)), max(2, repeats // 4))
    t_scan /= SCAN_STEPS

    st_np = tuple(np.asarray(x) for x in jax.tree_util.tree_leaves(st))
    gn_np, gt_np = np.asarray(gn), np.asarray(gt)
    ref_out = ref(p_np, st_np, gn_np, gt_np)
    t_np, _ = best_time(lambda: ref(p_np, st_np, gn_np, gt_np), repeats)
    tracemalloc.start()
    ref(p_np, st_np, gn_np, gt_np)
    _, np_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    jl = [np.asarray(x) for x in jax.tree_util.tree_leaves(out)]
    rl = [ref_out[0], ref_out[1], *ref_out[2]]
    scales = [8e8, 8e8] + [None] * (len(rl) - 2)
    err = 0.0
    for a, b, s in zip(jl, rl, scales, strict=False):
        s = s if s is not None else max(float(np.max(np.abs(b))), 1e-300)
        err = max(err, float(np.max(np.abs(a - b))) / s)
    state_bytes = sum(x.dtype.itemsize for x in jax.tree_util.tree_leaves(st))
    return dict(
        law=law,
        n=n,
        compile=t_compile,
        jax=n / t_jax,
        scan=n / t_scan,
        numpy=n / t_np,
        xla_bytes=xla_bytes / n,
        np_peak=np_peak / n,
        state=state_bytes,
        err=err,
    )


# ------------------------------------------------------------------ relaxation error table
def relaxation_table(path: Path):
    """Max error of the smooth relaxation against the exact law, for decreasing temperature."""
    drive = jax.jit(jw.drive_contact, static_argnums=0)
    cases = {
        "traction-separation, p_res = 100 MPa (max abs(dp_n) / p_lim)": (
            jw.CZMParams(p_res=100e6, dD_f_n=0.0),
            np.linspace(0, 2.6e-9, 521)[1:],
            None,
            "pn",
        ),
        "mixed-mode opening NT = 0.7 (max abs(dp_t) / p_lim)": (
            jw.CZMParams(nt_ratio=0.7, dD_f_n=0.0),
            np.linspace(0, 1.2e-9, 241)[1:],
            np.linspace(0, 1.2e-9, 241)[1:],
            "pt",
        ),
        "fatigue, 10 cycles to 600 MPa, p_f = 50 MPa (max abs(dD))": (
            jw.CZMParams(p_f=50e6, dD_f_n=2e-10),
            np.tile(np.r_[np.linspace(0, 0.6e-9, 21)[1:], np.linspace(0.6e-9, 0, 21)[1:]], 10),
            None,
            "D",
        ),
    }
    temps = [1e-1, 1e-2, 1e-3, 1e-4, 1e-5]
    lines = [
        "# Smooth relaxation of the CZM-fatigue law: error against the exact law",
        "",
        "Generated by `benchmarks/bench_contact_laws.py --relaxation`. Maximum error over "
        "the whole history of `SmoothRelaxation(T)` against `ExactRelaxation()`.",
        "",
        "| history | " + " | ".join(f"T = {t:.0e}" for t in temps) + " | exact end value |",
        "|---|" + "---:|" * (len(temps) + 1),
    ]
    for name, (p, gn, gt, key) in cases.items():
        gn = jnp.asarray(gn)
        gt = jnp.zeros_like(gn) if gt is None else jnp.asarray(gt)

        def run(rel, p=p, gn=gn, gt=gt, key=key):
            pn, pt, st = drive(jw.czm_fatigue, p, jw.czm_initial_state(), gn, gt, rel)
            return {"pn": pn / 8e8, "pt": pt / 8e8, "D": st.damage}[key]

        ex = run(jw.ExactRelaxation())
        errs = [float(jnp.max(jnp.abs(run(jw.SmoothRelaxation(t)) - ex))) for t in temps]
        lines.append(
            f"| {name} | " + " | ".join(f"{e:.2e}" for e in errs) + f" | {float(ex[-1]):.4g} |"
        )
    path.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


# ------------------------------------------------------------------ figures
def figures(folder: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    drive = jax.jit(jw.drive_contact, static_argnums=0)
    um, mpa = 1e6, 1e-6

    # 1. traction-separation (Fig. C-13, C-37a) and unload/reload
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    g = jnp.linspace(0, 2.5e-9, 501)
    for plim, dres, pres, ls in [
        (800e6, 2e-9, 0, "-"),
        (50e6, 2e-9, 0, "--"),
        (50e6, 0.2e-9, 0, ":"),
        (800e6, 2e-9, 300e6, "-."),
    ]:
        p = jw.CZMParams(p_lim=plim, delta_res=dres, p_res=pres, dD_f_n=0.0)
        pn, _, _ = drive(jw.czm_fatigue, p, jw.czm_initial_state(), g, 0 * g)
        ax[0].plot(
            g * um,
            pn * mpa,
            ls,
            label=f"p_lim={plim * mpa:.0f}, d_res={dres * um:g} um, p_res={pres * mpa:.0f} MPa",
        )
    ax[0].set(
        xlabel="normal gap (um)",
        ylabel="p_n (MPa)",
        title="monotonic opening (Fig. C-13)",
        ylim=(-20, 1150),
    )
    ax[0].legend(fontsize=7, loc="upper right")
    path = np.r_[
        np.linspace(0, 1.3e-9, 131),
        np.linspace(1.3e-9, -0.2e-9, 151),
        np.linspace(-0.2e-9, 1.7e-9, 191),
        np.linspace(1.7e-9, 0, 171),
    ]
    p = jw.CZMParams(dD_f_n=0.0)
    pn, _, st = drive(jw.czm_fatigue, p, jw.czm_initial_state(), jnp.asarray(path), 0 * path)
    ax[1].plot(path * um, pn * mpa, "k-", lw=1)
    ax[1].set(
        xlabel="normal gap (um)",
        ylabel="p_n (MPa)",
        xlim=(-0.25e-3, 2.1e-3),
        ylim=(-250, 850),
        title="unload / reload: damaged secant stiffness;\ncompression with k0",
    )
    nt = 0.6
    pmix = jw.CZMParams(dD_f_n=0.0, nt_ratio=nt)
    s = jnp.linspace(0, 2.4e-9, 481)
    for a, b, lab, ls in [
        (1.0, 0.0, "normal only (A2)", "-"),
        (0.0, 1.0, "tangential only, NT = 0.6 (A3)", "-"),
        (1.0, 0.9, "gap_t = 0.9 gap_n (A4: tangential wins)", "--"),
        (1.0, 0.3, "gap_t = 0.3 gap_n (A2 only)", ":"),
    ]:
        pn, pt, st = drive(jw.czm_fatigue, pmix, jw.czm_initial_state(), a * s, b * s)
        ax[2].plot(s * um, st.damage, ls, label=lab)
    ax[2].set(
        xlabel="gap_n, or gap_t when gap_n = 0 (um)",
        ylabel="damage D",
        title="monotonic damage C.18",
    )
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(folder / "contact_czm_traction_separation.png", dpi=130)
    plt.close(fig)

    # 2. cyclic fatigue damage (C.17)
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    cyc = np.r_[np.linspace(0, 0.6e-9, 31)[1:], np.linspace(0.6e-9, 0, 31)[1:]]
    gcy = jnp.asarray(np.tile(cyc, 60))
    for ddf in [1e-11, 3e-11, 1e-10]:
        p = jw.CZMParams(p_f=10e6, dD_f_n=ddf)
        pn, _, st = drive(jw.czm_fatigue, p, jw.czm_initial_state(), gcy, 0 * gcy)
        ax[0].plot(
            np.arange(1, 61),
            np.asarray(st.damage)[59::60],
            "o-",
            ms=3,
            label=f"dD_f = {ddf * 1e6:g} 1/MPa",
        )
        if ddf == 1e-10:
            ax[1].plot(np.asarray(gcy) * um, pn * mpa, lw=0.6)
    for amp in [0.009e-9, 0.3e-9]:
        gl = jnp.asarray(
            np.tile(np.r_[np.linspace(0, amp, 31)[1:], np.linspace(amp, 0, 31)[1:]], 60)
        )
        _, _, st = drive(
            jw.czm_fatigue, jw.CZMParams(p_f=10e6, dD_f_n=1e-10), jw.czm_initial_state(), gl, 0 * gl
        )
        ax[0].plot(
            np.arange(1, 61),
            np.asarray(st.damage)[59::60],
            "k--" if amp < 1e-10 else "k:",
            label=f"dD_f = 1e-4 1/MPa, peak {amp * 1e18 * mpa:.0f} MPa"
            + (" < p_f" if amp < 1e-11 else ""),
        )
    ax[0].set(
        xlabel="cycle",
        ylabel="damage D",
        title="gap-controlled cycles to 0.6 nm (600 MPa at D = 0);\np_f = 10 MPa",
    )
    ax[0].legend(fontsize=7)
    ax[1].set(
        xlabel="normal gap (um)",
        ylabel="p_n (MPa)",
        title="traction loops soften with fatigue damage\n(dD_f = 1e-4 1/MPa)",
    )
    fig.tight_layout()
    fig.savefig(folder / "contact_czm_fatigue.png", dpi=130)
    plt.close(fig)

    # 3. impact Mohr-Coulomb loop and tangential stick-slip
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    d = np.r_[np.linspace(0, 1e-9, 201), np.linspace(1e-9, 0, 201)[1:]]
    for z in [1.0, 0.5, 0.1]:
        p = jw.ImpactMohrCoulombParams(zeta=z)
        pn, _, _ = drive(
            jw.impact_mohr_coulomb,
            p,
            jw.impact_mohr_coulomb_initial_state(),
            jnp.asarray(-d),
            0 * jnp.asarray(d),
        )
        ax[0].plot(d * 1e9, -pn * mpa, label=f"zeta = k-/k+ = {z:g}: dissipates {1 - z:.0%}")
    ax[0].set(
        xlabel="overlap (nm)",
        ylabel="compressive p_n (MPa)",
        title="impact MC: load, then unload (C.10-C.12)",
    )
    ax[0].legend(fontsize=7)
    gt = np.r_[
        np.linspace(0, 1e-9, 101),
        np.linspace(1e-9, -1e-9, 201)[1:],
        np.linspace(-1e-9, 1e-9, 201)[1:],
    ]
    for law, p, st0, lab in [
        (
            jw.mohr_coulomb,
            jw.MohrCoulombParams(mu=0.3, gamma=50e6),
            jw.mohr_coulomb_initial_state(),
            "Mohr-Coulomb, mu=0.3, Gamma=50 MPa",
        ),
        (
            jw.impact_mohr_coulomb,
            jw.ImpactMohrCoulombParams(mu=0.3, gamma=50e6, zeta=0.1),
            jw.impact_mohr_coulomb_initial_state(),
            "impact MC, zeta = 0.1",
        ),
    ]:
        _, pt, _ = drive(law, p, st0, jnp.full(gt.shape, -1e-9), jnp.asarray(gt))
        ax[1].plot(gt * 1e9, pt * mpa, label=lab)
    ax[1].axhline(350, color="grey", lw=0.5)
    ax[1].axhline(-350, color="grey", lw=0.5)
    ax[1].set(
        xlabel="tangential displacement (nm)",
        ylabel="p_t (MPa)",
        title="tangential loop at p_n = -1 GPa\n(cap Gamma + mu |p_n| = 350 MPa)",
    )
    ax[1].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(folder / "contact_impact_mohr_coulomb.png", dpi=130)
    plt.close(fig)

    # 4. smooth relaxation against the exact law
    fig, ax = plt.subplots(figsize=(5, 3.6))
    g = jnp.linspace(0, 2.5e-9, 501)
    p = jw.CZMParams(p_res=100e6, dD_f_n=0.0)
    for rel, lab in [
        (jw.ExactRelaxation(), "exact"),
        (jw.SmoothRelaxation(0.1), "smooth T = 0.1"),
        (jw.SmoothRelaxation(0.02), "smooth T = 0.02"),
    ]:
        pn, _, _ = drive(jw.czm_fatigue, p, jw.czm_initial_state(), g, 0 * g, rel)
        ax.plot(g * um, pn * mpa, label=lab)
    ax.set(xlabel="normal gap (um)", ylabel="p_n (MPa)", title="smooth relaxation of the CZM law")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / "contact_czm_relaxation.png", dpi=130)
    plt.close(fig)
    print(f"figures written to {folder}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="1e3 and 1e4 contacts only")
    ap.add_argument("--figures", action="store_true", help="only write docs/figures/contact_*.png")
    ap.add_argument(
        "--relaxation", action="store_true", help="only write the smooth-relaxation error table"
    )
    args = ap.parse_args()
    if args.figures:
        figures(Path(__file__).resolve().parents[1] / "docs" / "figures")
        return
    if args.relaxation:
        OUT.mkdir(parents=True, exist_ok=True)
        relaxation_table(OUT / "contact_laws_relaxation.md")
        return
    sizes = [10**3, 10**4] if args.quick else [10**3, 10**4, 10**5, 10**6]
    rows = []
    for law in ("czm", "mc", "impact"):
        for n in sizes:
            repeats = 50 if n <= 10**4 else (20 if n <= 10**5 else 8)
            r = bench(law, n, repeats)
            rows.append(r)
            print(
                f"{law:7s} n={n:>8d}  jax {r['jax']:.3g}/s  scan {r['scan']:.3g}/s  "
                f"numpy {r['numpy']:.3g}/s  ratio {r['jax'] / r['numpy']:.2f}  "
                f"compile {r['compile']:.2f}s  err {r['err']:.1e}",
                flush=True,
            )
    names = {"czm": "CZM-fatigue", "mc": "Mohr-Coulomb", "impact": "impact Mohr-Coulomb"}
    lines = [
        "# Contact-law throughput (jaxwear vs vectorised numpy)",
        "",
        f"Generated by `benchmarks/bench_contact_laws.py{' --quick' if args.quick else ''}` on "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. **Timings were taken on a shared "
        f"2-core CPU** ({platform.processor() or platform.machine()}, {os.cpu_count()} logical "
        f"cores, load average {os.getloadavg()[0]:.1f} at the end, other jobs running), jax "
        f"{jax.__version__}, numpy {np.__version__}, float64. Median of repeated calls after "
        "JIT warm-up; compile time apart.",
        "",
        "- *JAX 1 step/call*: `jax.jit(law_contacts)` called once per step "
        "(includes the dispatch of one call);",
        f"- *JAX scan*: {SCAN_STEPS} steps fused in one `lax.scan` call, per step;",
        "- *numpy*: the same law in vectorised numpy (`np.where`, `np.maximum`, ...), the "
        "baseline a user would otherwise write;",
        "- *ratio* = JAX 1 step/call / numpy; *err* = largest difference JAX - numpy over all "
        "outputs, relative to p_lim = 800 MPa (tractions) or to the output's magnitude;",
        "- memory: *XLA* = (arguments + outputs + temporaries) of the compiled step per contact; "
        "*numpy peak* = tracemalloc peak of one numpy step per contact (its temporaries);",
        "  *state* = bytes of history per contact (float64).",
        "",
        "| law | contacts | JAX 1 step/call (eval/s) | JAX scan (eval/s) | numpy (eval/s) | ratio "
        "| compile (s) | XLA B/contact | numpy peak B/contact | state B/contact | err |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {names[r['law']]} | {r['n']:.0e} | {r['jax']:.3g} | {r['scan']:.3g} | "
            f"{r['numpy']:.3g} | {r['jax'] / r['numpy']:.1f} | {r['compile']:.2f} | "
            f"{r['xla_bytes']:.0f} | {r['np_peak']:.0f} | {r['state']} | {r['err']:.1e} |"
        )
    big = [r for r in rows if r["law"] == "czm" and r["n"] == max(sizes)][0]
    goal = 1e7
    lines += [
        "",
        f"Goal (issue 3): >= 1e7 CZM-fatigue evaluations/s at 1e6 contacts on 2 cores. Measured "
        f"at {big['n']:.0e} contacts: {big['jax']:.3g}/s (1 step/call), {big['scan']:.3g}/s "
        f"(scan): goal {'met' if max(big['jax'], big['scan']) >= goal else 'NOT met'} on this "
        "shared machine.",
        "Process peak RSS at the end: "
        f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB.",
        "",
    ]
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / ("contact_laws_quick.md" if args.quick else "contact_laws.md")
    path.write_text("\n".join(lines))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

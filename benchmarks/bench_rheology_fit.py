"""Flow-curve fit: jaxwear (optax L-BFGS, jit) against scipy.optimize.curve_fit on the same data.

    .venv/bin/python benchmarks/bench_rheology_fit.py [--quick]

For each data set and model: jaxwear's first call after ``jax.clear_caches()`` (compilation +
run), its warm call (median over repeats, new data values of the same shape, no recompilation),
and scipy's ``curve_fit`` (Levenberg–Marquardt, default tolerances, same starting point), with
the largest relative parameter difference against scipy run with tight tolerances.
Writes ``benchmarks/results/rheology_fit.md`` and ``.csv``.
"""

from __future__ import annotations

import argparse
import csv
import platform
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import scipy
from scipy.optimize import curve_fit as scipy_curve_fit

import jaxwear
from jaxwear._calibration.data import load_flow_curve, load_real_flow_curves
from jaxwear._calibration.flow_curve_fit import _GUESS, FLOW_CURVE_MODELS, fit_flow_curve

RESULTS = Path(__file__).resolve().parent / "results"


def _numpy_model(model):
    fn, names, *_ = FLOW_CURVE_MODELS[model]
    np_fn = {
        "hb": lambda x, ty, C, n: ty + C * x**n,
        "power": lambda x, C, n: C * x**n,
        "bingham": lambda x, ty, e: ty + e * x,
    }[model]
    return np_fn, names


def _scipy(model, g, t, tight):
    f, names = _numpy_model(model)
    p0 = _GUESS[model](g, t)
    kw = dict(ftol=1e-15, xtol=1e-15, gtol=1e-15, maxfev=100000) if tight else {}
    popt, _ = scipy_curve_fit(f, g, t, p0=[p0[k] for k in names], **kw)
    return dict(zip(names, popt, strict=False))


def _time(fn, repeats):
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, one data set")
    args = ap.parse_args(argv)
    repeats = 5 if args.quick else 30

    sets = {"reconstructed SF 32 % (N = 50)": load_flow_curve(32)}
    if not args.quick:
        sets["Dinkgreve 2015 phi = 0.80 (N = 21)"] = load_real_flow_curves()[0.8]
    rng = np.random.default_rng(1)
    rows = []
    for label, d in sets.items():
        g, t = np.asarray(d["shear_rate"]), np.asarray(d["shear_stress"])
        for model in ("hb", "power", "bingham"):
            jax.clear_caches()
            t0 = time.perf_counter()
            fit = fit_flow_curve(g, t, model)
            jax.block_until_ready(fit.lsq.params)
            cold = time.perf_counter() - t0

            def warm_call(g=g, t=t, model=model):
                tt = t * np.exp(1e-3 * rng.standard_normal(t.size))  # new values, same shape
                jax.block_until_ready(fit_flow_curve(g, tt, model).lsq.params)

            warm = _time(warm_call, repeats)
            sp = _time(lambda model=model, g=g, t=t: _scipy(model, g, t, tight=False), repeats)
            sp_tight = _scipy(model, g, t, tight=True)
            sp_default = _scipy(model, g, t, tight=False)
            rel = max(abs(fit.params[k] / sp_tight[k] - 1) for k in sp_tight)
            rel_default = max(abs(sp_default[k] / sp_tight[k] - 1) for k in sp_tight)
            rows.append(
                dict(
                    data=label,
                    model=model,
                    jaxwear_cold_s=cold,
                    jaxwear_warm_s=warm,
                    scipy_s=sp,
                    cold_over_scipy=cold / sp,
                    warm_over_scipy=warm / sp,
                    steps=int(fit.lsq.steps),
                    max_rel_diff_vs_scipy_tight=rel,
                    scipy_default_vs_tight=rel_default,
                )
            )
            print(
                f"{label:38s} {model:8s} cold {cold:7.3f} s  warm {warm * 1e3:8.2f} ms  "
                f"scipy {sp * 1e3:7.2f} ms  warm/scipy {warm / sp:6.2f}  rel diff {rel:.1e}"
            )

    RESULTS.mkdir(exist_ok=True)
    name = "rheology_fit_quick" if args.quick else "rheology_fit"
    with (RESULTS / f"{name}.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [
        "# Flow-curve fit: jaxwear vs scipy.optimize.curve_fit",
        "",
        "Timings taken on a shared 2-core CPU while other jobs were running: treat them as",
        "indicative. `cold` = first jaxwear call after `jax.clear_caches()` (compilation + run);",
        "`warm` = median jaxwear call on new data values of the same shape (no recompilation);",
        "`scipy` = median `curve_fit` (default Levenberg–Marquardt tolerances, same start).",
        "`rel diff` = largest relative parameter difference between jaxwear and scipy run with",
        "ftol = xtol = gtol = 1e-15; `scipy default` = the same for scipy's default tolerances.",
        "",
        f"jax {jax.__version__}, jaxwear {jaxwear.__version__}, scipy {scipy.__version__}, "
        f"Python {platform.python_version()}, {repeats} repeats.",
        "",
        "| data | model | jaxwear cold (s) | jaxwear warm (ms) | scipy (ms) | cold / scipy "
        "| warm / scipy | L-BFGS steps | rel diff | scipy default |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['data']} | {r['model']} | {r['jaxwear_cold_s']:.2f} | "
            f"{r['jaxwear_warm_s'] * 1e3:.2f} | {r['scipy_s'] * 1e3:.2f} | "
            f"{r['cold_over_scipy']:.0f} | {r['warm_over_scipy']:.1f} | {r['steps']} | "
            f"{r['max_rel_diff_vs_scipy_tight']:.1e} | {r['scipy_default_vs_tight']:.1e} |"
        )
    (RESULTS / f"{name}.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {RESULTS / (name + '.md')}")


if __name__ == "__main__":
    jnp.zeros(1).block_until_ready()
    main()

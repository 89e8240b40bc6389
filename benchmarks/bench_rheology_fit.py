"""Flow-curve fits: jaxwear against scipy.optimize.curve_fit on the same data and start.

    .venv/bin/python benchmarks/bench_rheology_fit.py [--quick]

Part 1, one warm fit (per data set and model), the candidates timed side by side in one loop
(each repeat runs every candidate once, in turn, on new data values of the same shape, so load
spikes of the shared machine hit all of them alike; best and median of the repeats):

- ``jaxwear LM``: ``fit_flow_curve`` (default: Levenberg–Marquardt; the closed-form start, the
  fit, the statistics and the rheology in one compiled call);
- ``jaxwear L-BFGS``: the same with ``solver=jaxwear.LBFGS()`` (optax, the former default);
- ``optimistix LM``: ``optimistix.least_squares`` with ``optimistix.LevenbergMarquardt`` on the
  same log-parametrised, scaled residual from the same start, jitted (fit only, no statistics:
  a design candidate);
- ``scipy``: the numpy closed-form start + ``scipy.optimize.curve_fit`` (MINPACK
  Levenberg–Marquardt, default tolerances) — the same work as ``fit_flow_curve``;
- ``jaxwear curve_fit`` / ``scipy (start given)``: ``jaxwear.curve_fit`` and scipy's
  ``curve_fit`` from a precomputed start (the fit alone).

Compile times (first call after ``jax.clear_caches()``) are reported apart. ``rel diff`` is the
largest relative parameter difference against scipy run with ftol = xtol = gtol = 1e-15.

Part 2, a batch of 1000 flow curves (noisy copies of one curve): ``fit_flow_curves`` (one
``jit(vmap)`` call) against a Python loop of the numpy start + scipy ``curve_fit``, and against
the loop from precomputed starts. Writes ``benchmarks/results/rheology_fit.md`` and ``.csv``.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import scipy
from scipy.optimize import curve_fit as scipy_curve_fit

import jaxwear
from jaxwear._calibration.data import load_flow_curve, load_real_flow_curves
from jaxwear._calibration.flow_curve_fit import _GUESS, FLOW_CURVE_MODELS, fit_flow_curve

RESULTS = Path(__file__).resolve().parent / "results"

_NUMPY = {
    "hb": lambda x, ty, C, n: ty + C * x**n,
    "power": lambda x, C, n: C * x**n,
    "bingham": lambda x, ty, e: ty + e * x,
}


def _scipy(model, g, t, tight=False, p0=None):
    names = FLOW_CURVE_MODELS[model][1]
    start = _GUESS[model](g, t) if p0 is None else p0
    kw = dict(ftol=1e-15, xtol=1e-15, gtol=1e-15, maxfev=100000) if tight else {}
    popt, _ = scipy_curve_fit(_NUMPY[model], g, t, p0=[start[k] for k in names], **kw)
    return dict(zip(names, popt, strict=False))


def _optimistix_fit(model):
    """Design candidate: optimistix Levenberg–Marquardt on the scaled log-parameter residual."""
    fn, names, *_ = FLOW_CURVE_MODELS[model]
    solver = optx.LevenbergMarquardt(rtol=1e-12, atol=1e-12)

    @jax.jit
    def fit(g, t, p0):
        def res(theta, args):
            return fn(dict(zip(names, jnp.exp(theta), strict=True)), g) - t

        scale = jnp.sqrt(jnp.mean(res(jnp.log(p0), None) ** 2))
        sol = optx.least_squares(
            lambda th, a: res(th, a) / scale, solver, jnp.log(p0), max_steps=2000, throw=False
        )
        return jnp.exp(sol.value), sol.stats["num_steps"], sol.result._value

    return fit


def _best_median(ts):
    return min(ts), statistics.median(ts)


def _single(label, g, t, model, repeats, rng, rows):
    names = FLOW_CURVE_MODELS[model][1]
    p0 = _GUESS[model](g, t)
    p0_arr = np.asarray([p0[k] for k in names])
    fn = FLOW_CURVE_MODELS[model][0]
    ox = _optimistix_fit(model)
    cands = {
        "jaxwear LM": lambda tt: fit_flow_curve(g, tt, model),
        "jaxwear L-BFGS": lambda tt: fit_flow_curve(g, tt, model, solver=jaxwear.LBFGS()),
        "optimistix LM": lambda tt: jax.block_until_ready(ox(g, tt, p0_arr)),
        "scipy": lambda tt: _scipy(model, g, tt),
        "jaxwear curve_fit": lambda tt: jaxwear.curve_fit(fn, g, tt, p0),
        "scipy (start given)": lambda tt: _scipy(model, g, tt, p0=p0),
    }
    compile_s = {}
    for name, c in cands.items():
        if name.startswith("scipy"):
            continue
        jax.clear_caches()
        t0 = time.perf_counter()
        c(t)
        compile_s[name] = time.perf_counter() - t0
    for c in cands.values():  # warm every candidate after the cache clears
        c(t)
    times = {k: [] for k in cands}
    for _ in range(repeats):
        tt = t * np.exp(1e-3 * rng.standard_normal(t.size))  # new values, same shape
        for name, c in cands.items():
            t0 = time.perf_counter()
            c(tt)
            times[name].append(time.perf_counter() - t0)
    fit = fit_flow_curve(g, t, model)
    ref = fit_flow_curve(g, t, model, solver=jaxwear.LBFGS())
    pox, ox_steps, _ = ox(g, t, p0_arr)
    tight = _scipy(model, g, t, tight=True)
    default = _scipy(model, g, t)
    rel = {
        "jaxwear LM": max(abs(fit.params[k] / tight[k] - 1) for k in names),
        "jaxwear L-BFGS": max(abs(ref.params[k] / tight[k] - 1) for k in names),
        "optimistix LM": max(abs(float(pox[i]) / tight[k] - 1) for i, k in enumerate(names)),
        "scipy": max(abs(default[k] / tight[k] - 1) for k in names),
    }
    steps = {
        "jaxwear LM": int(fit.lsq.steps),
        "jaxwear L-BFGS": int(ref.lsq.steps),
        "optimistix LM": int(ox_steps),
    }
    sp_best = min(times["scipy"])
    sp_med = statistics.median(times["scipy"])
    for name, ts in times.items():
        best, med = _best_median(ts)
        base_best, base_med = (
            (min(times["scipy (start given)"]), statistics.median(times["scipy (start given)"]))
            if name in ("jaxwear curve_fit", "scipy (start given)")
            else (sp_best, sp_med)
        )
        rows.append(
            dict(
                data=label,
                model=model,
                candidate=name,
                compile_s=compile_s.get(name, float("nan")),
                best_ms=best * 1e3,
                median_ms=med * 1e3,
                best_over_scipy=best / base_best,
                median_over_scipy=med / base_med,
                steps=steps.get(name, ""),
                rel_diff_vs_scipy_tight=rel.get(name, float("nan")),
            )
        )
        print(
            f"{label:36s} {model:8s} {name:20s} compile {compile_s.get(name, float('nan')):5.2f}"
            f" s  best {best * 1e3:7.3f} ms  median {med * 1e3:7.3f} ms  "
            f"best/scipy {best / base_best:5.2f}  rel diff {rel.get(name, float('nan')):.1e}"
        )


def _batch(g, t, n_curves, loops, rng):
    stress = t[None, :] * np.exp(0.02 * rng.standard_normal((n_curves, t.size)))
    jax.clear_caches()
    t0 = time.perf_counter()
    fits = jaxwear.fit_flow_curves(g, stress, "hb")
    jax.block_until_ready(fits.r2)
    compile_s = time.perf_counter() - t0
    starts = [_GUESS["hb"](g, s) for s in stress]
    vm, sp, sp0 = [], [], []
    for _ in range(loops):
        t0 = time.perf_counter()
        jax.block_until_ready(jaxwear.fit_flow_curves(g, stress, "hb").r2)
        vm.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for s in stress:
            _scipy("hb", g, s)
        sp.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for s, p0 in zip(stress, starts, strict=True):
            _scipy("hb", g, s, p0=p0)
        sp0.append(time.perf_counter() - t0)
    # accuracy: every batch member against scipy (tight) from the same start
    worst = 0.0
    for i in range(0, n_curves, max(1, n_curves // 50)):
        tight = _scipy("hb", g, stress[i], tight=True)
        worst = max(worst, max(abs(float(fits.params[k][i]) / v - 1) for k, v in tight.items()))
    return dict(
        n_curves=n_curves,
        compile_s=compile_s,
        vmap_best_s=min(vm),
        vmap_median_s=statistics.median(vm),
        scipy_loop_best_s=min(sp),
        scipy_loop_median_s=statistics.median(sp),
        scipy_loop_start_given_best_s=min(sp0),
        speedup_best=min(sp) / min(vm),
        speedup_median=statistics.median(sp) / statistics.median(vm),
        speedup_start_given_best=min(sp0) / min(vm),
        max_steps=int(np.max(fits.steps)),
        all_converged=bool(np.all(fits.converged)),
        worst_rel_diff_vs_scipy_tight=worst,
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, one data set")
    args = ap.parse_args(argv)
    repeats = 10 if args.quick else 100
    rng = np.random.default_rng(1)
    sets = {"Dinkgreve 2015 phi = 0.80 (N = 21)": load_real_flow_curves()[0.8]}
    if not args.quick:
        sets["reconstructed SF 32 % (N = 50)"] = load_flow_curve(32)
    rows = []
    for label, d in sets.items():
        g, t = np.asarray(d["shear_rate"]), np.asarray(d["shear_stress"])
        for model in ("hb",) if args.quick else ("hb", "power", "bingham"):
            _single(label, g, t, model, repeats, rng, rows)
    d = load_real_flow_curves()[0.8]
    g, t = np.asarray(d["shear_rate"]), np.asarray(d["shear_stress"])
    batch = _batch(g, t, 100 if args.quick else 1000, 2 if args.quick else 5, rng)
    print(batch)

    RESULTS.mkdir(exist_ok=True)
    name = "rheology_fit_quick" if args.quick else "rheology_fit"
    with (RESULTS / f"{name}.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [
        "# Flow-curve fits: jaxwear vs scipy.optimize.curve_fit",
        "",
        "Machine: a shared 2-core CPU (other jobs running), "
        f"{os.cpu_count()} logical CPUs visible; treat timings as indicative. jax "
        f"{jax.__version__}, jaxwear {jaxwear.__version__}, scipy {scipy.__version__}, "
        f"optimistix {optx.__version__}, Python {platform.python_version()}.",
        "",
        "## One warm fit",
        "",
        f"Each of {repeats} repeats runs every candidate once, in turn, on new data values of",
        "the same shape (no recompilation); best and median over the repeats. `scipy` = numpy",
        "closed-form start + `curve_fit` (MINPACK LM, default tolerances): the same work as",
        "`fit_flow_curve`; `jaxwear curve_fit` is compared with `scipy (start given)` (the fit",
        "alone, from the same precomputed start). `compile` = first call after",
        "`jax.clear_caches()`. `rel diff` = largest relative parameter difference against scipy",
        "run with ftol = xtol = gtol = 1e-15 (for `scipy`: its default tolerances).",
        "`optimistix LM` fits only (no statistics), jitted, from the same start.",
        "",
        "| data | model | candidate | compile (s) | best (ms) | median (ms) | best / scipy "
        "| median / scipy | steps | rel diff |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        c = "" if np.isnan(r["compile_s"]) else f"{r['compile_s']:.2f}"
        rd = "" if np.isnan(r["rel_diff_vs_scipy_tight"]) else f"{r['rel_diff_vs_scipy_tight']:.1e}"
        lines.append(
            f"| {r['data']} | {r['model']} | {r['candidate']} | {c} | {r['best_ms']:.3f} | "
            f"{r['median_ms']:.3f} | {r['best_over_scipy']:.2f} | {r['median_over_scipy']:.2f} "
            f"| {r['steps']} | {rd} |"
        )
    b = batch
    lines += [
        "",
        f"## {b['n_curves']} flow curves at once",
        "",
        f"`fit_flow_curves` (one `jit(vmap)` call, HB, {b['n_curves']} noisy copies (2 %) of the",
        "Dinkgreve phi = 0.80 curve) against a Python loop of numpy start + scipy `curve_fit`, and",
        f"a loop from precomputed starts; best / median of {2 if args.quick else 5} runs.",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| compile + first run (s) | {b['compile_s']:.2f} |",
        f"| vmap batch, best / median (ms) | {b['vmap_best_s'] * 1e3:.1f} / "
        f"{b['vmap_median_s'] * 1e3:.1f} |",
        f"| scipy loop, best / median (ms) | {b['scipy_loop_best_s'] * 1e3:.1f} / "
        f"{b['scipy_loop_median_s'] * 1e3:.1f} |",
        f"| scipy loop from given starts, best (ms) | "
        f"{b['scipy_loop_start_given_best_s'] * 1e3:.1f} |",
        f"| speed-up vs loop, best / median (goal: >= 20) | {b['speedup_best']:.1f} / "
        f"{b['speedup_median']:.1f} |",
        f"| speed-up vs loop from given starts, best | {b['speedup_start_given_best']:.1f} |",
        f"| fits per second (vmap, best) | {b['n_curves'] / b['vmap_best_s']:.0f} |",
        f"| most LM steps in the batch | {b['max_steps']} |",
        f"| all converged | {b['all_converged']} |",
        f"| worst rel. parameter diff vs scipy (tight), 50 members | "
        f"{b['worst_rel_diff_vs_scipy_tight']:.1e} |",
    ]
    (RESULTS / f"{name}.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {RESULTS / (name + '.md')}")


if __name__ == "__main__":
    jnp.zeros(1).block_until_ready()
    main()

"""The cohesive law calibrated against the multi-pass scratch by gradient, beside the thesis's
grid and regression (C.3.3, C.27-C.28, Tab. C-13).

Usage::

    python benchmarks/bench_meso_scratch_fit.py costs      # forward, tangent, reverse: time, memory
    python benchmarks/bench_meso_scratch_fit.py grid       # the thesis's method: grid + regression
    python benchmarks/bench_meso_scratch_fit.py fit        # Levenberg-Marquardt to the experiment
    python benchmarks/bench_meso_scratch_fit.py fit_central  # the same, central differences
    python benchmarks/bench_meso_scratch_fit.py fit_central_smooth  # both strengths, central,
                                                                    # smooth deactivation
    python benchmarks/bench_meso_scratch_fit.py roundtrip  # synthetic depths: what is identifiable
    python benchmarks/bench_meso_scratch_fit.py report     # results/meso_scratch_fit.{md,png}

All on jaxwear's calibration scene (``CALIBRATION_SCRATCH``: the thesis's scratch, Tab. C-9
strengths without fatigue, on a 40 x 10 um matrix, nodes every 0.5 um), 3 passes, the contact
laws under ``SmoothRelaxation(TEMPERATURE)`` and no deactivation (the differentiable model). The
targets are the experiment's wear depths h_r,s - h_r,1 (C.26) of passes 2 and 3 from the shipped
series (``jw.load_scratch_series()``), with the standard deviation that series' noise gives them
(0.1 % of each residual depth, ``SCRATCH_NOISE``). Run single-threaded
(``XLA_FLAGS=--xla_cpu_multi_thread_eigen=false``); CPU seconds are the figure to hold.
"""

from __future__ import annotations

import datetime
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "results"
JSON = OUT / "meso_scratch_fit.json"
PASSES = 3
TEMPERATURE = 0.1
GRID_P_LIM = (3e9, 6e9, 9e9, 12e9)
GRID_P_RES = (1e9, 3e9, 6e9, 9e9)  # p_res <= p_lim kept: 13 points (the thesis ran a dozen)
SYNTHETIC = {"p_lim": 10e9, "p_res": 4.5e9}  # the round trip's truth
SMOOTH_WIDTH = 0.25  # smooth deactivation's width, in units of l_de = d_m
SEEDS = (2, 3)  # the other microstructures of the p_res fit (the scene's own is seed 1)
FD_STEP = 0.03  # central differences in the fit's coordinates (3 % of the parameters)


def _load():
    return json.loads(JSON.read_text()) if JSON.exists() else {}


def _store(key, value):
    data = _load()
    data[key] = value
    data.setdefault("meta", {}).update(
        machine=platform.processor() or platform.machine(), python=platform.python_version(),
        date=datetime.date.today().isoformat())
    JSON.write_text(json.dumps(data, indent=1))


def _objective(block=200, passes=PASSES, exact=False, names=("p_lim", "p_res"), smooth=None,
               seed=None, **scratch):
    """The calibration scene's scratch as a function of log-parameters: relaxed without
    deactivation (the differentiable model), or with ``exact=True`` the thesis's model (exact
    laws, deactivation at ``scratch["deactivation"]`` d_m, default 1); ``seed``: another
    microstructure of the same statistics (default: the scene's)."""
    import equinox as eqx

    import jaxwear as jw
    from jaxwear._meso.engine.scene import CALIBRATION_SCRATCH, build_scene, load_scene
    from jaxwear._meso.engine.scratch_fit import scratch_objective
    from jaxwear._meso.engine.state import initial_state

    sc = {k: dict(v) for k, v in CALIBRATION_SCRATCH.items()}
    sc["scratch"].update(passes=passes, deactivation=0.0 if not (exact or smooth) else 1.0)
    sc["scratch"].update(scratch)
    if seed is not None:
        sc["scene"] = {**sc.get("scene", {}), "seed": seed}
    micro, _, model, info = build_scene(load_scene(sc))
    if not exact:
        model = eqx.tree_at(lambda m: m.relaxation, model, jw.SmoothRelaxation(TEMPERATURE))
    if smooth:
        from jaxwear._meso.engine.scratch_fit import smooth_deactivation

        model = smooth_deactivation(model, smooth * float(model.ejection_length))
    return scratch_objective(model, initial_state(model), passes, names, block=block)


def _targets():
    import jaxwear as jw
    from jaxwear._calibration.data import SCRATCH_NOISE

    h = jw.load_scratch_series()["residual_depth"][:PASSES]
    wear = h[1:] - h[0]
    sigma = SCRATCH_NOISE * np.sqrt(h[1:] ** 2 + h[0] ** 2)
    return wear, sigma


def costs():
    """CPU of a forward run, of a forward-mode Jacobian (2 tangents) and of a reverse-mode
    gradient of the cost; the reverse pass's compiled temporary memory at 1x and 2x the steps."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    obj = _objective()
    q = jnp.zeros(2)
    f = eqx.filter_jit(lambda q: obj(q)[0])
    J = eqx.filter_jit(jax.jacfwd(lambda q: obj(q)[0]))
    g = eqx.filter_jit(jax.grad(lambda q: jnp.sum(obj(q)[0] ** 2)))
    out = {"n_grains": int(obj.model.n_matrix), "steps": obj.steps, "block": obj.block}
    for name, fn in (("forward", f), ("tangent", J), ("reverse", g)):
        t0 = time.process_time()
        jax.block_until_ready(fn(q))
        first = time.process_time() - t0
        t0 = time.process_time()
        jax.block_until_ready(fn(q))
        out[name] = time.process_time() - t0
        out[f"{name}_compile"] = first - out[name]
        print(name, out[name], flush=True)
    # memory of the reverse pass against the steps: one state a block + one block's residuals
    mem = {}
    for nb in (obj.n_blocks // 2, obj.n_blocks):
        o = type(obj)(
            model=obj.model, state=obj.state, x0=obj.x0, names=obj.names,
            windows=tuple((min(a, nb * obj.block - 1), min(b, nb * obj.block))
                          for a, b in obj.windows), n_blocks=nb, block=obj.block)
        gr = jax.jit(jax.grad(lambda q, o=o: jnp.sum(o(q)[0] ** 2)))
        ma = gr.lower(q).compile().memory_analysis()
        mem[str(nb * obj.block)] = int(ma.temp_size_in_bytes) if ma is not None else None
        mf = jax.jit(jax.jacfwd(lambda q, o=o: o(q)[0])).lower(q).compile().memory_analysis()
        mem[f"{nb * obj.block}_tangent"] = int(mf.temp_size_in_bytes) if mf is not None else None
    out["temp_bytes"] = mem
    _store("costs", out)
    print(out, flush=True)


def _run_points(obj, points):
    import equinox as eqx
    import jax.numpy as jnp

    f = eqx.filter_jit(lambda q: obj(q))
    x0 = np.asarray(obj.x0)
    rows = []
    for p_lim, p_res in points:
        q = jnp.log(jnp.asarray([p_lim, p_res]) / x0)
        t0 = time.process_time()
        w, mu = (np.asarray(a) for a in f(q))
        rows.append({"p_lim": p_lim, "p_res": p_res, "wear": w.tolist(), "friction": mu.tolist(),
                     "cpu": time.process_time() - t0})
        print(rows[-1], flush=True)
    return rows


def _bilinear(rows, k):
    """The thesis's regression (C.27/C.28): h = a0 + a1 p_lim + a2 p_res + a3 p_lim p_res (GPa,
    um); coefficients and their standard errors."""
    P = np.asarray([[r["p_lim"] / 1e9, r["p_res"] / 1e9] for r in rows])
    y = np.asarray([r["wear"][k] * 1e6 for r in rows])
    A = np.c_[np.ones(len(P)), P[:, 0], P[:, 1], P[:, 0] * P[:, 1]]
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - A @ c
    dof = len(y) - 4
    s2 = float(res @ res) / dof if dof > 0 else np.nan
    cov = s2 * np.linalg.inv(A.T @ A)
    return c, np.sqrt(np.diag(cov)), float(np.sqrt(np.mean(res**2)))


def grid(exact=False):
    """The thesis's method: a grid of runs, the regressions C.27/C.28, the (p_lim, p_res) that
    minimises their misfit to the experiment, and a run there; on the differentiable model, or
    with ``exact`` on the thesis's (exact laws, deactivation at d_m)."""
    obj = _objective(exact=exact)
    pts = [(a, b) for a in GRID_P_LIM for b in GRID_P_RES if b <= a]
    rows = _run_points(obj, pts)
    wear, sigma = _targets()
    regs = [_bilinear(rows, k) for k in range(PASSES - 1)]
    # the regressions' optimum over the grid's box (a fine search: the surfaces are bilinear)
    A, B = np.meshgrid(np.linspace(min(GRID_P_LIM), max(GRID_P_LIM), 301) / 1e9,
                       np.linspace(min(GRID_P_RES), max(GRID_P_RES), 301) / 1e9)
    mis = sum(((c[0] + c[1] * A + c[2] * B + c[3] * A * B) - wear[k] * 1e6) ** 2
              / (sigma[k] * 1e6) ** 2 for k, (c, _, _) in enumerate(regs))
    i = np.unravel_index(np.argmin(mis), mis.shape)
    best = (float(A[i]) * 1e9, float(B[i]) * 1e9)
    check = _run_points(obj, [best])[0]
    _store("grid_exact" if exact else "grid", {"rows": rows, "regressions": [
        {"coef": c.tolist(), "stderr": e.tolist(), "rms_um": r} for c, e, r in regs],
        "best": {"p_lim": best[0], "p_res": best[1]}, "check": check,
        "target": wear.tolist(), "sigma": sigma.tolist(), "n_runs": len(rows) + 1})


def sensitivities():
    """Fig. C-39/C-40 on the thesis's model: wear depths and friction against the indenter's
    cohesion Gamma and the deactivation length l_de, at Tab. C-9's strengths."""
    import jax.numpy as jnp

    rows = []
    for gamma in (2.25e9, 4.5e9, 9e9):
        obj = _objective(exact=True, names=("cohesion",))
        r = _run_points_q(obj, [jnp.log(jnp.asarray([gamma]) / obj.x0)])[0]
        rows.append({"what": "cohesion", "value": gamma, **r})
    for l_de in (0.5, 2.0):
        obj = _objective(exact=True, deactivation=l_de)
        r = _run_points_q(obj, [jnp.zeros(2)])[0]
        rows.append({"what": "deactivation", "value": l_de, **r})
    _store("sensitivities", {"rows": rows})


def cliff():
    """The thesis's model at p_lim = 9 GPa across the p_res where the wear jumps (1-3 GPa)."""
    obj = _objective(exact=True)
    rows = _run_points(obj, [(9e9, x) for x in (1.5e9, 2e9, 2.5e9)])
    _store("cliff", {"rows": rows})


def _run_points_q(obj, qs):
    import equinox as eqx

    f = eqx.filter_jit(lambda q: obj(q))
    out = []
    for q in qs:
        t0 = time.process_time()
        w, mu = (np.asarray(a) for a in f(q))
        out.append({"wear": w.tolist(), "friction": mu.tolist(), "cpu": time.process_time() - t0})
        print(out[-1], flush=True)
    return out


def _fit_entry(fit, obj):
    return {
        "params": fit.params, "stderr": fit.stderr,
        "correlation": None if fit.correlation is None else fit.correlation.tolist(),
        "wear": fit.wear.tolist(), "target": fit.target_wear.tolist(),
        "residual": fit.residual.tolist(), "cost": fit.cost,
        "gradient_check": fit.gradient_check, "history": fit.history,
        "n_forward": fit.n_forward, "n_tangent": fit.n_tangent, "n_reverse": fit.n_reverse,
        "seconds": fit.seconds, "converged": fit.converged, "message": fit.message,
        "start": dict(zip(obj.names, np.asarray(obj.x0).tolist(), strict=True)),
    }


def fit(jacobian="forward", smooth=None):
    """Levenberg-Marquardt to the experiment with the given Jacobian ("forward": forward-mode
    differentiation through the scratch; "central": central differences of step FD_STEP)."""
    from jaxwear._meso.engine.scratch_fit import fit_scratch_czm

    obj = _objective(smooth=smooth)
    wear, sigma = _targets()
    t0 = time.time()
    res = fit_scratch_czm(obj, wear, sigma=sigma, max_steps=12, jacobian=jacobian,
                          fd_step=FD_STEP,
                          progress=lambda k, p, c: print(k, p, c, flush=True))
    e = _fit_entry(res, obj)
    e["wall"] = time.time() - t0
    e["jacobian"] = jacobian
    e["smooth_deactivation"] = smooth
    _store(f"fit_{jacobian}" + ("_smooth" if smooth else ""), e)
    print(e, flush=True)


def fit_p_res(p_lim=9e9, jacobian="forward", seed=None):
    """p_res alone at p_lim = 9 GPa (the thesis's calibrated p_lim; the weakly identified one
    held) on the differentiable model with the smooth deactivation, from 6 GPa; ``seed``:
    another microstructure (the calibrated value's scatter over microstructures)."""
    import equinox as eqx
    import jax.numpy as jnp

    from jaxwear._meso.engine.scratch_fit import fit_scratch_czm

    obj = _objective(smooth=SMOOTH_WIDTH, names=("p_res",), seed=seed)
    obj = eqx.tree_at(lambda o: o.model.laws.bond.p_lim, obj, jnp.asarray(p_lim))
    wear, sigma = _targets()
    t0 = time.time()
    res = fit_scratch_czm(obj, wear, sigma=sigma, max_steps=12, jacobian=jacobian,
                          fd_step=FD_STEP, progress=lambda k, p, c: print(k, p, c, flush=True))
    e = _fit_entry(res, obj)
    e["wall"] = time.time() - t0
    e["p_lim"] = p_lim
    e["jacobian"] = jacobian
    e["smooth_deactivation"] = SMOOTH_WIDTH
    e["seed"] = seed
    _store("fit_p_res_smooth" + ("_central" if jacobian == "central" else "")
           + ("" if seed is None else f"_seed{seed}"), e)
    print(e, flush=True)


def roundtrip():
    """Depths made by the model at SYNTHETIC, fitted from Tab. C-9's (12, 6) GPa, on the model
    of the calibration (relaxed laws, smooth deactivation) with central differences."""
    import jax.numpy as jnp

    from jaxwear._meso.engine.scratch_fit import fit_scratch_czm

    obj = _objective(smooth=SMOOTH_WIDTH)
    q = jnp.log(jnp.asarray([SYNTHETIC["p_lim"], SYNTHETIC["p_res"]]) / obj.x0)
    w = np.asarray(obj(q)[0])
    res = fit_scratch_czm(obj, w, sigma=None, max_steps=12, jacobian="central", fd_step=FD_STEP,
                          progress=lambda k, p, c: print(k, p, c, flush=True))
    e = _fit_entry(res, obj)
    e["truth"] = SYNTHETIC
    e["smooth_deactivation"] = SMOOTH_WIDTH
    e["truth_wear"] = w.tolist()
    _store("roundtrip", e)
    print(e, flush=True)


def report():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = _load()
    L = ["# The cohesive law calibrated against the multi-pass scratch", "",
         "Generated by `benchmarks/bench_meso_scratch_fit.py` "
         f"({d.get('meta', {}).get('date', '?')}, {d.get('meta', {}).get('machine', '?')}, "
         "one thread; CPU seconds). Scene: `CALIBRATION_SCRATCH` (the thesis's scratch on a "
         "40 x 10 um matrix, nodes every 0.5 um), 3 passes, "
         f"`SmoothRelaxation({TEMPERATURE})`, no deactivation. Targets: the experiment's "
         "h_r,s - h_r,1 of passes 2 and 3 (C.26), sigma from the series' noise.", ""]
    c = d.get("costs")
    if c:
        L += ["## Cost of one scratch and of its derivatives", "",
              f"{c['n_grains']} grains, {c['steps']} steps (3 passes), blocks of {c['block']}.",
              "", "| run | CPU s | / forward | compile s |", "|---|---:|---:|---:|"]
        for k in ("forward", "tangent", "reverse"):
            L.append(f"| {k} | {c[k]:.1f} | {c[k] / c['forward']:.2f} | "
                     f"{c[k + '_compile']:.1f} |")
        m = c.get("temp_bytes", {})
        L += ["", "Compiled temporary memory (bytes) against the steps: " + ", ".join(
            f"{k}: {v}" for k, v in m.items()), ""]
    for gkey, gtitle in (("grid_exact", "the thesis's model: exact laws, deactivation at d_m"),
                         ("grid", "the differentiable model: relaxed, no deactivation")):
        gr = d.get(gkey)
        if not gr:
            continue
        L += [f"## The thesis's method, grid + multiple regression (C.27, C.28), on {gtitle}",
              "", "| p_lim GPa | p_res GPa | h2 - h1 um | h3 - h1 um | friction 1, 2, 3 | CPU s |",
              "|---:|---:|---:|---:|---|---:|"]
        rows = gr["rows"] + (d.get("cliff", {}).get("rows", []) if gkey == "grid_exact" else [])
        for r in sorted(rows, key=lambda r: (r["p_lim"], r["p_res"])):
            L.append(f"| {r['p_lim'] / 1e9:g} | {r['p_res'] / 1e9:g} | {r['wear'][0] * 1e6:.4f} | "
                     f"{r['wear'][1] * 1e6:.4f} | "
                     + ", ".join(f"{x:.3f}" for x in r["friction"]) + f" | {r['cpu']:.1f} |")
        L += ["", "| regression (um, GPa) | a0 | a1 (p_lim) | a2 (p_res) | a3 (p_lim p_res) | "
              "rms of the fit (um) |", "|---|---:|---:|---:|---:|---:|"]
        for k, rg in enumerate(gr["regressions"]):
            L.append(f"| h{k + 2} - h1 (jaxwear) | " + " | ".join(
                f"{a:.4g} ± {e:.2g}" for a, e in zip(rg["coef"], rg["stderr"], strict=True))
                + f" | {rg['rms_um']:.3g} |")
        L.append("| h2 - h1 (Tab. C-13) | 0.682 ± 0.043 | 0.0140 ± 0.0016 | -0.017 ± 0.0057 | "
                 "-0.003 ± 0.0002 | |")
        L.append("| h3 - h1 (Tab. C-13) | 19.277 ± 2.66 | -0.417 ± 0.103 | -2.098 ± 0.348 | "
                 "0.046 ± 0.013 | |")
        b_, ck = gr["best"], gr["check"]
        L += ["", f"Regression optimum in the grid's box: p_lim = {b_['p_lim'] / 1e9:.3f} GPa, "
              f"p_res = {b_['p_res'] / 1e9:.3f} GPa; a run there gives h2 - h1 = "
              f"{ck['wear'][0] * 1e6:.4f} um, h3 - h1 = {ck['wear'][1] * 1e6:.4f} um against "
              f"the experiment's {gr['target'][0] * 1e6:.4f}, {gr['target'][1] * 1e6:.4f} um "
              f"({gr['n_runs']} scratch runs).", ""]
    sn = d.get("sensitivities")
    if sn:
        L += ["## Sensitivities on the thesis's model (Fig. C-39, C-40), Tab. C-9 strengths", "",
              "| parameter | value | h2 - h1 um | h3 - h1 um | friction 1, 2, 3 |",
              "|---|---:|---:|---:|---|"]
        for r in sn["rows"]:
            v = f"{r['value'] / 1e9:g} GPa" if r["what"] == "cohesion" else f"{r['value']:g} d_m"
            L.append(f"| {r['what']} | {v} | {r['wear'][0] * 1e6:.4f} | {r['wear'][1] * 1e6:.4f} "
                     "| " + ", ".join(f"{x:.3f}" for x in r["friction"]) + " |")
        L.append("")
    for key, title in (("fit_forward", "Levenberg-Marquardt to the experiment, forward-mode "
                        "Jacobian, no deactivation"),
                       ("fit_forward_smooth", "Levenberg-Marquardt to the experiment, p_lim and "
                        "p_res, forward-mode Jacobian, smooth deactivation"),
                       ("fit_central_smooth", "Levenberg-Marquardt to the experiment, p_lim "
                        "and p_res, central differences, smooth deactivation"),
                       ("fit_p_res_smooth", "Levenberg-Marquardt to the experiment, p_res at "
                        "p_lim = 9 GPa, forward-mode Jacobian, smooth deactivation"),
                       ("fit_p_res_smooth_central", "Levenberg-Marquardt to the experiment, "
                        "p_res at p_lim = 9 GPa, central differences, smooth deactivation"),
                       *((f"fit_p_res_smooth_central_seed{k}", "The same fit on microstructure "
                          f"seed {k}") for k in SEEDS),
                       ("roundtrip", "Round trip from synthetic depths (central differences, "
                        "smooth deactivation)")):
        f = d.get(key)
        if not f:
            continue
        L += [f"## {title}", ""]
        if key == "roundtrip":
            L.append(f"Truth: p_lim = {f['truth']['p_lim'] / 1e9:g} GPa, p_res = "
                     f"{f['truth']['p_res'] / 1e9:g} GPa (wear "
                     + ", ".join(f"{x * 1e6:.4f}" for x in f["truth_wear"]) + " um).")
        se = f["stderr"]
        L.append("Start (Tab. C-9): " + ", ".join(
            f"{k} = {v / 1e9:g} GPa" for k, v in f["start"].items()) + "; result: " + ", ".join(
            f"{k} = {v / 1e9:.4f} GPa" + ("" if se.get(k) is None else
                                         f" ± {se[k] / 1e9:.2g}")
            for k, v in f["params"].items()) + f" ({f['message']}; converged: {f['converged']}).")
        L.append("Wear depths at the fit: " + ", ".join(f"{x * 1e6:.4f}" for x in f["wear"])
                 + " um against " + ", ".join(f"{x * 1e6:.4f}" for x in f["target"]) + " um.")
        L.append(f"Scratch runs: {f['n_forward']} forward, {f['n_tangent']} with 2 tangents; "
                 "CPU s: " + ", ".join(f"{k} {v:.0f}" for k, v in f["seconds"].items()) + ".")
        gc = f.get("gradient_check")
        if gc:
            L.append(f"Jacobian at the fit against central differences (relative step "
                     f"{gc['step']:g}): AD {np.asarray(gc['ad']).tolist()} vs FD "
                     f"{np.asarray(gc['fd']).tolist()} (m per unit log p); max relative error "
                     "per column " + ", ".join(f"{k} {v:.2g}"
                                               for k, v in gc["max_rel_error"].items()) + ".")
        L.append("")
    seeds = ["fit_p_res_smooth_central"] + [f"fit_p_res_smooth_central_seed{k}" for k in SEEDS]
    if all(k in d for k in seeds):
        import scipy.stats

        p = np.array([d[k]["params"]["p_res"] for k in seeds])
        half = scipy.stats.t.ppf(0.975, p.size - 1) * p.std(ddof=1) / math.sqrt(p.size)
        L += ["## p_res over microstructures", "",
              f"Seeds 1 (the scene's), {', '.join(str(k) for k in SEEDS)}: p_res = "
              + ", ".join(f"{x / 1e9:.3f}" for x in p) + f" GPa; mean {p.mean() / 1e9:.3f} GPa, "
              f"standard deviation {p.std(ddof=1) / 1e9:.3f} GPa, 95 % interval (Student t, "
              f"n = {p.size}) [{(p.mean() - half) / 1e9:.3f}, {(p.mean() + half) / 1e9:.3f}] GPa "
              "(thesis, Tab. C-13: 8.5 GPa). Shipped in jaxwear/data/scratch_czm_calibration.json "
              "(mode ship).", ""]
    (OUT / "meso_scratch_fit.md").write_text("\n".join(L) + "\n")
    gr = d.get("grid_exact")
    if gr:
        gr = {**gr, "rows": gr["rows"] + d.get("cliff", {}).get("rows", [])}
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        for k in range(PASSES - 1):
            for a in GRID_P_LIM:
                rr = sorted([r for r in gr["rows"] if r["p_lim"] == a], key=lambda r: r["p_res"])
                ax[k].plot([r["p_res"] / 1e9 for r in rr], [r["wear"][k] * 1e6 for r in rr],
                           "o-", label=f"p_lim = {a / 1e9:g} GPa")
            ax[k].axhline(gr["target"][k] * 1e6, color="k", ls="--", label="experiment")
            ck, bb = gr["check"], gr["best"]
            ax[k].plot(bb["p_res"] / 1e9, ck["wear"][k] * 1e6, "*", ms=14, color="r",
                       label=f"run at the regression's optimum (p_lim {bb['p_lim'] / 1e9:.2f} GPa)")
            ax[k].set(xlabel="p_res (GPa)", ylabel=f"h{k + 2} - h1 (um)", yscale="log",
                      title=f"wear depth after pass {k + 2} (exact laws, deactivation d_m)")
            ax[k].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(OUT / "meso_scratch_fit.png", dpi=110)
        plt.close(fig)
    print((OUT / "meso_scratch_fit.md").read_text())


def ship():
    """The p_res fits on the three microstructures and the thesis's method beside them, into
    ``jaxwear/data/scratch_czm_calibration.json`` (drawn by the report's section 8)."""
    import scipy.stats

    from jaxwear._meso.engine.scene import CALIBRATION_SCRATCH, load_scene, scene_digest

    data = _load()
    keys = ["fit_p_res_smooth_central"] + [f"fit_p_res_smooth_central_seed{k}" for k in SEEDS]
    missing = [k for k in keys if k not in data]
    if missing:
        raise SystemExit(f"ship: run the fits first ({', '.join(missing)} missing)")
    fits = []
    for key in keys:
        e = data[key]
        seed = e.get("seed") or int(CALIBRATION_SCRATCH.get("scene", {}).get("seed", 1))
        sc = {k: dict(v) for k, v in CALIBRATION_SCRATCH.items()}
        sc["scratch"].update(passes=PASSES, deactivation=1.0)
        sc["scene"] = {"seed": seed}
        if not e["converged"]:
            raise SystemExit(f"ship: {key} did not converge ({e['message']})")
        fits.append({
            "seed": seed, "p_res": e["params"]["p_res"], "stderr": e["stderr"]["p_res"],
            "wear_m": e["wear"], "residual_sigma": e["residual"],
            "runs": e["n_forward"] + e["n_tangent"] + e["n_reverse"],
            "cpu_s": sum(e["seconds"].values()), "message": e["message"],
            "scene_digest": scene_digest(load_scene(sc)),
        })
    p = np.array([f["p_res"] for f in fits])
    half = scipy.stats.t.ppf(0.975, p.size - 1) * p.std(ddof=1) / math.sqrt(p.size)
    g = data["grid_exact"]
    at9 = [r for r in g["rows"] if r["p_lim"] == 9e9] + data["cliff"]["rows"]
    at9 = sorted(at9, key=lambda r: r["p_res"])
    wear, sigma = _targets()
    out = {
        "description": "p_res of the CZM fitted to the experimental scratch's wear depths "
        "(C.26, passes 2-3) at p_lim = 9 GPa on jaxwear's calibration scene, three "
        "microstructures; beside it the thesis's method (grid + C.27/C.28) on the exact model",
        "produced_by": "python benchmarks/bench_meso_scratch_fit.py fit_p_res_central; "
        "fit_p_res_seeds; ship",
        "scene": "CALIBRATION_SCRATCH", "passes": PASSES, "p_lim": 9e9,
        "temperature": TEMPERATURE, "deactivation_d_m": 1.0,
        "deactivation_width": SMOOTH_WIDTH, "fd_step": FD_STEP, "skip_first": 0.3,
        "target_wear_m": wear.tolist(), "sigma_m": sigma.tolist(),
        "fits": fits,
        "seeds": {"n": int(p.size), "p_res_mean": float(p.mean()),
                  "p_res_std": float(p.std(ddof=1)),
                  "p_res_interval": [float(p.mean() - half), float(p.mean() + half)]},
        "grid": {"p_lim": g["best"]["p_lim"], "p_res": g["best"]["p_res"],
                 "wear_m": g["check"]["wear"], "runs": g["n_runs"],
                 "cpu_s": sum(r["cpu"] for r in g["rows"]) + g["check"]["cpu"],
                 "cliff": {"p_lim": 9e9, "p_res": [r["p_res"] for r in at9],
                           "wear_m": [r["wear"] for r in at9]}},
        "date": datetime.date.today().isoformat(),
    }
    path = Path(__file__).resolve().parent.parent / "jaxwear" / "data" / (
        "scratch_czm_calibration.json")
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out["seeds"]), path)


def main():
    import jaxwear  # noqa: F401  (x64)

    what = sys.argv[1] if len(sys.argv) > 1 else "report"
    {"costs": costs, "grid": grid, "grid_exact": lambda: grid(True), "sens": sensitivities,
     "cliff": cliff, "fit": fit, "fit_smooth": lambda: fit(smooth=SMOOTH_WIDTH),
     "fit_central": lambda: fit("central"),
     "fit_central_smooth": lambda: fit("central", smooth=SMOOTH_WIDTH), "fit_p_res": fit_p_res,
     "fit_p_res_central": lambda: fit_p_res(jacobian="central"),
     "fit_p_res_seeds": lambda: [fit_p_res(jacobian="central", seed=k) for k in SEEDS],
     "roundtrip": roundtrip, "ship": ship, "report": report}[what]()


if __name__ == "__main__":
    main()

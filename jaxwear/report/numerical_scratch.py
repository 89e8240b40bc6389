"""Section 8: the numerical micro-scratch (C.3) and the cohesive law calibrated against the
experimental scratch (Tab. C-13)."""

from __future__ import annotations

import json
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxwear as jw  # noqa: E402

from ._document import _Report

#: the shipped calibration of p_res against the experimental scratch on three microstructures:
#: ``python benchmarks/bench_meso_scratch_fit.py fit_p_res_central``, then ``fit_p_res_seeds``
#: and ``ship`` (three Levenberg-Marquardt fits of ~25 scratches each, ~40 CPU-minutes; the
#: report draws the result and re-runs the first microstructure's scratch at it)
CALIBRATION_FILE = "scratch_czm_calibration.json"
#: the thesis's calibrated strengths (Tab. C-13) and its residuals on h2 - h1, h3 - h1 (m)
_THESIS = {"p_lim": 9e9, "p_res": 8.5e9, "errors": (0.2e-6, 0.002e-6)}


def _calibration() -> dict:
    from .._calibration.data import data_dir

    return json.loads((data_dir() / CALIBRATION_FILE).read_text())


def _scratch_compute(rep: _Report) -> dict:
    """The calibration scene's scratch at the shipped calibration (its first microstructure),
    on the fit's model (relaxed laws, smooth deactivation). Pure JAX and host numbers, no
    figure: safe off the main thread (``jaxwear.report.BACKGROUND``)."""
    import equinox as eqx

    from .._meso.engine.scene import CALIBRATION_SCRATCH, build_scene, load_scene, scene_digest
    from .._meso.engine.scratch import scratch_run
    from .._meso.engine.scratch_fit import smooth_deactivation, with_scratch_parameters
    from .._meso.engine.state import initial_state

    cal = _calibration()
    fit = cal["fits"][0]
    values = {k: dict(v) for k, v in CALIBRATION_SCRATCH.items()}
    values["scratch"].update(passes=cal["passes"], deactivation=cal["deactivation_d_m"])
    values["scene"] = {"seed": fit["seed"]}
    cfg = load_scene(values)
    if scene_digest(cfg) != fit["scene_digest"]:
        raise RuntimeError(
            f"{CALIBRATION_FILE}: its scene (digest {fit['scene_digest'][:12]}) is not the "
            f"calibration scene jaxwear builds now ({scene_digest(cfg)[:12]}): run the "
            "calibration again (benchmarks/bench_meso_scratch_fit.py)")
    micro, _, model, _ = build_scene(cfg)
    model = eqx.tree_at(lambda m: m.relaxation, model, jw.SmoothRelaxation(cal["temperature"]))
    model = smooth_deactivation(model, cal["deactivation_width"] * float(model.ejection_length))
    model = with_scratch_parameters(model, p_lim=cal["p_lim"], p_res=fit["p_res"])
    sc, m = cfg["scratch"], cfg["matrix"]
    run = scratch_run(model, initial_state(model), int(cal["passes"]),
                      density=m["density"] * cfg["numerics"]["mass_scale"],
                      record_every=int(sc["record_every"]), skip_first=sc["skip_first"])
    return dict(cal=cal, micro=micro, model=model, run=run)


def _law_wear_depths(params: dict, passes: int) -> np.ndarray:
    """h_r,s - h_r,1 (m), s = 2..passes, of the hardening law B.7 fitted in section 2 (B.4/B.6
    inverted at the experiment's load and radius)."""
    from .._calibration.data import SCRATCH_LOAD, SCRATCH_RADIUS
    from .._calibration.scratch import residual_depth_from_hardness

    n = np.arange(1, passes + 1, dtype=float)
    H = np.asarray(jw.hardening_law(params, n))
    h = np.asarray(residual_depth_from_hardness(SCRATCH_LOAD, H, SCRATCH_RADIUS))
    return h[1:] - h[0]


def _section_numerical_scratch(rep: _Report) -> None:
    from .._meso.engine import scratch as scr

    pending = getattr(rep, "background", {}).get("numerical scratch")
    data = pending.result() if pending is not None else _scratch_compute(rep)
    cal, run, micro, model = data["cal"], data["run"], data["micro"], data["model"]
    fits = cal["fits"]
    target = np.asarray(cal["target_wear_m"])
    sigma = np.asarray(cal["sigma_m"])
    passes = int(cal["passes"])
    fitted = rep.results.get("scratch", {}).get("params")
    law = _law_wear_depths(fitted, passes) if fitted else None
    rep.md(
        "## 8. Numerical scratch and the cohesive law calibrated against it (C.3, Tab. C-13)",
        "",
        f"The thesis's scratch (C.3.2: rigid indenter R_s = 100 um under the 2D Hertz load of "
        f"section 2, {float(model.pressure) * float(model.length):.3g} N/m; purely cohesive "
        f"contact, Gamma = {float(model.indenter_law.gamma) / 1e9:.3g} GPa; the CZM with "
        f"residual cohesion p_res; {passes} passes in one direction at "
        f"{float(model.velocity):.0f} m/s) on jaxwear's calibration scene: a "
        f"{micro.length * 1e6:.0f} x {micro.thickness * 1e6:.0f} um matrix of "
        f"{model.n_matrix} grains over the base, nodes every 0.5 um, time step "
        f"{float(model.dt):.3g} s, {run.steps} steps for {passes} passes "
        "(docs/numerical_scratch.md). "
        "The experiment's wear depths are h_r,s - h_r,1 (C.26) of the residual-depth series of "
        "section 2: "
        + ", ".join(f"h{k + 2} - h1 = {target[k] * 1e6:.3f} um ± {sigma[k] * 1e9:.1f} nm"
                    for k in range(target.size))
        + (" (the series' noise); the hardening law fitted there gives "
           + ", ".join(f"{x * 1e6:.3f} um" for x in law) if law is not None else "")
        + ".",
        "",
        f"**Calibration.** p_res is fitted at p_lim = {cal['p_lim'] / 1e9:g} GPa (the thesis's "
        "calibrated p_lim; the scratch identifies p_lim weakly) by Levenberg–Marquardt on the "
        f"differentiable scratch (contact laws relaxed at T = {cal['temperature']:g}, a grain's "
        f"forces faded over {cal['deactivation_width']:g} l_de around its deactivation), "
        f"Jacobian by central differences of {cal['fd_step'] * 100:g} % (at the wear cliff the "
        "pathwise derivative of one run is not the slope of the runs, docs/numerical_scratch.md)"
        f", on {len(fits)} microstructures of the same statistics (seeds "
        + ", ".join(str(f["seed"]) for f in fits) + "):",
        "",
    )
    rows = [["experiment (C.26)", "", "", *(f"{x * 1e6:.3f}" for x in target), "", ""]]
    rows.append(["thesis, grid + regression (Tab. C-13)", f"{_THESIS['p_lim'] / 1e9:g}",
                 f"{_THESIS['p_res'] / 1e9:g}",
                 *(f"error {e * 1e6:g}" for e in _THESIS["errors"]), "a grid", ""])
    g = cal.get("grid")
    if g:
        rows.append(["jaxwear, the thesis's method (exact laws, grid + C.27/C.28)",
                     f"{g['p_lim'] / 1e9:.3g}", f"{g['p_res'] / 1e9:.3g}",
                     *(f"{x * 1e6:.3f}" for x in g["wear_m"]), f"{g['runs']}",
                     f"{g['cpu_s']:.0f}"])
    for f in fits:
        rows.append([f"jaxwear, gradient fit, seed {f['seed']}", f"{cal['p_lim'] / 1e9:g} (held)",
                     f"{f['p_res'] / 1e9:.3f}", *(f"{x * 1e6:.3f}" for x in f["wear_m"]),
                     f"{f['runs']}", f"{f['cpu_s']:.0f}"])
    s = cal.get("seeds")
    if s:
        rows.append([f"jaxwear, over the {s['n']} microstructures (95 %, Student t)", "",
                     f"{s['p_res_mean'] / 1e9:.3f} [{s['p_res_interval'][0] / 1e9:.3f}, "
                     f"{s['p_res_interval'][1] / 1e9:.3f}]", "", "", "", ""])
    rep.table(["", "p_lim (GPa)", "p_res (GPa)", "h2 - h1 (um)", "h3 - h1 (um)",
               "scratch runs", "CPU s"], rows)
    one = run.passes
    ratio = target / np.asarray(g["wear_m"]) if g else None
    wear_run = np.array([q.wear_depth for q in one[1:]])
    dev = np.max(np.abs(wear_run - np.asarray(fits[0]["wear_m"]))) if wear_run.size else math.nan
    rep.md(
        "The fit's own standard error of p_res (from the Jacobian and the data's sigmas) is "
        + ", ".join(f"{f['stderr'] / 1e6:.2g} MPa" for f in fits)
        + ": the wear is a cliff in p_res (a few per cent of p_res take it from a fraction of a "
        "micrometre to micrometres) and the fit sits on its face, so the cliff's place is well "
        "fixed for one microstructure. The scatter between microstructures is the error that "
        "counts. "
        f"Re-run here at seed {fits[0]['seed']}'s p_res "
        f"({run.run_seconds + run.compile_seconds:.0f} s, compilation included; pass means "
        "over the records from "
        f"{int(cal['skip_first'] * 100)} % of pass 1 on): wear depths "
        + ", ".join(f"{x * 1e6:.3f}" for x in wear_run)
        + f" um against the fit's {', '.join(f'{x * 1e6:.3f}' for x in fits[0]['wear_m'])} um "
        f"(its windows of 200-step blocks; largest difference {dev * 1e9:.1f} nm); friction "
        + ", ".join(f"{q.mean_friction:.3f}" for q in one) + " for passes 1–"
        + f"{len(one)}. The thesis found p_res = 8.5 GPa on its 200 x 40 um scene with exact "
        "laws."
        + (" jaxwear's exact model, calibrated by the thesis's method on this scene, wears "
           f"{ratio.min():.0f}–{ratio.max():.0f} times less than the experiment at the "
           "regression's optimum: the bilinear regression cannot follow the cliff. Hence the "
           "calibration by a fit on the smooth model." if g else ""),
        "",
    )
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8), layout="constrained")
    L = micro.length
    p = np.floor(run.x / L - 1e-12).astype(int)
    for k in range(passes):
        sel = p == k
        axes[0].plot((run.x[sel] - k * L) * 1e6, run.depth[sel] * 1e6, lw=1,
                     label=f"pass {k + 1}")
    axes[0].invert_yaxis()
    axes[0].set(xlabel="x of the indenter within the pass (um)", ylabel="depth h_s (um)",
                title=f"seed {fits[0]['seed']} at p_res {fits[0]['p_res'] / 1e9:.3f} GPa")
    axes[0].legend(fontsize=8)
    idx = np.arange(2, passes + 1)
    w = 0.8 / (len(fits) + 1)
    axes[1].bar(idx - 0.4 + w / 2, target * 1e6, w, yerr=2 * sigma * 1e6, color="k",
                label="experiment (C.26)")
    for j, f in enumerate(fits):
        axes[1].bar(idx - 0.4 + (j + 1.5) * w, np.asarray(f["wear_m"]) * 1e6, w,
                    label=f"fit, seed {f['seed']} (p_res {f['p_res'] / 1e9:.2f} GPa)")
    axes[1].set(xlabel="pass", ylabel="wear depth h_s - h_1 (um)", xticks=idx,
                title="wear depths at the calibration")
    axes[1].legend(fontsize=7)
    if g and g.get("cliff"):
        c = g["cliff"]
        for k in range(target.size):
            axes[2].semilogy(np.asarray(c["p_res"]) / 1e9, np.asarray(c["wear_m"])[:, k] * 1e6,
                             "o-", color=f"C{k}", label=f"h{k + 2} - h1, exact model")
            axes[2].axhline(target[k] * 1e6, color=f"C{k}", ls="--", lw=0.8)
        axes[2].axvline(_THESIS["p_res"] / 1e9, color="0.5", ls=":", label="thesis p_res")
        axes[2].set(xlabel="p_res (GPa)", ylabel="wear depth (um)",
                    title=f"the cliff in p_res at p_lim {c['p_lim'] / 1e9:g} GPa "
                    "(dashed: experiment)")
        axes[2].legend(fontsize=7)
    else:
        axes[2].set_axis_off()
    rep.figure(fig, "numerical_scratch.png",
               "Numerical scratch at the calibrated p_res: depth along x per pass (as Fig. "
               "C-38), the wear depths of the fits on three microstructures against the "
               "experiment (error bars 2 sigma), and the exact model's wear against p_res (the "
               "cliff the thesis's regression misses)")
    path = rep.figures / "numerical_scratch_maps.png"
    scr.plot_scratch_maps(micro, model, run, str(path), depth=micro.thickness)
    rep.md("![Damage and von Mises stress after each pass](figures/numerical_scratch_maps.png)",
           "*Grain damage and von Mises stress after each pass at the calibration (as Fig. "
           "C-41)*", "")
    rep.results["numerical_scratch"] = {
        "p_lim": cal["p_lim"],
        "fits": [{k: f[k] for k in ("seed", "p_res", "stderr", "wear_m", "runs", "cpu_s")}
                 for f in fits],
        "seeds": s, "target_wear_m": target.tolist(), "sigma_m": sigma.tolist(),
        "law_wear_m": None if law is None else law.tolist(),
        "rerun": {"wear_m": wear_run.tolist(), "friction": [q.mean_friction for q in one],
                  "steps": run.steps, "seconds": run.run_seconds + run.compile_seconds},
        "thesis": _THESIS,
    }

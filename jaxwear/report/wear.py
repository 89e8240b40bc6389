"""Section 7: wear in time on the core-drill case (B.3–B.4, Tab. B-10, Fig. B-32 to B-36)."""

from __future__ import annotations

import json
import time

import diffrax as dfx
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxwear as jw  # noqa: E402
from jaxwear._macro.wear.transient import _worn_rms  # noqa: E402

from .._progress import wear_progress_meter
from ._document import _Report

_B = 187.5e-6  # b = L_D / 2 of Tab. B-4, m
_U2 = 2.67  # Tab. B-8 linear drilling speed, m/s
_T_POLISH, _T_END = 367.0, 761.0  # s, end of polishing and the last map of Fig. B-32 to B-35
THESIS = {"PWR": 0.04, "CWR": 0.017, "ratio": 2.35}  # Tab. B-10, model, um/m
EXPERIMENT = {"PWR": (0.043, 0.003), "CWR": (0.020, 0.002), "ratio": (2.11, 0.08)}  # Tab. B-10


# The transient's settings (benchmarks/results/wear_convergence.md, run time against error):
# the film to rtol 1e-7 (the step control cannot see below it), 2 Gauss points per face and 4
# per film part (16 stress solves a face instead of 36), the step control at rtol 1e-3 (at
# 1e-2 the printed reading's CWR is 1.7 % higher on 80^2, 1e-3 to 1e-4 moves it by 0.7 %; PWR
# moves by < 1e-4 from 1e-2 to 1e-4); the film's joint coupling makes the 761 s slurry
# transient on 80^2 ~10 s after compilation (27 s nested, the same rates to 3e-8).
FILM_SETTINGS = jw.NewtonSettings(rtol=1e-7, films="joint")
FILM_QUADRATURE = jw.FilmQuadrature(n_points=4)
N_QUAD = 2
STEP_RTOL, STEP_ATOL = 1e-3, 1e-8  # -, m of worn depth (RMS over the cells)


def _wear_grid(level: int, half: float = 8 * _B):
    """The graded grids of the convergence study (benchmarks/bench_wear.py): h_min 4 um / 2^k,
    growth 1 + 0.3 / 2^k, h_max half / 8 / 2^k (k = 0, 1, 2: 48^2, 80^2, 144^2)."""
    return jw.Grid.graded(-half, half, -half, half, h_min=4e-6 / 2**level,
                          growth=1 + 0.3 / 2**level, h_max=half / 8 / 2**level)


DEFAULT_LEVEL, CONVERGED_LEVEL = 1, 2
#: The limits of the headline rates (um/m; benchmarks/results/wear_convergence.md: Tab. B-2
#: slurry, p+, film rtol 1e-7, 2 x 8 points, continued exposure, the crater's bottom read on
#: the pyramid's border; exactly nested grids 10^2 to 160^2 in two grid maps, graded to the tip
#: and to the crater), each with its uncertainty (relative) and how it is known.
LIMITS = {
    "consistent/PWR": (0.003335237, 0.0019, "Richardson limit of the crater map's 40^2, 80^2, "
                       "160^2 (orders 2.1, 1.9); uncertainty: its 160^2's distance to it"),
    "printed/PWR": (0.03976517, 0.0010, "Richardson limit of the crater map's 40^2, 80^2, "
                    "160^2 (orders 2.5, 2.1); uncertainty: its 160^2's distance to it"),
    "consistent/CWR": (0.0007278982, 0.0013, "Richardson limit of the crater map's 40^2, 80^2, "
                       "160^2 (orders 2.2, 2.6); uncertainty: its 160^2's distance to it"),
    "printed/CWR": (0.01498192, 0.0036, "the mean of the four finest, tightest runs (80^2 at "
                    "step rtol 1e-3 and 1e-4, 144^2 and 160^2 at 1e-3: 0.01492-0.01503), the "
                    "step control's noise being of the grid error's size; uncertainty: half "
                    "their range"),
}
#: Each grid level's headline rates against those limits: the relative error of a run of that
#: level at the report's settings with Tab. B-2's rheology: 80^2, the report's own transient
#: with its saved times (benchmarks/results/wear_film_coupling.md: 13 and 10 steps); 144^2, the
#: study's ``report144_tip_continued_rtol0.001`` (its saved times differ: the steps land on
#: them, which moves the printed CWR by up to 0.8 % at rtol 1e-3, within the limit's spread).
#: The report's run has the fitted rheology of section 1 (within 2 % of Tab. B-2), so these
#: are the errors of the same grid on a nearly equal case.
GRID_ERRORS = {
    1: {"consistent/PWR": +0.00602, "consistent/CWR": +0.00759, "printed/PWR": +0.00538,
        "printed/CWR": +0.00412},
    2: {"consistent/PWR": +0.00139, "consistent/CWR": +0.00358, "printed/PWR": +0.00272,
        "printed/CWR": +0.00271},
}
#: the saved times, s: every ~95 s (the heights figure) and the end of polishing; the steps
#: land on them
SAVE_TIMES = np.sort(np.r_[np.linspace(0.0, _T_END, 9), _T_POLISH])
SOFT_P = 32  # the crater's soft maximum: the p-norm of the worn depth over its region


def _resolution(rep: _Report):
    """(fluid label, rheology, grid, cavitations) for --quick / default / --converged."""
    half = 8 * _B
    fit = rep.results.get("rheology", {}).get("sf32", {}).get("hb", {}).get("params")
    src = "fitted in section 1" if fit else "Tab. B-2"
    hb = fit or jw.TAB_B2[32]["hb"]
    slurry = jw.Papanastasiou(hb["tau_y"], hb["C"], hb["n"], 2.0)
    if getattr(rep, "quick", False):
        eta = float(jw.newtonian_equivalent_viscosity(slurry, 0.0, _U2, 80e-6))
        grid = jw.Grid.graded(-half, half, -half, half, h_min=8e-6, growth=1.4, h_max=half / 5,
                              multiple=8)
        return (f"Newtonian equivalent of the SF 32 % slurry (B.30, eta_N = {eta:.4f} Pa s; "
                "--quick)", jw.Newtonian(eta), grid, (jw.NoCavitation(),))
    label = f"SF 32 % slurry, HBP (tau_y, C, n {src}, m = 2 s)"
    if getattr(rep, "converged", False):
        return label, slurry, _wear_grid(CONVERGED_LEVEL), (jw.NoCavitation(),
                                                             jw.JFOCavitation())
    return label, slurry, _wear_grid(DEFAULT_LEVEL), (jw.NoCavitation(),)


def _wear_compute(rep: _Report) -> dict:
    """The section's numbers: its transients and every film field and measure it shows.

    Pure JAX work and host numbers, no figure: safe off the main thread, so the report can
    start it in the background as soon as section 1's fitted rheology is known (see
    ``jaxwear.report._run_sections``) and the wear transients overlap the film sections.
    """
    t_start = time.perf_counter()
    label, rheology, grid, cavitations = _resolution(rep)
    level = (None if getattr(rep, "quick", False) else
             CONVERGED_LEVEL if getattr(rep, "converged", False) else DEFAULT_LEVEL)
    problem = jw.ReynoldsProblem(grid, jw.thesis_gap(), rheology, 0.0, _U2, n_quad=N_QUAD)
    controller = dfx.PIDController(rtol=jnp.asarray(STEP_RTOL), atol=jnp.asarray(STEP_ATOL),
                                   norm=_worn_rms)
    save = SAVE_TIMES
    i_m = int(np.argmin(np.abs(save - _T_POLISH)))
    idx = [int(np.argmin(np.abs(save - t))) for t in (0.0, _T_POLISH, _T_END)]
    dists = (1.5 * _B, 2 * _B, 3 * _B, 4 * _B)
    runs = {}
    for cav in cavitations:
        for reading in ("consistent", "printed"):
            law = jw.MultiscaleWearLaw(attack_angle_law=reading)
            t0 = time.perf_counter()
            sol = jw.solve_wear(problem, law, _T_END, save_times=save, cavitation=cav,
                               settings=FILM_SETTINGS, quadrature=FILM_QUADRATURE,
                               stepsize_controller=controller,
                               progress_meter=wear_progress_meter())
            sol.worn.block_until_ready()
            wall = time.perf_counter() - t0
            # the fields are shown at 0 s for every run, at 367 and 761 s for the printed
            # NoCavitation run's maps (one compiled program for all)
            shown = idx if (cav.__class__.__name__, reading) == ("NoCavitation",
                                                                 "printed") else idx[:1]
            fields = {i: sol.fields(i) for i in shown}
            f0 = fields[idx[0]]
            cx, cy = jw.crater_location(grid, problem.gap, sol.worn, 0.0, _U2)
            runs[(type(cav).__name__, reading)] = dict(
                sol=sol, wall=wall, pwr=jw.crater_pwr(sol, _T_POLISH) * 1e6,
                pwr_line=sol.pwr(_T_POLISH) * 1e6, cwr=sol.cwr(_T_POLISH) * 1e6,
                pwr_soft=jw.crater_pwr(sol, _T_POLISH, p=SOFT_P) * 1e6,
                crater_xy=(float(cx[i_m]), float(cy[i_m])),
                crater_xy_all=(np.asarray(cx), np.asarray(cy)),
                sat=float(f0.saturated_fraction(grid.cell_area)),
                p_sat=float(law.saturation_pressure()), peak=float(np.max(f0.pressure)),
                steps=int(sol.stats["num_steps"]), f0=f0, fields=fields,
                h_p=np.asarray(jw.crater_heights(sol)),
                h_line=np.asarray(sol.protrusion_height()),
                h_c=np.asarray(sol.clearance_height()),
                cwr_by_distance={f"{d / _B:.1f}b": sol.cwr(_T_POLISH, d) * 1e6 for d in dists})
    return dict(label=label, grid=grid, problem=problem, save=save, idx=idx, dists=dists,
                level=level,
                runs=runs, wall=time.perf_counter() - t_start,
                tip=jw.tip_resolution(grid, problem.gap))


def _section_wear(rep: _Report) -> None:
    t_start = time.perf_counter()
    pending = rep.__dict__.get("background", {}).get("wear")
    data = pending.result() if pending is not None else _wear_compute(rep)
    label, grid = data["label"], data["grid"]
    save, runs, tip = data["save"], data["runs"], data["tip"]
    rep.md(
        "## 7. Wear in time on the core-drill case (B.3–B.4, Tab. B-10)",
        "",
        f"Fluid: {label}. Tab. B-4 geometry, u2 = {_U2} m/s, {grid.nx} x {grid.ny} graded grid "
        f"on a {2 * 8 * _B * 1e3:.0f} mm square. Wear law B.43 with H* = 6.39 GPa, "
        "r_d* = 0.073 um, R_d = 10 um; only the wearing pressure wears, the diamond does not "
        "wear and is exposed as the matrix recedes. Time integration: diffrax Bosh3 (explicit "
        f"adaptive; the problem is not stiff, docs/wear.md), PID rtol {STEP_RTOL:g}, atol "
        "10 nm; film to rtol 1e-7 with 2 x 8 stress points per face (the settings of "
        "benchmarks/results/wear_convergence.md). "
        "Protrusion h_p: the crater's bottom, the quadratic-interpolated maximum of the worn "
        "depth upstream of the tip within one diamond length (`jw.crater_height`; the crater "
        "has two lobes beside the centre line, and the experiment reads the matrix next to the "
        "diamond under a microscope); beside it the former centre-line reading "
        "(`jw.protrusion_height`), which crosses the crater's flank. Clearance h_c: "
        "the matrix one diamond length (L_D = 375 um) upstream of the tip; both from the tip "
        "(B.45–B.46). PWR and CWR: growth between 0 and 367 s per metre of sliding. "
        + ("The grid resolves the gap at the tip: its cells there are "
           f"{tip.cell[0] * 1e6:.2f} um, {tip.ratio[0]:.2f}x the tip length scale "
           f"delta_D / tan(beta_D) = {tip.length[0] * 1e6:.3f} um (`jw.tip_resolution`)."
           if tip.resolved else f"**Warning: {tip.message()}.**"),
        "",
    )
    rows = [["thesis model (Tab. B-10)", f"{THESIS['PWR']}", f"{THESIS['CWR']}",
             f"{THESIS['ratio']}", "", "", ""],
            ["experiment (Tab. B-10)", "0.043 ± 0.003", "0.020 ± 0.002", "2.11 ± 0.08", "",
             "", ""]]
    for (cav, reading), r in runs.items():
        rows.append([f"jaxwear, {reading} B.38, {cav}", f"{r['pwr']:.4f} ({r['pwr_line']:.4f})",
                     f"{r['cwr']:.4f}",
                     f"{r['pwr'] / r['cwr']:.2f}", f"{100 * r['sat']:.1f} % (p > "
                     f"{r['p_sat']:.4g} Pa)", str(r["steps"]), f"{r['wall']:.0f}"])
    rep.table(["", "PWR (um/m): crater (centre line)", "CWR (um/m)", "PWR/CWR",
               "saturated part of the wearing area at t = 0", "steps",
               "wall (s, incl. compile)"], rows)
    rc, rp = runs[("NoCavitation", "consistent")], runs[("NoCavitation", "printed")]
    limits = _limits(rep, data["level"], {"consistent": rc, "printed": rp})
    rep.md(
        "The crater's bottom at 367 s: "
        + "; ".join(f"{reading} B.38, {cav}: ({r['crater_xy'][0] / _B:+.2f} b, "
                    f"{abs(r['crater_xy'][1]) / _B:.2f} b off the centre line)"
                    for (cav, reading), r in runs.items())
        + f" (b = {_B * 1e6:.1f} um, tip at the origin). The centre-line reading is "
        + ", ".join(f"{r['pwr_line'] / r['pwr']:.2f}x" for r in runs.values())
        + f" the crater's; the crater's soft maximum (p-norm, p = {SOFT_P}, "
        "`jw.crater_height(..., p=32)`, the smooth functional that converges with the grid: "
        "benchmarks/results/wear_convergence.md) gives PWR "
        + ", ".join(f"{r['pwr_soft']:.4f}" for r in runs.values()) + " um/m.",
        "",
    )
    rep.md(
        "Neither reading is tuned. The consistent reading (sin theta_d = a_d / r_d*) leaves the "
        f"attack angle small everywhere (peak pressure {rc['peak'] / 1e3:.2f} kPa against "
        f"saturation at {rc['p_sat'] / 1e3:.0f} kPa): k_w ~ 4 theta_d / (3 pi H*) and the wear "
        f"rates come out {THESIS['CWR'] / rc['cwr']:.0f}x (CWR) and "
        f"{THESIS['PWR'] / rc['pwr']:.0f}x (PWR) below the thesis's. B.38 as printed "
        f"saturates wherever p > {rp['p_sat']:.0f} Pa, so k_w = 1/H* over the loaded zone "
        "around the diamond: that reading gives rates of the thesis's and the experiment's "
        "order, which suggests the thesis computed with it (it does not say). The ratio "
        "PWR/CWR depends on where the clearance is read (table below): the thesis does not say "
        "where, and the pressure that drives CWR decays with the distance to the diamond.",
        "",
    )
    dists = data["dists"]
    srows = []
    for (cav, reading), r in runs.items():
        cw = list(r["cwr_by_distance"].values())
        srows.append([f"{reading}, {cav}"] + [f"{c:.4f} ({r['pwr'] / c:.2f})" for c in cw])
    rep.md("**CWR (um/m) and PWR/CWR against where the clearance is read** (upstream of the "
           "tip on the centre line, in b = L_D/2):", "")
    rep.table(["run"] + [f"{d / _B:.1f} b = {d * 1e6:.0f} um" for d in dists], srows)
    _figures(rep, rp, rc, data["idx"])
    wall = time.perf_counter() - t_start
    out = rep.out / "results" / "core_drill"
    out.mkdir(parents=True, exist_ok=True)
    summary = {
        "PWR_um_per_m": rc["pwr"], "CWR_um_per_m": rc["cwr"], "PWR_over_CWR": rc["pwr"] / rc["cwr"],
        "PWR_centre_line_um_per_m": rc["pwr_line"], "protrusion_measure": "crater",
        f"PWR_crater_p{SOFT_P}_um_per_m": rc["pwr_soft"],
        "attack_angle_law": "consistent", "cavitation": "NoCavitation",
        "peak_pressure_Pa": rc["peak"], "grid": [grid.ny, grid.nx],
        "domain_m": [float(grid.x_faces[0]), float(grid.x_faces[-1]), float(grid.y_faces[0]),
                     float(grid.y_faces[-1])],
        "fluid": label, "t_polish_s": _T_POLISH, "t_end_s": _T_END,
        "wall_time_s": data["wall"] + wall, "compute_wall_time_s": data["wall"],
        "tip_resolution": {"cell_m": float(tip.cell[0]), "length_m": float(tip.length[0]),
                           "ratio": float(tip.ratio[0]), "max_ratio": tip.max_ratio,
                           "resolved": tip.resolved},
        "settings": {"film_rtol": FILM_SETTINGS.rtol, "film_points_per_part":
                     FILM_QUADRATURE.n_points, "gauss_points_per_face": N_QUAD,
                     "step_rtol": STEP_RTOL, "step_atol_m": STEP_ATOL},
        "runs": {f"{reading}/{cav}": {"PWR_um_per_m": r["pwr"], "CWR_um_per_m": r["cwr"],
                                      "PWR_centre_line_um_per_m": r["pwr_line"],
                                      f"PWR_crater_p{SOFT_P}_um_per_m": r["pwr_soft"],
                                      "crater_bottom_367s_m": list(r["crater_xy"]),
                                      "h_p_centre_line_um": (r["h_line"] * 1e6).tolist(),
                                      "PWR_over_CWR": r["pwr"] / r["cwr"],
                                      "saturated_fraction_t0": r["sat"],
                                      "saturation_pressure_Pa": r["p_sat"],
                                      "steps": r["steps"], "wall_time_s": r["wall"],
                                      "CWR_by_clearance_distance_um_per_m": r["cwr_by_distance"],
                                      "h_p_um": (r["h_p"] * 1e6).tolist(),
                                      "h_c_um": (r["h_c"] * 1e6).tolist()}
                 for (cav, reading), r in runs.items()},
        "save_times_s": save.tolist(), "grid_limits": limits,
        "thesis_model": THESIS, "experiment": {k: list(v) for k, v in EXPERIMENT.items()},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    rep.results["wear"] = {k: v for k, v in summary.items()}
    rep.md(f"Numbers in `results/core_drill/summary.json`; the transients and fields took "
           f"{data['wall']:.0f} s (compilation included; started in the background when the "
           f"report runs every section), the tables and figures {wall:.0f} s.", "")
    _section_calibration(rep)


def _limits(rep: _Report, level, runs) -> dict:
    """The headline rates against their grid and tolerance limits (``LIMITS``, ``GRID_ERRORS``):
    a table and the numbers for summary.json (empty with --quick: its grid is not in the
    study)."""
    if level not in GRID_ERRORS:
        rep.md("(--quick: a Newtonian-equivalent film on a coarse grid, not one of the "
               "convergence study's; no grid limit is known for its numbers.)", "")
        return {}
    bound = 0.02 if level == DEFAULT_LEVEL else 0.005
    out, rows = {}, []
    for key, err in GRID_ERRORS[level].items():
        reading, name = key.split("/")
        value = runs[reading]["pwr" if name == "PWR" else "cwr"]
        study, unc, how = LIMITS[key]
        worst = abs(err) + unc
        # the limit this run's grid error implies for this run (its rheology is section 1's
        # fit, not Tab. B-2's of the study)
        limit = value / (1.0 + err)
        out[key] = {"value_um_per_m": value, "error": err, "limit_um_per_m": limit,
                    "limit_uncertainty": unc, "study_limit_tab_b2_um_per_m": study,
                    "bound": bound, "within_bound": worst <= bound,
                    "within_bound_central": abs(err) <= bound, "limit_known_from": how}
        rows.append([f"{name}, {reading} B.38", f"{value:.5f}", f"{limit:.5f} ± "
                     f"{100 * unc:.2f} % ({study:.5f})", f"{100 * err:+.2f} %",
                     "yes" if worst <= bound else ("yes (central value only)"
                                                   if abs(err) <= bound else "**no**"), how])
    rep.md(f"**The headline rates against their limits** (p+; the limit as the grid is refined "
           f"and the tolerances tightened): the error of this grid level at the report's "
           f"settings, measured by the convergence study (benchmarks/results/"
           f"wear_convergence.md, on Tab. B-2's slurry: its limit in brackets; this run has "
           f"section 1's fitted rheology, so its own limit is this value over 1 + the error), "
           f"against the bound {100 * bound:g} % (of the error plus the limit's uncertainty):",
           "")
    rep.table(["rate", "this run (um/m)", "its limit (um/m; Tab. B-2's)", "this grid's error",
               f"within {100 * bound:g} %", "how the limit is known"], rows)
    return out


def _figures(rep: _Report, rp, rc, idx) -> None:
    um = 1e6
    sol = rp["sol"]
    grid = sol.problem.grid
    X, Y = (np.asarray(a) * um for a in grid.meshgrid())
    fields = [rp["fields"][i] for i in idx]
    fig, axes = plt.subplots(4, 3, figsize=(13, 15), layout="constrained")
    rows = [("worn depth (um)", lambda f, i: np.asarray(sol.worn[i]) * um, "viridis"),
            ("k_w (1/GPa)", lambda f, i: np.where(np.asarray(f.matrix),
                                                   np.asarray(f.specific_wear_rate) * 1e9,
                                                   np.nan), "magma"),
            ("wearing pressure on the matrix (kPa)", lambda f, i: np.where(
                np.asarray(f.matrix), np.asarray(f.pressure) / 1e3, np.nan), "inferno"),
            ("|v_r| at h - R_d (m/s)", lambda f, i: np.asarray(f.slip_speed), "cividis")]
    for r, (name, get, cmap) in enumerate(rows):
        vals = [get(f, i) for f, i in zip(fields, idx, strict=False)]
        vmax = max(float(np.nanmax(v)) for v in vals) or 1.0
        for c, (v, i) in enumerate(zip(vals, idx, strict=False)):
            ax = axes[r, c]
            pc = ax.pcolormesh(X, Y, v, cmap=cmap, shading="auto", vmin=0.0, vmax=vmax)
            if r == 0 and i > 0:  # the crater's bottom (the protrusion's reading)
                cx, cy = (a[i] for a in rp["crater_xy_all"])
                ax.plot(float(cx) * um, float(cy) * um, "r+", ms=12, mew=1.5)
                ax.axhline(0.0, color="w", lw=0.5, ls=":")
            ax.set_xlim(-3 * _B * um, 1.5 * _B * um)
            ax.set_ylim(-2 * _B * um, 2 * _B * um)
            ax.set_aspect("equal")
            ax.set_title(f"{name}, t = {float(sol.ts[i]):.0f} s", fontsize=9)
            ax.set_xlabel("x (um), sliding +x")
            ax.set_ylabel("y (um)")
        fig.colorbar(pc, ax=axes[r, :], shrink=0.8, label=name)
    rep.figure(fig, "wear_maps.png", "Worn depth, k_w, wearing pressure and slip speed at 0, "
               "367 and 761 s (B.38 as printed; analogues of Fig. B-32 to B-35; white on "
               "k_w: exposed diamond; red cross: the crater's bottom, where h_p is read; "
               "dotted: the centre line)")
    fig, ax = plt.subplots(figsize=(7.5, 4.6), layout="constrained")
    h0 = 80.0 - 0.8
    for r, ls in ((rp, "-"), (rc, "--")):
        s = np.asarray(r["sol"].sliding_distance)
        reading = "printed" if r is rp else "consistent"
        ax.plot(s, r["h_p"] * um, "C0" + ls, marker="o", ms=3,
                label=f"h_p at the crater, {reading} B.38")
        ax.plot(s, r["h_line"] * um, "C2" + ls, marker=".", ms=3,
                lw=0.8, label=f"h_p on the centre line, {reading} B.38")
        ax.plot(s, r["h_c"] * um, "C1" + ls, marker="o", ms=3,
                label=f"h_c, {reading} B.38")
    s = np.linspace(0.0, _U2 * _T_POLISH, 2)
    for key, col in (("PWR", "C0"), ("CWR", "C1")):
        m, e = EXPERIMENT[key]
        ax.fill_between(s, h0 + (m - e) * s, h0 + (m + e) * s, color=col, alpha=0.2,
                        label=f"experiment {key} = {m} ± {e} um/m (Tab. B-10)")
    ax.axvline(_U2 * _T_POLISH, color="k", lw=0.8, ls=":")
    ax.set_xlabel("sliding distance (m)")
    ax.set_ylabel("height below the diamond tip (um)")
    ax.legend(fontsize=7)
    rep.figure(fig, "wear_heights.png", "Protrusion and clearance heights against sliding "
               "distance; the experiment's bands are Tab. B-10's rates from h_c0 - delta_D at "
               "t = 0 (the thesis gives S1D2's curve only as a figure, Fig. B-36), drawn up to "
               "the end of polishing (dotted, 367 s)")


#: the shipped calibration against Tab. B-10 (S1D2): ``python -m jaxwear.fit wear
#: jaxwear/data/wear_rates_s1d2.csv --reading both --cavitation both``, its fit.json and
#: wear_map.csv copied into jaxwear/data (the command takes ~10 min; the report draws its result)
_THESIS_LAW = {"H_star": 6.39e9, "r_d": 0.073e-6}  # Pa, m: the thesis's (B.7 / Fig. B-9, B.38)
CALIBRATION_FILES = ("wear_calibration_s1d2.json", "wear_calibration_s1d2_map.csv")
_CALIBRATION_COMMAND = ("python -m jaxwear.fit wear jaxwear/data/wear_rates_s1d2.csv "
                        "--reading both --cavitation both")


def _calibration_panels(fit: dict, rows: list[dict]) -> list[dict]:
    """The misfit maps of the shipped calibration (its CSV rows) as ``_wear_map_figure``
    panels."""
    panels = []
    for e in fit["fits"]:
        sel = [r for r in rows if (r["cavitation"], r["attack_angle_law"])
               == (e["cavitation"], e["attack_angle_law"])]
        H = np.unique([float(r["H_star_Pa"]) for r in sel])
        R = np.unique([float(r["r_d_m"]) for r in sel])
        shape = (H.size, R.size)

        def grid_of(col, sel=sel, H=H, R=R, shape=shape):
            out = np.full(shape, np.nan)
            for r in sel:
                i = int(np.argmin(np.abs(np.log(H / float(r["H_star_Pa"])))))
                j = int(np.argmin(np.abs(np.log(R / float(r["r_d_m"])))))
                out[i, j] = float(r[col])
            return out

        panels.append(dict(cavitation=e["cavitation"], reading=e["attack_angle_law"], H=H, r=R,
                           chi2=grid_of("chi2"), ok=grid_of("transient_ok") > 0.5,
                           residual=np.stack([grid_of("residual_PWR_sigma"),
                                              grid_of("residual_CWR_sigma")]),
                           fits=e["fits"], fit=(e["params"]["H_star"], e["params"]["r_d"]),
                           grid=e.get("grid", "").split(" (")[0]))
    return panels


def _section_calibration(rep: _Report) -> None:
    """The wear law calibrated against the experiment (Tab. B-10, S1D2): the shipped result of
    ``fit wear`` (no computation here), its fits and its misfit maps."""
    import csv

    from .._calibration.data import data_dir
    from ..fit import _wear_map_figure

    fj, fm = (data_dir() / name for name in CALIBRATION_FILES)
    fit = json.loads(fj.read_text())
    with fm.open() as fh:
        rows = list(csv.DictReader(fh))
    meas = fit["measured"]
    wall = sum({e["cavitation"]: e.get("wall_time_s", np.nan) for e in fit["fits"]}.values())
    rep.md("### Calibration against the experiment (Tab. B-10, diamond S1D2)", "",
           f"`{_CALIBRATION_COMMAND}` fits H* and r_d* of B.37–B.41 to the experiment's "
           f"polishing-stage rates, PWR {meas['PWR']['value'] * 1e6:.3f} ± "
           f"{meas['PWR']['stderr'] * 1e6:.3f} and CWR {meas['CWR']['value'] * 1e6:.3f} ± "
           f"{meas['CWR']['stderr'] * 1e6:.3f} um/m over 0–{meas['stage_end_s']:.0f} s at "
           f"{meas['sliding_speed_m_per_s']} m/s (Tab. B-10's S1D2 row, "
           "`jaxwear/data/wear_rates_s1d2.csv`; B.4.1's 0.038 and 0.017 um/m are not used), "
           "through the slurry transient: a misfit map over (H*, r_d*), then "
           "Levenberg–Marquardt fits from its best nodes, standard errors from the Jacobian. "
           f"Protrusion {fit['protrusion']}; clearance {fit['clearance']}. Its result, "
           "shipped in `jaxwear/data/wear_calibration_s1d2.json` and `_map.csv` (the maps and "
           f"fits took {wall:.0f} s on 2 cores, compilation included):", "")
    trows = []
    for e in fit["fits"]:
        se = e["stderr"]
        trows.append([
            f"{e['attack_angle_law']} B.38, "
            + ("p+" if e["cavitation"] == "none" else "JFO"),
            e.get("grid", "").split(" (")[0],
            "yes" if e["fits"] else "**no**",
            f"{e['params']['H_star'] / 1e9:.3g}"
            + (f" ± {se['H_star'] / 1e9:.2g}" if se["H_star"] is not None else ""),
            f"{e['params']['r_d'] * 1e6:.3g}"
            + (f" ± {se['r_d'] * 1e6:.2g}" if se["r_d"] is not None else ""),
            f"{e['fitted_rates']['PWR'] * 1e6:.4f} ({e['residual_sigma']['PWR']:+.2f} σ)",
            f"{e['fitted_rates']['CWR'] * 1e6:.4f} ({e['residual_sigma']['CWR']:+.2f} σ)",
            f"{e['map_best']['chi2']:.2f}"])
    rep.table(["law", "grid", "fits both rates (to 0.05 σ)", "H* (GPa)", "r_d* (um)",
               "PWR (um/m)", "CWR (um/m)", "map's best chi^2"], trows)
    notes = []
    for e in fit["fits"]:
        se = e["stderr"]
        if e["attack_angle_law"] == "printed" and e["fits"] and None not in se.values():
            dh = (e["params"]["H_star"] - _THESIS_LAW["H_star"]) / se["H_star"]
            dr = (e["params"]["r_d"] - _THESIS_LAW["r_d"]) / se["r_d"]
            notes.append(f"with {'p+' if e['cavitation'] == 'none' else 'JFO'} the printed "
                         f"reading's fit lies {abs(dh):.1f} and {abs(dr):.1f} standard errors "
                         f"from the thesis's H* = {_THESIS_LAW['H_star'] / 1e9:.2f} GPa and "
                         f"r_d* = {_THESIS_LAW['r_d'] * 1e6:.3f} um")
        if not e["fits"] and None in se.values() and e["attack_angle_law"] == "consistent":
            notes.append(f"with {'p+' if e['cavitation'] == 'none' else 'JFO'} the refinement "
                         "stops short with a singular Jacobian: the two rates fix only one "
                         "combination of H* and r_d* there (the curves where PWR and where CWR "
                         "match run together in the map)")
    if notes:
        text = "; ".join(notes) + "."
        rep.md(text[0].upper() + text[1:], "")
    rep.figure(_wear_map_figure(_calibration_panels(fit, rows)), "wear_calibration.png",
               "Misfit of the wear transient against Tab. B-10 (S1D2) over (H*, r_d*): log10 "
               "chi^2, the zero contours of the PWR (solid) and CWR (dashed) residuals, the "
               "fit (star: it reaches both rates to 0.05 sigma; cross: it stops short of that, "
               "see the table's residuals); each panel's film grid in its title")
    rep.results["wear_calibration"] = {
        "command": _CALIBRATION_COMMAND, "measured": meas,
        "fits": [{k: e[k] for k in ("cavitation", "attack_angle_law", "fits", "params",
                                    "stderr", "residual_sigma", "fitted_rates", "grid")}
                 for e in fit["fits"]]}

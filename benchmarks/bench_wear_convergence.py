"""Grid convergence of PWR (the crater) and CWR for the slurry wear transient, per design.

    python benchmarks/bench_wear_convergence.py            # the study (resumable, see --cache)
    python benchmarks/bench_wear_convergence.py --quick    # the two coarsest levels (smoke)
    python benchmarks/bench_wear_convergence.py --report-only

The 761 s core-drill transient (SF 32 % slurry, Papanastasiou(61.01, 5.26, 0.48, 2.0), Tab. B-4
gap, u2 = 2.67 m/s, p+ (NoCavitation), warm film starts, both readings of B.38) at the report's
fast settings (film rtol 1e-7, 2 Gauss points per face and 4 per film part, step rtol 1e-2).

**Grids: exactly nested.** One grid map per family (the faces of level n are the images of
``n + 1`` equally spaced points under a fixed map), n = 20, 40, 80, 160 cells a side: every
cell of a level is split in four at the next, so the refinement ratio is exactly 2. (The former
study's levels 32^2, 48^2, 80^2, 144^2 were graded grids whose cell counts were rounded up to a
multiple of 16: their refinement ratios were 1.5, 1.67 and 1.8, not the 2 its orders assumed.)
Families: ``tip``, the map of ``bench_wear.grid(0)`` (graded around the tip: h_min 4 um x 36 /
n ... at n = 80, 1.8 um), and ``crater``, the same numbers of cells graded around the crater
as well (focus lines x = -b, y = +-b/4 besides the tip's; the lobes lie at (-0.9 b, +-0.2 b)
(consistent) and (-1.2 b, +-0.3 b) (printed)).

**Designs** (``solve_wear(exposure=...)``): ``continued`` (the state is the matrix level,
integrated on under the exposed pyramid; the surface is ``min(level, pyramid)`` point by point),
``cell`` (the former: a cell stops wearing when its centre reaches the pyramid) and
``fraction`` (a cell's rate weighted by its matrix fraction, the exact pyramid footprint in
the cell at its level). All share one compiled program per grid size (the exposure and the
grid's coordinates are data).

**Measures** per run: PWR at the crater by the border reading (``crater_height``, default: max
of ``min(Q, pyramid)``, Q a quadratic fitted to the matrix level, the pyramid written out) and
by the former quadratic of the capped field, the centre-line PWR, CWR at L_D upstream.
Convergence per design, reading and measure: observed orders ``log2(d1/d2)`` over consecutive
levels and the Richardson limit from the finest three. Also run: the report's own grids
(``bench_wear.grid(1)``, 80^2, h_min 2 um; ``grid(2)``, 144^2, ``--converged``), whose errors
against the limits are given, and the tip map's continued exposure at step rtol 1e-3 (the
printed CWR's levels at 1e-2 are not monotone: its step-tolerance share is of the grid error's
size).

The worn fields (capped surface and state) at 0, 367 and 761 s of every run are cached
(``--cache``, default ``~/.cache/jaxwear/bench_wear_convergence_nested``; a case found there
is not rerun), so the measures are recomputed without a transient. Writes
``benchmarks/results/wear_convergence.md``, ``.json`` and ``wear_convergence.png``
(``--quick``: ``wear_convergence_quick.*``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import time
from pathlib import Path

import diffrax as dfx
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from bench_wear import SAVE, T_END, T_M, U2, B, grid  # noqa: E402  (the same times)

import jaxwear as jw  # noqa: E402
from jaxwear._macro.wear import transient as T  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
READINGS = ("consistent", "printed")
LEVELS = (10, 20, 40, 80, 160)
HALF = 8 * B  # the 3 mm square
FILM_RTOL, N_QUAD, N_POINTS, STEP_RTOL = 1e-7, 2, 4, 1e-2  # the report's fast settings
# the film coupling: the runs up to 80^2 were made with "nested", the 160^2 level and the step
# study with "joint" (the same rates to 3e-8, wear_film_coupling.md)
FILMS = "joint"
FOCUS = {"tip": ((0.0,), (0.0,)), "crater": ((0.0, -B), (0.0, -0.25 * B, 0.25 * B))}
# run order: what the convergence claims need first (the finest level is the costliest)
DESIGNS = (("tip", "continued"), ("tip", "cell"), ("crater", "continued"), ("tip", "fraction"))
CASES = [(n, m, e) for n in LEVELS for (m, e) in DESIGNS]
# the report's own grid with both exposures, and the step tolerance's share of the error
EXTRA = [("report80", "tip", "continued"), ("report80", "tip", "cell"),
         (80, "tip", "continued", 1e-3), ("report144", "tip", "continued"),
         ("report80", "tip", "continued", 1e-3), ("report144", "tip", "continued", 1e-3),
         (80, "tip", "continued", 1e-4)]
# the tip map's continued exposure again at step rtol 1e-3: the printed CWR's levels at 1e-2
# are not monotone, its step-tolerance share (1.7 % at 80^2) being of the grid error's size
STEP_STUDY = [(n, "tip", "continued", 1e-3) for n in LEVELS[1:] if n != 80]
CASES += EXTRA + STEP_STUDY
QUICK = [(n, m, e) for n in LEVELS[:2] for (m, e) in DESIGNS[:2]]
MEAS = ("PWR_border", "PWR_quadratic", "PWR_centre_line", "CWR")


def nested_faces(focus, n):
    """Faces of the level with `n` cells of the fixed map around `focus` (m): the cell-count
    density of ``bench_wear.grid(0)`` (h_min 4 um, growth 1.3, h_max b), integrated and
    inverted at n + 1 equally spaced values (``Grid.graded``'s placement without its rounding of
    the cell count)."""
    focus = np.asarray(focus, float)
    lo, hi = -HALF, HALF
    pts = [np.linspace(lo, hi, 20001)]
    for f in focus:
        off = np.geomspace(4e-6 / 50.0, 2 * HALF, 4000)
        pts += [f - off, f + off, np.array([f])]
    x = np.unique(np.clip(np.concatenate(pts), lo, hi))
    d = np.min(np.abs(x[:, None] - focus[None, :]), axis=1)
    rho = 1.0 / np.minimum(B, 4e-6 + 0.3 * d)
    phi = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(x))])
    faces = np.interp(np.linspace(0.0, phi[-1], n + 1), phi, x)
    faces[0], faces[-1] = lo, hi
    return faces


def case_grid(n, family):
    if n in ("report80", "report144"):  # the report's default and --converged grids
        return grid(1 if n == "report80" else 2)
    fx, fy = FOCUS[family]
    return jw.Grid(nested_faces(fx, n), nested_faces(fy, n))


def key(case):
    n, family, exposure, rtol = (*case, STEP_RTOL)[:4]
    return f"{n}_{family}_{exposure}" + ("" if rtol == STEP_RTOL else f"_rtol{rtol:g}")


def run_case(case, cache: Path) -> dict:
    n, family, exposure, rtol = (*case, STEP_RTOL)[:4]
    g = case_grid(n, family)
    slurry = jw.Papanastasiou(61.01, 5.26, 0.48, 2.0)
    pr = jw.ReynoldsProblem(g, jw.thesis_gap(), slurry, 0.0, U2, n_quad=N_QUAD)
    # tolerances as arrays: Python floats would be static and recompile the transient
    ctrl = dfx.PIDController(rtol=jnp.asarray(rtol), atol=jnp.asarray(1e-8), norm=T._worn_rms)
    out = dict(level=n, family=family, exposure=exposure, step_rtol=rtol, grid=f"{g.nx}x{g.ny}",
               h_min_um=float(min(np.diff(np.asarray(g.x_faces)).min(),
                                  np.diff(np.asarray(g.y_faces)).min()) * 1e6))
    fields = {}
    for reading in READINGS:
        law = jw.MultiscaleWearLaw(attack_angle_law=reading)
        t0 = time.perf_counter()
        sol = jw.solve_wear(pr, law, T_END, save_times=SAVE, stepsize_controller=ctrl,
                            settings=jw.NewtonSettings(rtol=FILM_RTOL, films=FILMS),
                            quadrature=jw.FilmQuadrature(n_points=N_POINTS), exposure=exposure)
        sol.worn.block_until_ready()
        wall = time.perf_counter() - t0
        out[reading] = dict(wall_s=wall, steps=int(sol.stats["num_steps"]),
                            rejected=int(sol.stats["num_rejected_steps"]),
                            load=os.getloadavg()[0])
        fields[reading] = np.asarray(sol.worn)
        fields[reading + "_level"] = np.asarray(sol.level)
        print(key(case), reading, out[reading], flush=True)
    np.savez_compressed(cache / f"{key(case)}.npz", **fields)
    (cache / f"{key(case)}.json").write_text(json.dumps(out, indent=1))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the two coarsest levels only")
    ap.add_argument("--report-only", action="store_true", help="tables from the cache only")
    ap.add_argument("--cache", default=str(Path.home() / ".cache" / "jaxwear"
                                          / "bench_wear_convergence_nested"))
    ap.add_argument("--only", default=None, help="comma-separated case keys to run")
    args = ap.parse_args(argv)
    jw.enable_compilation_cache()
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    cases = QUICK if args.quick else CASES
    if args.only:
        cases = [c for c in cases if key(c) in args.only.split(",")]
    if not args.report_only:
        for c in cases:
            if not (cache / f"{key(c)}.json").exists():
                run_case(c, cache)
    report(QUICK if args.quick else CASES, cache, quick=args.quick)


# ---------------------------------------------------------------- tables and figures


def measures(case, cache: Path) -> dict | None:
    f = cache / f"{key(case)}.npz"
    if not f.exists():
        return None
    data = np.load(f)
    meta = json.loads((cache / f"{key(case)}.json").read_text())
    g = case_grid(case[0], case[1])
    gap = jw.thesis_gap()
    dist = abs(U2) * T_M
    i_m = int(np.argmin(np.abs(SAVE - T_M)))
    res = dict(meta)

    def rate(h):
        h = np.asarray(h)
        return float((h[i_m] - h[0]) / dist * 1e6)

    for reading in READINGS:
        w = jnp.asarray(data[reading])
        lev = jnp.asarray(data[reading + "_level"])
        field = lev if case[2] == "continued" else w
        x, y = jw.crater_location(g, gap, field, 0.0, U2)
        res[reading].update(
            PWR_border=rate(jw.crater_height(g, gap, field, 0.0, U2)),
            PWR_quadratic=rate(jw.crater_height(g, gap, w, 0.0, U2, method="quadratic")),
            PWR_centre_line=rate(jw.protrusion_height(g, gap, w, 0.0, U2)),
            CWR=rate(jw.clearance_height(g, gap, w, 0.0, U2)),
            crater_b=[float(x[i_m]) / B, float(y[i_m]) / B],
        )
    return res


def richardson(vals):
    """Observed order and limit from three values on grids that halve (nan when the
    differences change sign or do not shrink)."""
    a, b, c = vals[-3:]
    d1, d2 = b - a, c - b
    if d1 == 0 or d2 == 0 or d1 * d2 < 0 or abs(d2) >= abs(d1):
        return float("nan"), float("nan")
    p = math.log(abs(d1) / abs(d2), 2.0)
    return p, c + d2 / (2.0**p - 1.0)


def report(cases, cache: Path, quick: bool) -> None:
    rows = {key(c): m for c in cases if (m := measures(c, cache)) is not None}
    # (family, exposure, key suffix): the designs at the study's step rtol, and the tip map's
    # continued exposure at rtol 1e-3 (exposure label "continued, rtol 1e-3")
    designs = [(f, e, "") for f, e in DESIGNS if any(k.endswith(f"_{f}_{e}") for k in rows)]
    designs += [("tip", "continued, rtol 1e-3", "_rtol0.001")]
    conv = {}
    for fam, exp, sfx in designs:
        base = exp.split(",")[0]
        levels = [n for n in LEVELS if f"{n}_{fam}_{base}{sfx}" in rows]
        if not levels:
            continue
        for reading in READINGS:
            for m in MEAS:
                vals = [rows[f"{n}_{fam}_{base}{sfx}"][reading][m] for n in levels]
                orders = [richardson(vals[i:i + 3])[0] for i in range(len(vals) - 2)]
                p, lim = richardson(vals) if len(vals) >= 3 else (float("nan"),) * 2
                finest = vals[-1] if vals else float("nan")
                conv[(fam, exp, reading, m)] = dict(
                    levels=levels, values=vals, orders=orders, order=p, limit=lim,
                    finest_error=abs(finest / lim - 1) if lim == lim else float("nan"))
    stem = "wear_convergence_quick" if quick else "wear_convergence"
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{stem}.json").write_text(json.dumps(dict(
        rows=rows, convergence={"/".join(k): v for k, v in conv.items()}), indent=1))
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    L = ["# SF 32 % slurry wear transient: grid convergence of PWR (crater) and CWR", "",
         f"Generated by `benchmarks/bench_wear_convergence.py{' --quick' if quick else ''}` "
         f"(tables rebuilt {date}) on {platform.machine()} CPU, {os.cpu_count()} cores, "
         "**shared with other jobs and loaded** (load per run in the JSON): wall times are "
         "only roughly comparable. 761 s transient, p+ (NoCavitation), film rtol 1e-7, 2x8 film "
         "points, step rtol 1e-2; PWR and CWR over 0-367 s in um/m; clearance at L_D "
         "upstream. Exactly nested grids (refinement ratio 2): n = "
         + ", ".join(str(n) for n in LEVELS) + " cells a side.", "",
         "| grid map | exposure | reading | measure | "
         + " | ".join(f"{n}^2" for n in LEVELS)
         + " | observed orders | Richardson limit | finest's error |",
         "|---|---|---|---|" + "---:|" * len(LEVELS) + "---|---:|---:|"]
    for (fam, exp, reading, m), v in conv.items():
        cells = [f"{v['values'][v['levels'].index(n)]:.5f}" if n in v["levels"] else "-"
                 for n in LEVELS]
        L.append(f"| {fam} | {exp} | {reading} | {m} | " + " | ".join(cells) + " | "
                 + (", ".join(f"{o:.2f}" for o in v["orders"]) or "-")
                 + f" | {v['limit']:.5f} | "
                 + (f"{100 * v['finest_error']:.2f} %" if v["finest_error"] == v["finest_error"]
                    else "-") + " |")
    L += ["", "## Runs", "", "| case | grid | h_min (um) | steps cons./printed | wall cons. (s) "
          "| wall printed (s) | crater bottom at 367 s (b), cons. / printed |",
          "|---|---|---:|---|---:|---:|---|"]
    for k, r in rows.items():
        L.append(f"| {k} | {r['grid']} | {r['h_min_um']:.2f} | {r['consistent']['steps']}/"
                 f"{r['printed']['steps']} | {r['consistent']['wall_s']:.0f} | "
                 f"{r['printed']['wall_s']:.0f} | "
                 + " / ".join(f"({r[x]['crater_b'][0]:+.2f}, {r[x]['crater_b'][1]:+.2f})"
                              for x in READINGS) + " |")
    extra = [c for c in EXTRA if key(c) in rows]
    if extra:
        L += ["", "## Against the limits: the report's grids (bench_wear.grid(1), 80^2, h_min "
              "2 um, the default; grid(2), 144^2, h_min 1 um, --converged; graded as the tip "
              "family but with their own maps) and the step tolerance", "",
              "| case | reading | PWR_border | its error vs the limit | CWR | its error vs the "
              "limit |", "|---|---|---:|---:|---:|---:|"]
        for c in extra:
            r = rows[key(c)]
            for reading in READINGS:
                cells = []
                for m in ("PWR_border", "CWR"):
                    lim = conv.get((c[1], c[2], reading, m), {}).get("limit", float("nan"))
                    for alt in ("continued", "continued, rtol 1e-3"):
                        if lim != lim:  # no limit of its own: the continued one's, at 1e-3
                            lim = conv.get((c[1], alt, reading, m), {}).get(
                                "limit", float("nan"))
                    cells += [f"{r[reading][m]:.5f}",
                              f"{100 * (r[reading][m] / lim - 1):+.2f} %" if lim == lim
                              else "-"]
                L.append(f"| {key(c)} | {reading} | " + " | ".join(cells) + " |")
    wall_first = [r["consistent"]["wall_s"] for r in rows.values()]
    L += ["", f"Wall time of the runs: the consistent reading's includes the compilation when "
          f"the case was the first of its grid size; total {sum(wall_first):.0f} s "
          "(consistent) + "
          f"{sum(r['printed']['wall_s'] for r in rows.values()):.0f} s (printed)."]
    (RESULTS / f"{stem}.md").write_text("\n".join(L) + "\n")
    _figure(conv, stem)


def _figure(conv, stem):
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), layout="constrained")
    colours = {("tip", "continued"): "C0", ("tip", "cell"): "C3", ("crater", "continued"): "C2",
               ("tip", "fraction"): "C1", ("tip", "continued, rtol 1e-3"): "C4"}
    for col, reading in enumerate(READINGS):
        for row, m in enumerate(("PWR_border", "CWR")):
            ax = axes[row, col]
            for (fam, exp), c in colours.items():
                v = conv.get((fam, exp, reading, m))
                if not v or len(v["values"]) < 2:
                    continue
                vals = np.asarray(v["values"])
                n = np.asarray(v["levels"], float)
                ref = v["limit"] if v["limit"] == v["limit"] else vals[-1]
                err = np.abs(vals / ref - 1)
                lab = f"{fam}/{exp} (orders " + ", ".join(f"{o:.1f}" for o in v["orders"]) + ")"
                ax.loglog(n[err > 0], 100 * err[err > 0], c + "o-", label=lab)
            n = np.asarray(LEVELS, float)
            ax.loglog(n, 20 * (n / n[0]) ** -2, "k:", lw=0.8, label="slope -2")
            ax.loglog(n, 20 * (n / n[0]) ** -1, "k--", lw=0.8, label="slope -1")
            ax.axhline(2.0, color="grey", lw=0.6)
            ax.axhline(0.5, color="grey", lw=0.6, ls="--")
            ax.set_xlabel("cells a side (nested grids, ratio 2)")
            ax.set_ylabel("|value / Richardson limit - 1| (%)")
            ax.set_title(f"{m}, B.38 {reading}", fontsize=9)
            ax.legend(fontsize=6)
    fig.savefig(RESULTS / f"{stem}.png", dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()

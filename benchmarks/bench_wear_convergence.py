"""Grid convergence of PWR and CWR and run time against error for the slurry wear transient.

    python benchmarks/bench_wear_convergence.py            # the study (resumable, see --cache)
    python benchmarks/bench_wear_convergence.py --quick    # two coarse grids only (smoke)
    python benchmarks/bench_wear_convergence.py --report-only

The 761 s core-drill transient (SF 32 % slurry, Papanastasiou(61.01, 5.26, 0.48, 2.0), Tab. B-4
gap, u2 = 2.67 m/s, p+ (NoCavitation), warm film starts, both readings of B.38 sharing one
compiled program) on the nested graded grids of ``bench_wear.py`` (level k: h_min 4 um / 2^k,
growth 1 + 0.3 / 2^k, h_max L / 8 / 2^k on the 3 mm square; k = -1..3: 32^2 to 288^2).

Each case is (grid level, film rtol, film points, transient rtol): "2x8" film points are 2
Gauss points per face and 4 per film part (``n_quad=2``, ``FilmQuadrature(n_points=4)``), "3x12"
the library's defaults (3 and 6). The worn fields at 0, 367 and 761 s of every run are kept in
the cache folder (``--cache``, default ``~/.cache/jaxwear/bench_wear_convergence``; a case found
there is not rerun) so that the measures are recomputed from them without a transient.

Measures (both per reading): the centre-line protrusion (``protrusion_height``, the former
PWR), the crater (``crater_height``: quadratic-interpolated maximum of the worn depth
upstream of the tip, next to the diamond) and the clearance one diamond length upstream (CWR).
Convergence: observed order ``log2(d1 / d2)`` from three consecutive levels (the grid map halves
every length from one level to the next) and the Richardson limit from the finest three, per
measure and reading, at the reference design (film rtol 1e-7, 2x8 points, transient rtol 1e-3).
Run time against error: every case against those limits, the Pareto front (no case both
faster and more accurate in the larger of the PWR and CWR errors) marked.

Writes ``benchmarks/results/wear_convergence.md``, ``.json``, ``wear_convergence.png`` and
``wear_pareto.png`` (``--quick``: ``wear_convergence_quick.*``).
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
from bench_wear import SAVE, T_END, T_M, U2, grid  # noqa: E402  (the same grids and times)

import jaxwear as jw  # noqa: E402
from jaxwear._macro.wear import transient as T  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
READINGS = ("consistent", "printed")
POINTS = {"2x8": (2, 4), "3x12": (3, 6)}  # (Gauss points per face, points per film part)
REF = (1e-7, "2x8", 1e-3)  # the convergence study's design: film rtol, film points, rtol
LEVELS = (-1, 0, 1, 2, 3)
# run time against error: the reference design on every level, then the other settings
CASES = [(k, *REF) for k in LEVELS[:-1]]
CASES += [(k, 1e-7, "2x8", 1e-2) for k in (0, 1, 2)]
CASES += [(k, 1e-7, "3x12", r) for k in (0, 1) for r in (1e-3, 1e-2)]
CASES += [(1, 1e-10, "2x8", r) for r in (1e-3, 1e-2)]
CASES += [(LEVELS[-1], *REF)]
QUICK = [(k, *REF) for k in (-1, 0)]


def key(case):
    k, frtol, pts, rtol = case
    return f"k{k}_film{frtol:g}_{pts}_rtol{rtol:g}"


def run_case(case, cache: Path) -> dict:
    """Both readings of one case (first call timed with its compilation, then a second)."""
    k, frtol, pts, rtol = case
    g = grid(k)
    n_quad, n_points = POINTS[pts]
    slurry = jw.Papanastasiou(61.01, 5.26, 0.48, 2.0)
    pr = jw.ReynoldsProblem(g, jw.thesis_gap(), slurry, 0.0, U2, n_quad=n_quad)
    ctrl = dfx.PIDController(rtol=jnp.asarray(rtol), atol=jnp.asarray(1e-8), norm=T._worn_rms)
    out = dict(level=k, grid=f"{g.nx}x{g.ny}", film_rtol=frtol, points=pts, rtol=rtol)
    fields = {}
    for i, reading in enumerate(READINGS):
        law = jw.MultiscaleWearLaw(attack_angle_law=reading)
        t0 = time.perf_counter()
        sol = jw.solve_wear(pr, law, T_END, save_times=SAVE, stepsize_controller=ctrl,
                            settings=jw.NewtonSettings(rtol=frtol),
                            quadrature=jw.FilmQuadrature(n_points=n_points))
        sol.worn.block_until_ready()
        wall = time.perf_counter() - t0
        out[reading] = dict(wall_s=wall, steps=int(sol.stats["num_steps"]),
                            rejected=int(sol.stats["num_rejected_steps"]),
                            first_call=(i == 0), load=os.getloadavg()[0])
        fields[reading] = np.asarray(sol.worn)
        print(key(case), reading, out[reading], flush=True)
    np.savez_compressed(cache / f"{key(case)}.npz", **fields)
    (cache / f"{key(case)}.json").write_text(json.dumps(out, indent=1))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="two coarse grids only")
    ap.add_argument("--report-only", action="store_true", help="tables from the cache only")
    ap.add_argument("--cache", default=str(Path.home() / ".cache" / "jaxwear"
                                          / "bench_wear_convergence"))
    ap.add_argument("--only", default=None, help="comma-separated case keys to run")
    args = ap.parse_args(argv)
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
    g = grid(case[0])
    gap = jw.thesis_gap()
    dist = abs(U2) * T_M
    i_m = int(np.argmin(np.abs(SAVE - T_M)))
    res = dict(meta)
    for reading in READINGS:
        w = jnp.asarray(data[reading])
        hp = np.asarray(jw.protrusion_height(g, gap, w, 0.0, U2))
        hc = np.asarray(jw.clearance_height(g, gap, w, 0.0, U2))
        cr = np.asarray(jw.crater_height(g, gap, w, 0.0, U2))
        cp = np.asarray(jw.crater_height(g, gap, w, 0.0, U2, p=32))
        res[reading].update(
            PWR_crater_p32=(cp[i_m] - cp[0]) / dist * 1e6,
            PWR_centre_line=(hp[i_m] - hp[0]) / dist * 1e6,
            PWR_crater=(cr[i_m] - cr[0]) / dist * 1e6,
            CWR=(hc[i_m] - hc[0]) / dist * 1e6,
        )
    return res


def richardson(vals):
    """Observed order and limit from three values on grids that halve (nan when not monotone)."""
    a, b, c = vals[-3:]
    d1, d2 = b - a, c - b
    if d1 == 0 or d2 == 0 or d1 * d2 < 0 or abs(d2) >= abs(d1):
        return float("nan"), float("nan")
    p = math.log(abs(d1) / abs(d2), 2.0)
    return p, c + d2 / (2.0**p - 1.0)


MEAS = ("PWR_crater", "PWR_crater_p32", "PWR_centre_line", "CWR")


def report(cases, cache: Path, quick: bool) -> None:
    rows = [m for m in (measures(c, cache) for c in cases) if m is not None]
    conv = sorted([r for r in rows if (r["film_rtol"], r["points"], r["rtol"]) == REF],
                  key=lambda r: r["level"])
    limits = {}
    for reading in READINGS:
        for m in MEAS:
            vals = [r[reading][m] for r in conv]
            orders = [richardson(vals[i:i + 3])[0] for i in range(len(vals) - 2)]
            p, lim = richardson(vals) if len(vals) >= 3 else (float("nan"), float("nan"))
            # the errors' reference: the Richardson limit where the finest three levels give
            # an order in [0.5, 4]; else the finest grid's value (no limit in sight)
            trusted = p == p and 0.5 <= p <= 4.0
            limits[(reading, m)] = dict(values=vals, orders=orders, order=p, limit=lim,
                                        reference=lim if trusted else vals[-1],
                                        reference_is_limit=bool(trusted))
    for r in rows:
        for reading in READINGS:
            for m in MEAS:
                ref = limits[(reading, m)]["reference"]
                r[reading][f"err_{m}"] = abs(r[reading][m] / ref - 1)
    stem = "wear_convergence_quick" if quick else "wear_convergence"
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{stem}.json").write_text(json.dumps(dict(
        rows=rows, limits={f"{a}/{b}": v for (a, b), v in limits.items()}), indent=1))
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    L = ["# SF 32 % slurry wear transient: grid convergence and run time against error", "",
         f"Generated by `benchmarks/bench_wear_convergence.py{' --quick' if quick else ''}` "
         f"(tables rebuilt {date}) on {platform.machine()} CPU, {os.cpu_count()} cores, "
         "**shared with other jobs and loaded** (the load average per run is in the JSON): "
         "wall times are comparable only roughly. 761 s transient, p+ (NoCavitation), PWR and "
         "CWR over 0-367 s in um/m; clearance read L_D = 375 um upstream.", "",
         "## Grid convergence (film rtol 1e-7, 2x8 film points, transient rtol 1e-3)", "",
         "| reading | measure | " + " | ".join(r["grid"] for r in conv)
         + " | observed orders | Richardson limit | errors' reference |",
         "|---|---|" + "---:|" * len(conv) + "---|---:|---|"]
    for (reading, m), v in limits.items():
        L.append(f"| {reading} | {m} | " + " | ".join(f"{x:.5f}" for x in v["values"])
                 + " | " + ", ".join(f"{o:.2f}" for o in v["orders"])
                 + f" | {v['limit']:.5f} | "
                 + ("the limit" if v["reference_is_limit"]
                    else f"finest grid ({v['values'][-1]:.5f})")
                 + " |")
    L += ["", "## Run time against error (errors against the references above)", "",
          "| grid | film rtol | film points | rtol | steps (cons./printed) | wall cons. (s) | "
          "wall printed (s) | PWR crater err cons. | CWR err cons. | PWR crater err printed | "
          "CWR err printed | Pareto |", "|---|---:|---|---:|---|---:|---:|---:|---:|---:|---:|---|"]
    pareto = _pareto(rows)
    for r in rows:
        e = [r[x][f"err_{m}"] for x in READINGS for m in ("PWR_crater", "CWR")]
        L.append(f"| {r['grid']} | {r['film_rtol']:g} | {r['points']} | {r['rtol']:g} | "
                 f"{r['consistent']['steps']}/{r['printed']['steps']} | "
                 f"{r['consistent']['wall_s']:.0f} | {r['printed']['wall_s']:.0f} | "
                 + " | ".join("-" if x is None else f"{100 * x:.2f} %" for x in e)
                 + f" | {'**front**' if key_of(r) in pareto else ''} |")
    L += ["", "The consistent reading's wall time includes the compilation of the case's program "
          "(the printed reading reuses it); `wall printed` is the run after compilation. "
          "Pareto: on the front when no other case is both faster (printed wall) and closer "
          "(larger of its four errors)."]
    (RESULTS / f"{stem}.md").write_text("\n".join(L) + "\n")
    _figures(rows, conv, limits, pareto, stem)


def key_of(r):
    return (r["level"], r["film_rtol"], r["points"], r["rtol"])


def _err(r):
    e = [r[x][f"err_{m}"] for x in READINGS for m in ("PWR_crater", "CWR")]
    return max(e) if all(v is not None for v in e) else float("nan")


def _pareto(rows):
    front = set()
    for r in rows:
        t, e = r["printed"]["wall_s"], _err(r)
        if not e == e:
            continue
        if not any(o["printed"]["wall_s"] < t and _err(o) < e for o in rows if o is not r):
            front.add(key_of(r))
    return front


def _figures(rows, conv, limits, pareto, stem):
    if len(conv) >= 2:
        fig, axes2 = plt.subplots(2, 2, figsize=(11, 8), layout="constrained")
        h = np.array([4.0 / 2 ** r["level"] for r in conv])
        for ax, reading in zip(axes2[0], READINGS, strict=True):
            for m, c in zip(MEAS, ("C0", "C3", "C1", "C2"), strict=True):
                v = np.asarray(limits[(reading, m)]["values"])
                ax.semilogx(h, v / v[-1], c + "o-", label=f"{m} (finest {v[-1]:.5f} um/m)")
            ax.set_xlabel("h_min (um)")
            ax.set_ylabel("value / value on the finest grid")
            ax.set_title(f"B.38 {reading}: the values", fontsize=9)
            ax.legend(fontsize=7)
        axes = axes2[1]
        for ax, reading in zip(axes, READINGS, strict=True):
            for m, c in zip(MEAS, ("C0", "C3", "C1", "C2"), strict=True):
                v = limits[(reading, m)]
                lim = v["limit"]
                if lim == lim:
                    err = np.abs(np.asarray(v["values"]) / lim - 1)
                    ax.loglog(h, err, c + "o-", label=f"{m} (order {v['order']:.2f})")
            ax.loglog(h, 0.3 * (h / h[0]) ** 2, "k:", lw=0.8, label="slope 2")
            ax.loglog(h, 0.3 * (h / h[0]), "k--", lw=0.8, label="slope 1")
            ax.set_xlabel("h_min (um): the grid map, every length halved per level")
            ax.set_ylabel("|value / Richardson limit - 1|")
            ax.set_title(f"B.38 {reading}: against the Richardson limit (monotone only)",
                         fontsize=9)
            ax.legend(fontsize=7)
        fig.savefig(RESULTS / f"{stem}.png", dpi=110)
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4.6), layout="constrained")
    for r in rows:
        e = _err(r)
        if not e == e:
            continue
        on = key_of(r) in pareto
        ax.loglog(r["printed"]["wall_s"], 100 * e, "o", color="C3" if on else "C0", ms=6)
        ax.annotate(f"{r['grid']} f{r['film_rtol']:g} {r['points']} r{r['rtol']:g}",
                    (r["printed"]["wall_s"], 100 * e), fontsize=6)
    fr = sorted([r for r in rows if key_of(r) in pareto], key=lambda r: r["printed"]["wall_s"])
    ax.loglog([r["printed"]["wall_s"] for r in fr], [100 * _err(r) for r in fr], "C3-",
              lw=1, label="Pareto front")
    ax.axhline(2.0, color="k", ls=":", lw=0.8, label="2 %")
    ax.set_xlabel("run time after compilation, printed reading (s; shared, loaded CPU)")
    ax.set_ylabel("largest error of PWR (crater), CWR, both readings (%)")
    ax.legend(fontsize=7)
    fig.savefig(RESULTS / f"{stem.replace('convergence', 'pareto')}.png", dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()

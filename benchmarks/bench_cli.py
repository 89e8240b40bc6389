"""Whole-process time of ``python -m jaxwear.fit rheology`` against a plain scipy + matplotlib
script.

    .venv/bin/python benchmarks/bench_cli.py [--repeats N]

What a user runs from a shell: one Herschel–Bulkley fit of the reconstructed SF 32 % flow curve
written to JSON with a figure. jaxwear is run with a fresh persistent compilation cache
(``JAXWEAR_CACHE_DIR``, first call: compiles and stores) and again with the same cache (second
call: loads the compiled programs); the baseline is the script below (numpy CSV reading,
``scipy.optimize.curve_fit``, the same figure and JSON). Each command is a new process; the
median of ``--repeats`` runs is reported. Goal: the second call at most 2x the scipy script.
Writes ``benchmarks/results/cli.md``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

import jaxwear as jw

RESULTS = Path(__file__).resolve().parent / "results"

_SCIPY_SCRIPT = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.optimize import curve_fit

    data = np.genfromtxt(sys.argv[1], delimiter=",", names=True)
    g, t = data["shear_rate"], data["shear_stress"]
    hb = lambda x, ty, C, n: ty + C * x**n
    p, cov = curve_fit(hb, g, t, p0=[t.min(), 1.0, 0.5])
    r = t - hb(g, *p)
    r2 = 1 - np.sum(r**2) / np.sum((t - t.mean())**2)
    json.dump({"tau_y": p[0], "C": p[1], "n": p[2], "stderr": np.sqrt(np.diag(cov)).tolist(),
               "r2": r2}, open(sys.argv[2] + "/fit.json", "w"))
    fig, ax = plt.subplots()
    ax.loglog(g, t, "o"); xs = np.logspace(np.log10(g.min()), np.log10(g.max()), 200)
    ax.loglog(xs, hb(xs, *p)); fig.savefig(sys.argv[2] + "/fit.png", dpi=130)
    """
)


def _run(cmd, env) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    rows = {
        "jaxwear, first call (fresh cache)": [],
        "jaxwear, second call (cache)": [],
        "jaxwear, no cache": [],
        "scipy + matplotlib script": [],
    }
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        d = jw.load_flow_curve(32)
        csv = tmp / "curve.csv"
        np.savetxt(
            csv,
            np.c_[d["shear_rate"], d["shear_stress"]],
            delimiter=",",
            header="shear_rate,shear_stress",
            comments="",
        )
        script = tmp / "fit_scipy.py"
        script.write_text(_SCIPY_SCRIPT)
        for k in range(args.repeats):
            cache = tmp / f"cache{k}"
            env = dict(os.environ, JAXWEAR_CACHE_DIR=str(cache))
            fit = [sys.executable, "-m", "jaxwear.fit", "rheology", str(csv), "--model", "hb"]
            rows["jaxwear, first call (fresh cache)"].append(
                _run([*fit, "--out", str(tmp / f"a{k}")], env)
            )
            rows["jaxwear, second call (cache)"].append(
                _run([*fit, "--out", str(tmp / f"b{k}")], env)
            )
            rows["jaxwear, no cache"].append(
                _run([*fit, "--out", str(tmp / f"c{k}")], dict(os.environ, JAXWEAR_CACHE_DIR="off"))
            )
            out = tmp / f"s{k}"
            out.mkdir()
            rows["scipy + matplotlib script"].append(
                _run([sys.executable, str(script), str(csv), str(out)], dict(os.environ))
            )
    med = {k: statistics.median(v) for k, v in rows.items()}
    base = med["scipy + matplotlib script"]
    lines = [
        "# Whole-process time of one HB fit from the command line",
        "",
        f"`benchmarks/bench_cli.py --repeats {args.repeats}`, {time.strftime('%Y-%m-%d')}, "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}. Each command a new process (import, read CSV, fit, JSON, "
        "figure); median of the repeats. Goal: the second call at most 2x the scipy script.",
        "",
        "| command | median wall time (s) | runs (s) | ratio to scipy script |",
        "|---|---|---|---|",
    ]
    for k, v in rows.items():
        lines.append(
            f"| {k} | {med[k]:.2f} | {', '.join(f'{x:.2f}' for x in v)} | {med[k] / base:.2f} |"
        )
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "cli.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""A/B timing of the three solve paths (classical, generalised, JFO): best of 5 after a warm-up
call, compile time apart, on the 40x40 grid of bench_reynolds_generalised.py.

Run: ``.venv/bin/python benchmarks/bench_solver_paths.py TAG`` (writes
``benchmarks/results/solver_paths_TAG.json``); to compare two code versions, run it with each on
``PYTHONPATH``, alternately (results: benchmarks/results/reynolds_solver_refactor.md).
"""
import json
import sys
import time
from pathlib import Path

import jax

import jaxwear as jw

tag = sys.argv[1]
grid = jw.Grid.graded(-1.5e-3, 1.5e-3, -1.5e-3, 1.5e-3, h_min=16e-6, growth=1.15, multiple=8)
cases = {"classical": (jw.Newtonian(0.02), jw.NoCavitation()),
         "generalised SF32": (jw.Papanastasiou(61.01, 5.26, 0.48, 2.0), jw.NoCavitation()),
         "JFO Newtonian": (jw.Newtonian(0.02), jw.JFOCavitation())}
out = {}
for name, (rh, cav) in cases.items():
    pr = jw.ReynoldsProblem(grid, jw.thesis_gap(), rh, 0.0, 2.67)
    t0 = time.perf_counter()
    jax.block_until_ready(jw.solve_reynolds(pr, cavitation=cav).pressure)
    first = time.perf_counter() - t0
    best = 1e9
    for _ in range(5):
        t0 = time.perf_counter()
        s = jw.solve_reynolds(pr, cavitation=cav)
        jax.block_until_ready(s.pressure)
        best = min(best, time.perf_counter() - t0)
    out[name] = dict(run_s=best, compile_s=first - best, peak=float(s.peak_pressure),
                     newton=int(s.newton_steps), linear=int(s.linear_steps))
    print(tag, name, out[name], flush=True)
path = Path(__file__).resolve().parent / "results" / f"solver_paths_{tag}.json"
path.write_text(json.dumps(out, indent=1))

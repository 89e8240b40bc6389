"""Scale-out: many scenes at once, sequential loop vs vmap vs sharded over 2 host devices.

    .venv/bin/python benchmarks/bench_scale_out.py [--quick]

Two workloads, each run three ways in the same process (2 forced host devices:
``XLA_FLAGS=--xla_force_host_platform_device_count=2``; the script restarts itself with the
flag when JAX sees fewer than 2 devices):

- 64 Herschel–Bulkley flow-curve fits (noisy copies of the Dinkgreve phi = 0.80 curve):
  a Python loop of ``fit_flow_curve``; ``fit_flow_curves`` on one device (``vmap``); and
  ``fit_flow_curves`` on arrays sharded along the batch over both devices;
- 16 generalised film solves (``solve_reynolds``, 16 x 16 graded grid around the thesis's
  diamond, slurry Papanastasiou law SF 32 % with the yield stress swept over 20–120 Pa):
  a Python loop of one jitted solve; ``jaxwear.sweep`` on one device; ``jaxwear.sweep`` over
  both devices.

Compile (first call) and warm run (best of repeats) are reported apart, with throughput per
second and the largest relative difference of each mode's outputs from the loop's. Writes
``benchmarks/results/scale_out.md`` (``scale_out_quick.md`` with ``--quick``: 8 fits, 4 films).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

FLAG = "--xla_force_host_platform_device_count=2"
RESULTS = Path(__file__).resolve().parent / "results"


def _timed(fn, repeats):
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return out, first, min(ts)


def _rel(a, b):
    import numpy as np

    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


def _fits(n, repeats):
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxwear as jw

    d = jw.load_real_flow_curves()[0.8]
    g, t = np.asarray(d["shear_rate"]), np.asarray(d["shear_stress"])
    stress = t[None, :] * np.exp(0.02 * np.random.default_rng(2).standard_normal((n, t.size)))
    dev0 = jax.devices()[0]

    def loop():
        return np.asarray([jw.fit_flow_curve(g, s, "hb").params["tau_y"] for s in stress])

    one = jax.device_put(jnp.asarray(stress), dev0)
    sharded = jax.device_put(jnp.asarray(stress), jw.batch_sharding())

    def vmapped():
        return jax.block_until_ready(jw.fit_flow_curves(g, one, "hb").params["tau_y"])

    def shard():
        return jax.block_until_ready(jw.fit_flow_curves(g, sharded, "hb").params["tau_y"])

    rows = []
    ref, c, w = _timed(loop, repeats)
    rows.append(("flow-curve fits", n, "loop of fit_flow_curve", c, w, 0.0, 1))
    out, c, w = _timed(vmapped, repeats)
    rows.append(("flow-curve fits", n, "vmap, 1 device", c, w, _rel(out, ref), 1))
    out, c, w = _timed(shard, repeats)
    n_dev = len(out.sharding.device_set)
    rows.append(("flow-curve fits", n, "vmap, sharded", c, w, _rel(out, ref), n_dev))
    return rows


def _films(n, repeats):
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxwear as jw

    half = 1.0e-3
    grid = jw.Grid.graded(-half, half, -half, half, h_min=40e-6, growth=1.5, multiple=8)
    gap = jw.thesis_gap()

    def film(tau_y):
        problem = jw.ReynoldsProblem(grid, gap, jw.Papanastasiou(tau_y, 5.26, 0.48, 2.0), 0.0, 2.67)
        sol = jw.solve_reynolds(problem, throw=False)
        return sol.pressure, sol.result._value

    tau_y = jnp.linspace(20.0, 120.0, n)
    single = jax.jit(film)

    def loop():
        outs = [single(x) for x in tau_y]
        return jax.block_until_ready(
            (jnp.stack([o[0] for o in outs]), jnp.stack([o[1] for o in outs]))
        )

    dev0 = jax.devices()[:1]

    def vmapped():
        return jax.block_until_ready(jw.sweep(film, tau_y, devices=dev0))

    def shard():
        return jax.block_until_ready(jw.sweep(film, tau_y))

    rows = []
    label = f"film solves {grid.shape[0]}x{grid.shape[1]}"
    (ref, codes), c, w = _timed(loop, repeats)
    ok = int(np.sum(np.asarray(codes) == 0))
    rows.append((label, n, f"loop of jit(solve) ({ok}/{n} converged)", c, w, 0.0, 1))
    (out, codes), c, w = _timed(vmapped, repeats)
    ok = int(np.sum(np.asarray(codes) == 0))
    rows.append((label, n, f"sweep, 1 device ({ok}/{n})", c, w, _rel(out, ref), 1))
    (out, codes), c, w = _timed(shard, repeats)
    ok = int(np.sum(np.asarray(codes) == 0))
    n_dev = len(out.sharding.device_set)
    rows.append((label, n, f"sweep, sharded ({ok}/{n})", c, w, _rel(out, ref), n_dev))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="8 fits and 4 film solves")
    ap.add_argument("--skip-films", action="store_true", help="flow-curve fits only")
    args = ap.parse_args(argv)
    import jax

    if jax.device_count() < 2:
        env = dict(os.environ)
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + FLAG).strip()
        env["JAX_PLATFORMS"] = "cpu"
        sys.exit(subprocess.call([sys.executable, __file__, *sys.argv[1:]], env=env))
    import jaxwear as jw

    n_fit, n_film = (8, 4) if args.quick else (64, 16)
    rows = _fits(n_fit, 3 if args.quick else 5)
    for r in rows:
        print(r)
    if not args.skip_films:
        rows += _films(n_film, 1 if args.quick else 3)
        for r in rows[3:]:
            print(r)

    lines = [
        "# Scale-out: sequential loop vs vmap vs sharded over 2 host devices",
        "",
        f"Machine: a shared 2-core CPU ({os.cpu_count()} logical CPUs visible, other jobs "
        "running, load average about 9-13)",
        "split into 2 forced host devices (`XLA_FLAGS=" + FLAG + "`). The two devices share",
        "the same two cores: each runs its slice on its own thread, so sharding can at best use",
        "the second core that a one-device program leaves idle; on several GPUs each device",
        f"brings its own compute. jax {jax.__version__}, jaxwear {jw.__version__}, Python "
        f"{platform.python_version()}, devices {[str(d) for d in jax.devices()]}.",
        "",
        "`first call` = compile + first run (the loop: compile of the single solve + one pass over",
        "the batch); `warm` = best of repeated runs; throughput = batch / warm. `max rel diff`",
        "= largest relative difference of the outputs (fits: tau_y; films: pressure field) from",
        "the loop's.",
        "",
        "| workload | batch | mode | first call (s) | warm (s) | per second | vs loop "
        "| max rel diff | devices |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    base = {}
    for work, n, mode, first, warm, rel, n_dev in rows:
        base.setdefault(work, warm)
        lines.append(
            f"| {work} | {n} | {mode} | {first:.2f} | {warm:.4f} | {n / warm:.1f} | "
            f"{base[work] / warm:.1f}x | {rel:.1e} | {n_dev} |"
        )
    RESULTS.mkdir(exist_ok=True)
    name = "scale_out_quick" if args.quick else "scale_out"
    (RESULTS / f"{name}.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {RESULTS / (name + '.md')}")


if __name__ == "__main__":
    main()

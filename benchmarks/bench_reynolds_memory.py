"""Peak memory of the Reynolds solves and of their gradients, 128^2 to 512^2.

Run: ``.venv/bin/python benchmarks/bench_reynolds_memory.py [--quick] [--cases NAME ...]``.
Writes ``benchmarks/results/reynolds_memory.md`` (and ``reynolds_memory.json``, the raw numbers;
a rerun of some cases merges into it).

Every case runs in a fresh Python process (``--child CASE``), so its peak resident memory is its
own: ``resource.getrusage(RUSAGE_SELF).ru_maxrss`` (kB on Linux) at exit, i.e. the whole
process's high-water mark (imports, compilation, the solve). Reported beside it:

- ``base``: the high-water mark after ``import jaxwear`` and the construction of the grid, gap and
  rheology (what the solve's peak is to be compared with);
- ``compile``: the high-water mark after XLA compilation of the whole jitted function
  (``jax.jit(f).lower(x).compile()``);
- ``run HWM``: the high-water mark of the run alone (Linux ``/proc/self/clear_refs`` reset to the
  current RSS before the first run, ``VmHWM`` read after it);
- ``XLA temp``: the compiled program's temporary buffers (``compiled.memory_analysis()``, the
  compiler's own account of the largest live set), arguments and outputs excluded;
- compile time, the first and a second (warm) run time, Newton / linear steps, converged flag.

The problem is the thesis case: ``thesis_gap()``, SF 32 % slurry ``Papanastasiou(61.01, 5.26,
0.48, 2.0)``, ``u1 = 0``, ``u2 = 2.67 m/s``, domain [-1.5, 1.5] mm squared. Grids: uniform N x N,
and graded on the nested map ``h_min = 2 um / k``, ``growth = 1 + 0.15 / k``, ``h_max = 300 um / k``
(``k = 2, 4, 8`` give 128^2, 256^2, 512^2 with ``multiple = 64``). Gradients are ``jax.grad`` of the
load of p+ with respect to (tau_y, C, n) (slurry) or eta (Newtonian, classical solve).

Which jaxwear runs is recorded per case (``source``: the commit, and any solver module that
differs from it). To measure a fixed commit while the checkout is being edited, put a copy first
on the path: ``git archive COMMIT jaxwear | tar -x -C DIR; echo COMMIT > DIR/COMMIT;
PYTHONPATH=DIR .venv/bin/python benchmarks/bench_reynolds_memory.py ...``.

Timings on a shared 2-core CPU (other jobs running): compare within a run.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks/results"
L = 1.5e-3
SF32 = (61.01, 5.26, 0.48, 2.0)
ETA = 0.02  # Pa s, the Newtonian reference of the generalised benchmark
GRADED_K = {128: 2, 256: 4, 512: 8}


def _case_names(quick: bool):
    sizes = [128, 256] if quick else [128, 256, 512]
    names = []
    for n in sizes:
        for kind in ("cl", "cl_grad", "gen", "gen_grad"):
            names.append(f"{kind}:uniform:{n}")
    for n in sizes:
        for kind in ("gen", "gen_grad"):
            names.append(f"{kind}:graded:{n}")
    return names


# -- child -------------------------------------------------------------------------------------
_SOURCES = (
    "_macro/reynolds/generalised.py",
    "_macro/reynolds/flux.py",
    "_macro/reynolds/classical.py",
    "_macro/film.py",
    "_numerics/multigrid.py",
)


def _provenance(pkg_dir: Path) -> str:
    """Which jaxwear ran: the repository's HEAD commit, and the solver modules that differ from
    it (a checkout with uncommitted edits, or a copy put first on PYTHONPATH)."""
    import hashlib

    def git(*a):
        return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True).stdout.strip()

    # a copy made with `git archive COMMIT jaxwear` can name its commit in a COMMIT file beside it
    stamp = pkg_dir.parent / "COMMIT"
    ref = stamp.read_text().strip() if stamp.exists() else "HEAD"
    head = git("rev-parse", "--short", ref)
    differ = []
    for name in _SOURCES:
        data = (pkg_dir / name).read_bytes()
        blob = hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()
        if blob != git("rev-parse", f"{ref}:jaxwear/{name}"):
            differ.append(name)
    where = "" if pkg_dir.resolve() == (ROOT / "jaxwear").resolve() else f" (copy at {pkg_dir})"
    return f"{head}{where}" + (f", differs from HEAD: {' '.join(differ)}" if differ else "")


def _rss_kb(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return -1


def _reset_hwm() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _child(case: str) -> dict:
    kind, gridkind, n = case.split(":")
    n = int(n)
    t_import = time.perf_counter()
    import jax
    import jax.numpy as jnp

    import jaxwear  # noqa: F401
    from jaxwear._macro.geometry import thesis_gap
    from jaxwear._macro.grid import Grid
    from jaxwear._macro.reynolds.problem import ReynoldsProblem, solve_reynolds
    from jaxwear._rheology import Newtonian, Papanastasiou

    if gridkind == "uniform":
        grid = Grid.uniform(-L, L, -L, L, n, n)
    else:
        k = GRADED_K[n]
        grid = Grid.graded(
            -L, L, -L, L, h_min=2e-6 / k, growth=1 + 0.15 / k, h_max=3e-4 / k, multiple=64
        )
    gap = thesis_gap()
    jax.block_until_ready(grid.x_faces)
    t_import = time.perf_counter() - t_import
    base_hwm = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    base_rss = _rss_kb("VmRSS")

    def solve(params):
        if kind.startswith("cl"):
            rh = Newtonian(params[0])
        else:
            rh = Papanastasiou(params[0], params[1], params[2], SF32[3])
        sol = solve_reynolds(ReynoldsProblem(grid, gap, rh, 0.0, 2.67), throw=False)
        aux = (sol.peak_pressure, sol.newton_steps, sol.linear_steps, sol.residual, sol.converged)
        return sol.load, aux

    if kind.endswith("grad"):

        def f(params):
            (load, aux), g = jax.value_and_grad(solve, has_aux=True)(params)
            return load, aux, g
    else:

        def f(params):
            load, aux = solve(params)
            return load, aux, jnp.zeros_like(params)

    x = jnp.asarray([ETA] if kind.startswith("cl") else SF32[:3], jnp.float64)
    t0 = time.perf_counter()
    compiled = jax.jit(f).lower(x).compile()
    t_compile = time.perf_counter() - t0
    compile_hwm = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    try:
        ma = compiled.memory_analysis()
        xla_temp = int(ma.temp_size_in_bytes)
        xla_args = int(ma.argument_size_in_bytes)
        xla_out = int(ma.output_size_in_bytes)
        xla_const = int(getattr(ma, "generated_code_size_in_bytes", 0))
    except Exception:  # memory_analysis not available on this backend
        xla_temp = xla_args = xla_out = xla_const = -1
    pre_run_rss = _rss_kb("VmRSS")
    reset = _reset_hwm()
    t0 = time.perf_counter()
    out = jax.block_until_ready(compiled(x))
    t_run1 = time.perf_counter() - t0
    run_hwm = _rss_kb("VmHWM") if reset else -1
    runs = [t_run1]
    # A second (warm) run when the first was short enough.
    if t_run1 < 30.0:
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(x))
        runs.append(time.perf_counter() - t0)
    load, (peak, newton, linear, residual, conv), g = out
    peak_hwm = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {
        "case": case,
        "source": _provenance(Path(jaxwear.__file__).parent),
        "kind": kind,
        "grid": gridkind,
        "nx": grid.nx,
        "ny": grid.ny,
        "cells": grid.nx * grid.ny,
        "h_min_um": float(jnp.min(grid.dx)) * 1e6,
        "import_s": t_import,
        "compile_s": t_compile,
        "run_s": min(runs),
        "run1_s": t_run1,
        "base_hwm_kb": base_hwm,
        "base_rss_kb": base_rss,
        "compile_hwm_kb": compile_hwm,
        "pre_run_rss_kb": pre_run_rss,
        "run_hwm_kb": run_hwm,
        "peak_kb": peak_hwm,
        "xla_temp_b": xla_temp,
        "xla_args_b": xla_args,
        "xla_out_b": xla_out,
        "xla_code_b": xla_const,
        "load_N": float(load),
        "peak_Pa": float(peak),
        "newton": int(newton),
        "linear": int(linear),
        "residual": float(residual),
        "converged": bool(conv),
        "grad": [float(v) for v in g] if kind.endswith("grad") else None,
        "grad_finite": bool(jnp.all(jnp.isfinite(g))),
    }


# -- parent ------------------------------------------------------------------------------------
def _run_case(case: str, timeout: float) -> dict:
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            [sys.executable, __file__, "--child", case],
            capture_output=True,
            text=True,
            timeout=timeout,
            cwd=ROOT,
        )
    except subprocess.TimeoutExpired:
        return {
            "case": case,
            "error": f"timed out after {timeout:.0f} s",
            "wall_s": time.perf_counter() - t0,
        }
    wall = time.perf_counter() - t0
    for line in reversed(proc.stdout.splitlines()):
        if line.startswith("RESULT "):
            res = json.loads(line[len("RESULT ") :])
            res["wall_s"] = wall
            return res
    tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
    return {"case": case, "error": f"exit {proc.returncode}: " + " | ".join(tail), "wall_s": wall}


def _mb(kb):
    return f"{kb / 1024:.0f}" if kb is not None and kb >= 0 else "-"


_LABEL = {
    "cl": "classical solve",
    "cl_grad": "classical solve + grad",
    "gen": "generalised solve",
    "gen_grad": "generalised solve + grad",
}


def _code(r: dict) -> str:
    src = r.get("source", "")
    if src.startswith("working tree"):
        return "tree*"
    return src.split(" ")[0] + ("+edits" if "differs" in src else "")


def _table(results: list[dict]) -> list[str]:
    lines = [
        "| case | grid | cells | base (MB) | compile HWM (MB) | run HWM (MB) | "
        "**peak RSS (MB)** | peak - base (MB) | XLA temp (MB) | compile (s) | run (s) | "
        "Newton | GMRES/CG | converged | load p+ (N) | code |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        kind, gridkind, n = r["case"].split(":")
        if "error" in r:
            lines.append(
                f"| {_LABEL[kind]} | {gridkind} | {n}^2 | | | | | | | | | | | "
                f"{r['error']} (after {r['wall_s']:.0f} s) | | |"
            )
            continue
        temp = r["xla_temp_b"] / 2**20 if r["xla_temp_b"] >= 0 else float("nan")
        lines.append(
            f"| {_LABEL[kind]} | {gridkind} | {r['nx']}x{r['ny']} | {_mb(r['base_hwm_kb'])} | "
            f"{_mb(r['compile_hwm_kb'])} | {_mb(r['run_hwm_kb'])} | **{_mb(r['peak_kb'])}** | "
            f"{_mb(r['peak_kb'] - r['base_hwm_kb'])} | {temp:.0f} | {r['compile_s']:.1f} | "
            f"{r['run_s']:.2f} | {r['newton']} | {r['linear']} | "
            f"{'yes' if r['converged'] else 'NO'} (res {r['residual']:.1e}) | {r['load_N']:.4g} | "
            f"{_code(r)} |"
        )
    return lines


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--child")
    ap.add_argument("--quick", action="store_true", help="128^2 and 256^2 only")
    ap.add_argument("--cases", nargs="*", help="run only these cases (kind:grid:n)")
    ap.add_argument("--timeout", type=float, default=3600.0, help="per case, s")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument(
        "--table-only",
        action="store_true",
        help="rewrite the table of reynolds_memory.md from reynolds_memory.json",
    )
    args = ap.parse_args()
    if args.child:
        res = _child(args.child)
        print("RESULT " + json.dumps(res), flush=True)
        return
    names = [] if args.table_only else (args.cases or _case_names(args.quick))
    raw_path = RESULTS / "reynolds_memory.json"
    stored = json.loads(raw_path.read_text()) if raw_path.exists() else {}
    for case in names:
        res = _run_case(case, args.timeout)
        stored[case] = res
        print(json.dumps(res), flush=True)
        if not args.no_write:
            RESULTS.mkdir(parents=True, exist_ok=True)
            raw_path.write_text(json.dumps(stored, indent=1) + "\n")
    order = {c: i for i, c in enumerate(_case_names(False))}
    results = sorted(stored.values(), key=lambda r: order.get(r["case"], 999))
    table = "\n".join(_table(results))
    print(table)
    if not args.no_write:
        _write_md(table)


_HEAD = """# Reynolds solves: peak memory and run time, 128^2 to 512^2

Generated by `benchmarks/bench_reynolds_memory.py` (each case a fresh process; see its docstring
for what each column measures). Thesis case: `thesis_gap()`, SF 32 % slurry
`Papanastasiou(61.01, 5.26, 0.48, 2.0)` (classical rows: Newtonian 0.02 Pa s), u1 = 0,
u2 = 2.67 m/s, domain [-1.5, 1.5] mm squared; gradients: `jax.grad` of the load of p+ w.r.t.
(tau_y, C, n) (eta for the classical rows). Shared 2-core CPU (other jobs running), 24 GB RAM:
timings are noisy, compare within the table. MB = 2^20 bytes; `run (s)` is the warm run when one
was made (first run under 30 s), else the first run after compilation.
"""


def _write_md(table: str) -> None:
    path = RESULTS / "reynolds_memory.md"
    start, end = "<!-- table -->", "<!-- /table -->"
    text = path.read_text() if path.exists() else _HEAD + f"\n{start}\n{end}\n"
    if start not in text:
        text += f"\n{start}\n{end}\n"
    pre, rest = text.split(start, 1)
    post = rest.split(end, 1)[1]
    path.write_text(pre + start + "\n" + table + "\n" + end + post)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()

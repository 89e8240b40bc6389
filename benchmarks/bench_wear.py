"""Wear transient on the core-drill case: run time, accuracy, scipy baseline, gradient cost.

    python benchmarks/bench_wear.py --quick   # Newtonian equivalent of the SF 32 % slurry
    python benchmarks/bench_wear.py           # the SF 32 % slurry (HBP), generalised film

For each resolution (graded grids around the tip, 3 mm square) and tolerance: compile time
(first call minus second), run time after compilation, diffrax steps, PWR and CWR (both B.38
readings share one compiled program), error against the finest run. Baseline: scipy's
``solve_ivp`` (RK45, same rtol/atol) on the same jit-compiled vector field. Gradient: reverse
mode through the transient of a PWR/CWR loss, against its forward run. Writes
``benchmarks/results/wear.md`` (or ``wear_quick.md``), ``.json`` and ``wear_convergence.png``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import time
from pathlib import Path

import diffrax as dfx
import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

import jaxwear as jw  # noqa: E402
from jaxwear._macro.wear import transient as T  # noqa: E402

B, U2, T_END, T_M = 187.5e-6, 2.67, 761.0, 367.0
SAVE = np.array([0.0, T_M, T_END])
RESULTS = Path(__file__).resolve().parent / "results"


def grid(k, half=8 * B):
    return jw.Grid.graded(
        -half, half, -half, half, h_min=4e-6 / 2**k, growth=1 + 0.3 / 2**k, h_max=half / 8 / 2**k
    )


def run(problem, law, rtol, warm=True):
    # tolerances as arrays: Python floats would be static and recompile the transient
    ctrl = dfx.PIDController(rtol=jnp.asarray(rtol), atol=jnp.asarray(1e-8), norm=T._worn_rms)
    t0 = time.perf_counter()
    sol = jw.solve_wear(
        problem, law, T_END, save_times=SAVE, stepsize_controller=ctrl, warm_start=warm
    )
    sol.worn.block_until_ready()
    return sol, time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    slurry = jw.Papanastasiou(61.01, 5.26, 0.48, 2.0)
    if args.quick:
        eta = float(jw.newtonian_equivalent_viscosity(slurry, 0.0, U2, 80e-6))
        fluid, rheology, levels, tols = (
            f"Newtonian {eta:.4f} Pa s",
            jw.Newtonian(eta),
            3,
            (1e-2, 3e-3, 1e-3, 1e-4),
        )
    else:
        fluid, rheology, levels, tols = "SF 32 % HBP", slurry, 2, (1e-2, 1e-3)
    laws = {r: jw.MultiscaleWearLaw(attack_angle_law=r) for r in ("consistent", "printed")}
    rows = []
    for k in range(levels):
        g = grid(k)
        pr = jw.ReynoldsProblem(g, jw.thesis_gap(), rheology, 0.0, U2)
        first = True
        for rtol in tols:
            for reading, law in laws.items():
                sol, wall = run(pr, law, rtol)
                compile_s = None
                if first:
                    sol, wall2 = run(pr, law, rtol)
                    compile_s, wall, first = wall - wall2, wall2, False
                rows.append(
                    dict(
                        level=k,
                        nx=g.nx,
                        ny=g.ny,
                        rtol=rtol,
                        reading=reading,
                        steps=int(sol.stats["num_steps"]),
                        run_s=wall,
                        compile_s=compile_s,
                        PWR=sol.pwr(T_M) * 1e6,
                        CWR=sol.cwr(T_M) * 1e6,
                    )
                )
                print(rows[-1], flush=True)
    ref = {
        r: min((x for x in rows if x["reading"] == r), key=lambda x: (-x["level"], x["rtol"]))
        for r in laws
    }
    for x in rows:
        x["PWR_err"] = abs(x["PWR"] / ref[x["reading"]]["PWR"] - 1)
        x["CWR_err"] = abs(x["CWR"] / ref[x["reading"]]["CWR"] - 1)
    # warm start against cold, scipy baseline and gradient cost on the default grid/tolerance
    g = grid(0)
    pr = jw.ReynoldsProblem(g, jw.thesis_gap(), rheology, 0.0, U2)
    law = laws["printed"]
    run(pr, law, 1e-3, warm=False)
    cold_sol, cold = run(pr, law, 1e-3, warm=False)
    warm_sol, warm = run(pr, law, 1e-3, warm=True)
    rate = jax.jit(lambda w: jw.wear_fields(pr, law, w).rate)
    rate(jnp.zeros(g.shape)).block_until_ready()
    shape = g.shape
    t0 = time.perf_counter()
    ref_ivp = solve_ivp(
        lambda t, y: np.asarray(rate(jnp.asarray(y.reshape(shape)))).ravel(),
        (0.0, T_END),
        np.zeros(np.prod(shape)),
        method="RK45",
        t_eval=SAVE,
        rtol=1e-3,
        atol=1e-8,
    )
    scipy_s = time.perf_counter() - t0
    w_s = np.minimum(
        ref_ivp.y.T.reshape((len(SAVE),) + shape), np.asarray(jw._macro.wear.worn_cap(pr))
    )
    scipy_diff = float(np.max(np.abs(w_s - np.asarray(warm_sol.worn))) / np.max(w_s))

    def loss(H_star, r_d):
        lw = jw.MultiscaleWearLaw(H_star, r_d, 10e-6, "printed")
        sol = jw.solve_wear(pr, lw, T_M, save_times=[0.0, T_M])
        hp = jw.protrusion_height(g, pr.gap, sol.worn, 0.0, U2)
        hc = jw.clearance_height(g, pr.gap, sol.worn, 0.0, U2)
        return ((hp[1] - hp[0]) / (hc[1] - hc[0]) - 2.11) ** 2

    fwd = jax.jit(loss)
    grad = jax.jit(jax.grad(loss, argnums=(0, 1)))
    fwd(6.39e9, 0.073e-6).block_until_ready()
    t0 = time.perf_counter()
    fwd(6.39e9, 0.073e-6).block_until_ready()
    fwd_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(grad(6.39e9, 0.073e-6))
    grad_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(grad(6.39e9, 0.073e-6))
    grad_s = time.perf_counter() - t0
    extra = dict(
        cold_s=cold,
        warm_s=warm,
        cold_steps=int(cold_sol.stats["num_steps"]),
        scipy_s=scipy_s,
        scipy_nfev=int(ref_ivp.nfev),
        scipy_max_rel_diff=scipy_diff,
        bosh3_steps=int(warm_sol.stats["num_steps"]),
        fwd_loss_s=fwd_s,
        grad_loss_s=grad_s,
        grad_compile_s=grad_compile - grad_s,
    )
    print(extra, flush=True)
    name = "wear_quick" if args.quick else "wear"
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{name}.json").write_text(
        json.dumps(dict(rows=rows, extra=extra, fluid=fluid), indent=2)
    )
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        f"# Wear transient benchmark ({fluid}; {date}; shared 2-core CPU, loaded)",
        "",
        "761 s of the core-drill case, graded grids (h_min 4/2/1 um), Bosh3 + PID "
        "(atol 10 nm), PWR/CWR between 0 and 367 s; error against the finest row of the "
        "same reading. Run time after compilation (compile apart, first row of a grid).",
        "",
        "| grid | rtol | B.38 | steps | compile (s) | run (s) | PWR (um/m) | CWR (um/m) "
        "| PWR err | CWR err |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for x in rows:
        c = "" if x["compile_s"] is None else f"{x['compile_s']:.0f}"
        lines.append(
            f"| {x['nx']}x{x['ny']} | {x['rtol']:g} | {x['reading']} | {x['steps']} "
            f"| {c} | {x['run_s']:.2f} | {x['PWR']:.5f} | {x['CWR']:.5f} | "
            f"{x['PWR_err']:.2%} | {x['CWR_err']:.2%} |"
        )
    lines += [
        "",
        f"Printed B.38, {g.nx}x{g.ny}, rtol 1e-3: warm start {warm:.2f} s, cold "
        f"{cold:.2f} s ({cold / warm:.2f}x). scipy `solve_ivp` RK45 (rtol 1e-3, atol "
        f"1e-8) on the same jitted field: {scipy_s:.2f} s, {ref_ivp.nfev} field "
        f"evaluations, against Bosh3's {warm_sol.stats['num_steps']} steps: jaxwear "
        f"{scipy_s / warm:.2f}x faster; largest depth difference {scipy_diff:.1e} of the "
        f"largest depth. Gradient of (PWR/CWR - 2.11)^2 w.r.t. (H*, r_d*) over 0-367 s: "
        f"{grad_s:.2f} s against its forward {fwd_s:.2f} s ({grad_s / fwd_s:.1f}x; goal "
        f"<= 5x), compile {grad_compile - grad_s:.0f} s.",
        "",
    ]
    (RESULTS / f"{name}.md").write_text("\n".join(lines))
    fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    for reading, mk in (("consistent", "o"), ("printed", "s")):
        xs = [x for x in rows if x["reading"] == reading and x is not ref[reading]]
        ax.loglog(
            [x["run_s"] for x in xs],
            [max(x["PWR_err"], x["CWR_err"]) for x in xs],
            mk,
            label=f"{reading} B.38",
        )
    ax.set_xlabel("run time after compilation (s)")
    ax.set_ylabel("max(PWR, CWR) error vs finest")
    ax.axhline(0.01, color="k", ls=":", lw=0.8)
    ax.legend()
    fig.savefig(RESULTS / f"{name}_convergence.png", dpi=120)


if __name__ == "__main__":
    main()

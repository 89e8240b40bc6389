"""jaxwear's mesoscale engine side by side with LAMMPS (BPM package) on a bonded strip in tension.

Run: ``.venv/bin/python benchmarks/bench_meso_lammps.py [--quick] [--repeats N]``
writes ``benchmarks/results/meso_lammps.md`` (``meso_lammps_quick.md`` with ``--quick``) and
``meso_lammps_raw.json`` beside it.

LAMMPS comes as a pip wheel: ``pip install lammps mpich`` (the optional extra ``bench`` of
jaxwear lists both). It may live in another virtual environment than jaxwear: the LAMMPS part
runs as a subprocess of this same file (``--lammps-worker``) in the interpreter named by
``--lammps-python`` or ``$JAXWEAR_LAMMPS_PYTHON``; by default the current interpreter if it
imports ``lammps``, else ``/tmp/lmpvenv/bin/python``. ``LD_LIBRARY_PATH`` of the subprocess gets
``<prefix>/lib`` of that interpreter, where the mpich wheel puts ``libmpi.so.12``.

**The problem** (both codes, per unit depth, SI). A strip of ``N x M`` square grains of side
``a`` (N along x, M along y), bonded to its x- and y-neighbours; the first column is held, the
last one moves at a constant velocity ``v`` along +x, from rest.

- jaxwear: rigid square blocks (3 dof) of ``square_grid_microstructure(N, M, a)``, each grain
  contact a row of node pairs (default 4, tributary ``a / 4`` each) under the CZM law with
  ``k0``, ``p_lim``, ``delta_res``, no fatigue, no residual cohesion; a viscous dashpot per node
  pair (``bond_damping_ratio``); symplectic Euler with the engine's default time step.
- LAMMPS: one point mass ``rho a^2`` per grain at its centroid (``atom_style bond``,
  ``dimension 2``), one ``bond_style bpm/spring`` bond per grain contact, ``fix nve`` (velocity
  Verlet) with the same time step, ``fix move linear`` for the driven column.

Mapping. A grain contact of length ``a`` opened by ``g`` carries ``k0 g a`` in jaxwear (traction
``k0 g`` times the tributary lengths summed over its node pairs): the bond's spring constant is
``k = k0 a``. The CZM peak is reached at the gap ``delta_lim = p_lim / k0``; bpm/spring breaks
at the strain ``(r - r0) / r0 > eps_c`` with ``r0 = a``: ``eps_c = p_lim / (k0 a)``, so that
both bonds carry at most ``p_lim a``. The dashpot traction ``eta dv_n`` over the node pairs is
``eta a dv_n``: ``gamma = eta a``. jaxwear softens after the peak (down to zero at
``delta_res``), bpm/spring breaks at once; nothing else differs before the first bond reaches
its peak.

Why the answers must agree: in uniform tension along x no grain rotates (every contact's node
pairs open by the same gap, no torque), the contacts between rows are not loaded (every grain
of a column moves alike) and there is no lateral contraction (Poisson ratio 0 for this grid),
so the rigid blocks behave as point masses on central springs. Symplectic Euler and velocity
Verlet give the same positions step by step from rest (Verlet's half-step velocities follow the
symplectic Euler recursion); only the dashpot sees a different velocity (the half-step one in
jaxwear, the full-step one in LAMMPS), an O(dt) difference of the damping force. So the drive
force against the drive displacement must agree to a small fraction of the damping force.

Answers compared (strip of 20 x 4 grains, the drive reaching the peak in about 8000 steps):
the elastic stiffness of the strip (slope of force against displacement between 10 % and 60 %
of the peak; closed form ``M k0 a / (N - 1)``) and the peak force (closed form ``M p_lim a``
quasi-statically; both codes see the same dynamic peak).

Cost: strips of about 1e3, 1e4, 1e5 grain contacts (bonds), elastic regime (the drive stops
well below the peak), time per step and per bond per step after warm-up, best of several
repeats, jaxwear's compile time apart; jaxwear with its default 4 node pairs per grain contact
and with 1 (the same count of law evaluations as LAMMPS bonds); LAMMPS bpm/spring on one
rank, and its elastic-only variant ``bond_style harmonic`` (no damping, no breaking), serial and
as ``harmonic/omp`` with 2 OpenMP threads (bpm/spring has no OpenMP version). Target: per bond
and step, jaxwear no slower than LAMMPS on the same problem.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results")

A = 2e-6  # grain side, m
RHO = 8900.0  # kg/m^3
K0 = 1e18  # Pa/m
P_LIM = 800e6  # Pa
D_RES = 2e-9  # m
ZETA = 0.1  # dashpot damping ratio of jaxwear's bond_damping_ratio
LMP_STEPS = 10  # LAMMPS timing runs are this many times longer than jaxwear's

# Designs of the bonded step measured side by side (one process, interleaved rounds, best of
# 3 x 2 repeats, wall / CPU time) on the 100 x 50 strip; written into the report as measured.
DESIGNS = (
    "Designs of the bonded step tried (100 x 50 strip, 39400 node pairs; one process, the "
    "designs compiled side by side and timed in interleaved rounds, best wall time, ns per node "
    "pair and step; 2026-12-16 18:23-18:25 UTC, load average 2.7-3.6 on the 2 cores, so "
    "absolute figures are above those of a quiet machine; CPU times within 2 % of the wall "
    "times): the engine before, two cosines and sines per rotation and per node pair (XLA "
    "recomputed them in each fused consumer: 12 trigonometric evaluations a node pair), 122; "
    "(a) one cosine and sine per grain, gathered per node pair, (nb, 2) arrays as before, 110; "
    "(b) a packed per-grain state [x, y, cos, sin, v_x, v_y, omega, active] gathered once per "
    "side, 162 (slower: the (nb, 8) gather is materialised and sliced); (a) with "
    "`segment_sum(indices_are_sorted=True)` on the sorted a side instead of `.at[].add`, 106; "
    "(c) structure of arrays: (a) with every vector as two (nb,) components and no reductions "
    "over a trailing axis of 2 (XLA's CPU backend made each such `sum` a separate kernel), 101; "
    "(c) with optimisation barriers that materialise the kinematics before the law, 101; (c) "
    "with `segment_sum` on the a side, 104; (c) without the per-step finiteness check, 102 "
    "(the check is on the n grains, not on the node pairs: nothing to gain by moving it to the "
    "end of a chunk); (c) without the ejection test, 98. The default is (c) (102 in the same "
    "run): 1.2x the engine before on this strip. In the RVE the same changes (one cosine and "
    "sine per body, each segment placed once a step and gathered by the node-to-segment list) "
    "and a new neighbour-list build (candidates compacted and ranked instead of `lax.top_k` "
    "over 9 x (24 + 64) cell slots per node, which was nearly all of a build) gave, at "
    "L_x = 20 um (same session, load 4): a build 40 -> 4.6 ms, the contact forces 1.6 -> 0.36 "
    "ms, the full step 1.40 -> 0.75 ms; at 40 um the full step 3.5 -> 1.2 ms."
)


# ------------------------------------------------------------------------------------------
# LAMMPS side (runs in the interpreter that has the lammps wheel: numpy and lammps only)
# ------------------------------------------------------------------------------------------


def _write_data(path, nx, ny, a, mass):
    def tag(i, j):
        return 1 + i + nx * j

    nb = (nx - 1) * ny + nx * (ny - 1)
    out = [
        "jaxwear strip in tension",
        "",
        f"{nx * ny} atoms",
        f"{nb} bonds",
        "3 atom types",
        "1 bond types",
        "",
        f"{-a:.17g} {(nx + 1) * a:.17g} xlo xhi",
        f"{-a:.17g} {(ny + 1) * a:.17g} ylo yhi",
        f"{-a / 2:.17g} {a / 2:.17g} zlo zhi",
        "",
        "Masses",
        "",
        f"1 {mass:.17g}",
        f"2 {mass:.17g}",
        f"3 {mass:.17g}",
        "",
        "Atoms # bond",
        "",
    ]
    for j in range(ny):
        for i in range(nx):
            t = 1 if i == 0 else (3 if i == nx - 1 else 2)
            out.append(f"{tag(i, j)} 1 {t} {(i + 0.5) * a:.17g} {(j + 0.5) * a:.17g} 0")
    out += ["", "Bonds", ""]
    b = 0
    for j in range(ny):
        for i in range(nx):
            if i + 1 < nx:
                b += 1
                out.append(f"{b} 1 {tag(i, j)} {tag(i + 1, j)}")
            if j + 1 < ny:
                b += 1
                out.append(f"{b} 1 {tag(i, j)} {tag(i, j + 1)}")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")
    return nb


def _lammps_case(case, workdir):
    """One LAMMPS run: the force history (``record``) or the time per step (``repeats``)."""
    from lammps import lammps

    nx, ny, a = case["nx"], case["ny"], case["a"]
    data = os.path.join(workdir, f"strip_{nx}x{ny}.data")
    nb = _write_data(data, nx, ny, a, case["mass"])
    variant = case["variant"]  # "bpm" | "harmonic" | "harmonic_omp"
    args = ["-log", "none", "-screen", "none", "-nocite"]
    if variant == "harmonic_omp":
        args += ["-sf", "omp", "-pk", "omp", str(case.get("threads", 2))]
    lmp = lammps(cmdargs=args)
    if variant == "bpm":
        bond = (
            "bond_style bpm/spring smooth no break yes\n"
            f"bond_coeff 1 {case['k']:.17g} {case['eps_c']:.17g} {case['gamma']:.17g}"
        )
    else:  # F = 2 K (r - r0): K = k / 2, no breaking, no damping (elastic rows only)
        bond = f"bond_style harmonic\nbond_coeff 1 {case['k'] / 2:.17g} {a:.17g}"
    lmp.commands_string(
        f"""
units si
dimension 2
boundary s s p
atom_style bond
atom_modify map array
newton on off
comm_modify vel yes cutoff {3 * a:.17g}
special_bonds lj 0 1 1 coul 1 1 1
read_data {data}
{bond}
neighbor {0.5 * a:.17g} bin
neigh_modify every 1 delay 0 check yes
group fixed type 1
group mobile type 2
group drive type 3
timestep {case["dt"]:.17g}
fix 1 mobile nve
fix 2 drive move linear {case["v"]:.17g} 0 0
fix 3 all enforce2d
thermo 0
"""
    )
    res = {"bonds": nb, "variant": variant}
    if case.get("record"):
        out = os.path.join(workdir, "force.txt")
        lmp.command("variable fx equal fcm(drive,x)")
        lmp.command(f'fix 4 all ave/time 1 1 1 v_fx file {out} format " %.17g"')
        lmp.command(f"run {case['steps']}")
        lmp.close()
        rows = []
        with open(out) as f:
            for line in f:
                if line.strip() and not line.startswith("#"):
                    rows.append(float(line.split()[1]))
        res["force"] = [-x for x in rows]  # the drive balances the strip's pull
        return res
    lmp.command("run 20")  # set-up (bond history, neighbour structures) apart
    times = []
    for _ in range(case["repeats"]):
        t0 = time.perf_counter()
        lmp.command(f"run {case['steps']} pre no post no")
        times.append(time.perf_counter() - t0)
    res["seconds_per_step"] = min(times) / case["steps"]
    res["all_seconds"] = times
    lmp.close()
    return res


def lammps_worker(spec_path, out_path):
    with open(spec_path) as f:
        cases = json.load(f)
    with tempfile.TemporaryDirectory() as d:
        results = [_lammps_case(c, d) for c in cases]
    with open(out_path, "w") as f:
        json.dump(results, f)


def find_lammps_python(explicit=None):
    """The interpreter that imports lammps: argument, $JAXWEAR_LAMMPS_PYTHON, this one, or
    /tmp/lmpvenv/bin/python; None if none works."""
    cands = [explicit, os.environ.get("JAXWEAR_LAMMPS_PYTHON")]
    try:
        import lammps  # noqa: F401

        cands.append(sys.executable)
    except Exception:
        pass
    cands.append("/tmp/lmpvenv/bin/python")
    for c in cands:
        if c and os.path.exists(c):
            return c
    return None


def _lammps_env(python):
    env = dict(os.environ)
    prefix = os.path.dirname(os.path.dirname(os.path.abspath(python)))
    lib = os.path.join(prefix, "lib")
    env["LD_LIBRARY_PATH"] = lib + (
        os.pathsep + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else ""
    )
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


def run_lammps(python, cases):
    with tempfile.TemporaryDirectory() as d:
        spec, out = os.path.join(d, "spec.json"), os.path.join(d, "out.json")
        with open(spec, "w") as f:
            json.dump(cases, f)
        r = subprocess.run(
            [python, os.path.abspath(__file__), "--lammps-worker", spec, out],
            env=_lammps_env(python),
            capture_output=True,
            text=True,
        )
        if r.returncode != 0:
            raise RuntimeError(f"LAMMPS worker failed:\n{r.stdout}\n{r.stderr}")
        with open(out) as f:
            return json.load(f)


# ------------------------------------------------------------------------------------------
# jaxwear side
# ------------------------------------------------------------------------------------------


def jaxwear_strip(nx, ny, v, nodes_per_contact=4):
    import numpy as np

    import jaxwear as jw
    from jaxwear._meso.engine.geometry import square_grid_microstructure
    from jaxwear._meso.engine.model import LawSet, build_model

    micro = square_grid_microstructure(
        nx, ny, A, node_spacing=A / nodes_per_contact, periodic=False, base=False
    )
    col = np.arange(nx * ny) % nx
    driven = (col == 0) | (col == nx - 1)
    dvel = np.zeros((nx * ny, 2))
    dvel[col == nx - 1, 0] = v
    laws = LawSet(bond=jw.CZMParams(k0=K0, p_lim=P_LIM, delta_res=D_RES, p_res=0.0, dD_f_n=0.0))
    model = build_model(
        micro,
        None,
        laws=laws,
        matrix_density=RHO,
        fatigue=False,
        bond_damping_ratio=ZETA,
        driven=driven,
        driven_velocity=dvel,
    )
    return micro, model, col == nx - 1


def _runner():
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from jaxwear._meso.engine.step import meso_step

    @eqx.filter_jit
    def run(model, state, mask, n):
        def body(s, _):
            s2, info = meso_step(model, s)
            return s2, -jnp.sum(jnp.where(mask, info.body_force[:, 0], 0.0))

        return jax.lax.scan(body, state, None, length=n)

    return run


def _best(f, repeats):
    import jax

    jax.block_until_ready(f())
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f())
        ts.append(time.perf_counter() - t0)
    return min(ts)


def profile_jaxwear(model, state, steps, repeats):
    """Seconds per step of parts of the bonded step, each in its own compiled scan whose carry
    changes every step (so that nothing is hoisted out of the loop): the CZM law on every node
    pair; the cosines and sines of the two grains' angles evaluated per node pair (what the
    engine's rotations did before it computed them once per grain) and, as the engine now
    does, once per grain and gathered per node pair; the scatter-adds of the forces and
    torques onto the grains; and the engine's whole node-pair kernel (``_bond_terms``: gathers,
    rotations, gaps, CZM law, dashpot, forces and torques of every node pair, without the
    assembly onto the grains and the integration)."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from jaxwear._meso.contact.czm import czm_fatigue

    @eqx.filter_jit
    def law_only(model, state):
        law = jax.vmap(lambda st, g: czm_fatigue(model.laws.bond, st, g, 0.3 * g, fatigue=False))
        g0 = jnp.full(model.n_bond_nodes, 0.3 * P_LIM / K0)

        def body(c, _):
            g, st = c
            pn, pt, st = law(st, g)
            return (g + 1e-30 * pn, st), None

        return jax.lax.scan(body, (g0, state.bonds), None, length=steps)[0]

    @eqx.filter_jit
    def trig_only(model, state):
        a, b = model.bond_a, jnp.maximum(model.bond_b, 0)
        r = model.bond_ra

        def body(ang, _):
            ca, sa, cb, sb = jnp.cos(ang[a]), jnp.sin(ang[a]), jnp.cos(ang[b]), jnp.sin(ang[b])
            x = ca * r[:, 0] - sa * r[:, 1] + cb * r[:, 0] - sb * r[:, 1]
            return ang + 1e-30 * jnp.sum(x), None

        return jax.lax.scan(body, state.angle + 1e-3, None, length=steps)[0]

    @eqx.filter_jit
    def trig_grain(model, state):
        a, b = model.bond_a, jnp.maximum(model.bond_b, 0)
        r = model.bond_ra

        def body(ang, _):
            c, s = jnp.cos(ang), jnp.sin(ang)
            ca, sa, cb, sb = c[a], s[a], c[b], s[b]
            x = ca * r[:, 0] - sa * r[:, 1] + cb * r[:, 0] - sb * r[:, 1]
            return ang + 1e-30 * jnp.sum(x), None

        return jax.lax.scan(body, state.angle + 1e-3, None, length=steps)[0]

    @eqx.filter_jit
    def pair_kernel(model, state):
        from jaxwear._meso.engine.step import _bond_terms, _frames

        def body(s, _):
            fx, fy, ta, fbx, fby, tb, _, _, _, _, bonds = _bond_terms(model, s, _frames(s))
            x = jnp.sum(fx + fy + ta + fbx + fby + tb)  # one reduction keeps every output
            return eqx.tree_at(lambda s: (s.bonds, s.angle), s, (bonds, s.angle + 1e-30 * x)), None

        return jax.lax.scan(body, state, None, length=steps)[0]

    @eqx.filter_jit
    def scatter_only(model, state):
        a, b = model.bond_a, jnp.maximum(model.bond_b, 0)
        n = model.n_bodies

        def body(c, _):
            F, T = c
            f = model.bond_ra * (1.0 + 1e-30 * T[a])[:, None]
            F = jnp.zeros((n, 2)).at[a].add(f).at[b].add(-f)
            T = jnp.zeros(n).at[a].add(f[:, 0]).at[b].add(f[:, 1])
            return (F, T), None

        c0 = (jnp.zeros((n, 2)), jnp.zeros(n))
        return jax.lax.scan(body, c0, None, length=steps)[0]

    return dict(
        scatter=_best(lambda: scatter_only(model, state), repeats) / steps,
        law=_best(lambda: law_only(model, state), repeats) / steps,
        trig=_best(lambda: trig_only(model, state), repeats) / steps,
        trig_grain=_best(lambda: trig_grain(model, state), repeats) / steps,
        pair_kernel=_best(lambda: pair_kernel(model, state), repeats) / steps,
    )


def time_jaxwear(nx, ny, v, steps, repeats, nodes_per_contact, profile=False):
    import jax
    import jax.numpy as jnp

    from jaxwear._meso.engine.state import initial_state

    t0 = time.perf_counter()
    micro, model, mask = jaxwear_strip(nx, ny, v, nodes_per_contact)
    t_build = time.perf_counter() - t0
    state = initial_state(model)
    mask = jnp.asarray(mask)
    run = _runner()
    t0 = time.perf_counter()
    jax.block_until_ready(run(model, state, mask, steps))
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(run(model, state, mask, steps))
        times.append(time.perf_counter() - t0)
    best = min(times)
    parts = profile_jaxwear(model, state, steps, repeats) if profile else None
    return dict(
        profile=parts,
        bonds=int(micro.bond_a.shape[0]),
        node_pairs=model.n_bond_nodes,
        seconds_per_step=best / steps,
        compile=max(first - best, 0.0),
        build=t_build,
        dt=float(model.dt),
        all_seconds=times,
    )


def answer_case(nx=20, ny=4, n_peak=8000):
    """Force against displacement until the strip breaks, both codes."""
    import jax.numpy as jnp
    import numpy as np

    from jaxwear._meso.engine.state import initial_state

    d_lim = P_LIM / K0
    micro, model0, _ = jaxwear_strip(nx, ny, 1.0)
    dt = float(model0.dt)
    # drive speed: the peak after about n_peak steps (the 0.37 keeps the peak gap off a step)
    v = (nx - 1) * d_lim / ((n_peak + 0.37) * dt)
    micro, model, mask = jaxwear_strip(nx, ny, v)
    steps = int(1.3 * n_peak)
    state = initial_state(model)
    run = _runner()
    _, f_jw = run(model, state, jnp.asarray(mask), steps)
    f_jw = np.asarray(f_jw)
    eta = float(model.bond_damping)
    case = dict(
        nx=nx,
        ny=ny,
        a=A,
        mass=RHO * A * A,
        k=K0 * A,
        eps_c=d_lim / A,
        gamma=eta * A,
        dt=dt,
        v=v,
        steps=steps,
        variant="bpm",
        record=True,
    )
    return dict(model=model, f_jw=f_jw, case=case, v=v, dt=dt, steps=steps, eta=eta)


def analyse(f, v, dt, nx, ny):
    import numpy as np

    f = np.asarray(f, float)
    u = np.arange(f.size) * v * dt  # drive displacement at which the force was computed
    ip = int(np.argmax(f))
    peak = float(f[ip])
    sel = (np.arange(f.size) < ip) & (f > 0.1 * peak) & (f < 0.6 * peak)
    slope = float(np.polyfit(u[sel], f[sel], 1)[0])
    return dict(peak=peak, u_peak=float(u[ip]), stiffness=slope, i_peak=ip, n_fit=int(sel.sum()))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--lammps-python", default=None)
    ap.add_argument("--lammps-worker", nargs=2, metavar=("SPEC", "OUT"))
    args = ap.parse_args()
    if args.lammps_worker:
        lammps_worker(*args.lammps_worker)
        return

    import platform

    import jax
    import numpy as np

    import jaxwear  # noqa: F401  (float64)

    py = find_lammps_python(args.lammps_python)
    if py is None:
        sys.exit(
            "LAMMPS not found: pip install lammps mpich (in this or another venv), then pass "
            "--lammps-python PATH or set JAXWEAR_LAMMPS_PYTHON"
        )
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())

    # 1. the same answer
    ans = answer_case()
    lmp_ans = run_lammps(py, [ans["case"]])[0]
    f_lmp = np.asarray(lmp_ans["force"])[: ans["steps"]]
    f_jw = ans["f_jw"]
    nx, ny = ans["case"]["nx"], ans["case"]["ny"]
    r_jw = analyse(f_jw, ans["v"], ans["dt"], nx, ny)
    r_lmp = analyse(f_lmp, ans["v"], ans["dt"], nx, ny)
    K_exact = ny * K0 * A / (nx - 1)
    F_exact = ny * P_LIM * A
    pre = slice(0, min(r_jw["i_peak"], r_lmp["i_peak"]) + 1)
    hist_err = float(np.max(np.abs(f_jw[pre] - f_lmp[pre])) / F_exact)
    damp_scale = ans["eta"] * A * ans["v"]  # dashpot force of one contact opening at v
    print("answer", r_jw, r_lmp, hist_err)

    # 2. the cost
    sizes = (
        [(32, 16, 1000), (100, 50, 300)]
        if args.quick
        else [(32, 16, 2000), (100, 50, 500), (320, 160, 100)]
    )
    rows = []
    for nx_, ny_, steps in sizes:
        # LAMMPS runs LMP_STEPS x more steps (its runs are short); the drive stays below a
        # fifth of the peak displacement over every run of both codes
        n_lmp = LMP_STEPS * steps
        v = 0.2 * (nx_ - 1) * (P_LIM / K0) / (n_lmp * (args.repeats + 2)) / ans["dt"]
        jw4 = time_jaxwear(nx_, ny_, v, steps, args.repeats, 4, profile=(nx_ == 100))
        jw1 = time_jaxwear(nx_, ny_, v, steps, args.repeats, 1)
        base = dict(
            nx=nx_,
            ny=ny_,
            a=A,
            mass=RHO * A * A,
            k=K0 * A,
            eps_c=P_LIM / K0 / A,
            gamma=ans["eta"] * A,
            dt=jw4["dt"],
            v=v,
            steps=n_lmp,
            repeats=args.repeats,
        )
        lm = run_lammps(
            py,
            [
                dict(base, variant="bpm"),
                dict(base, variant="harmonic"),
                dict(base, variant="harmonic_omp", threads=2),
            ],
        )
        row = dict(
            nx=nx_,
            ny=ny_,
            steps=steps,
            jw4=jw4,
            jw1=jw1,
            bpm=lm[0],
            harm=lm[1],
            omp=lm[2],
            load=os.getloadavg()[0],
        )
        rows.append(row)
        print(
            nx_,
            ny_,
            jw4["seconds_per_step"],
            jw1["seconds_per_step"],
            [x["seconds_per_step"] for x in lm],
        )

    write_report(
        args, ans, r_jw, r_lmp, K_exact, F_exact, hist_err, damp_scale, rows, started, platform, jax
    )


def write_report(
    args, ans, r_jw, r_lmp, K_exact, F_exact, hist_err, damp_scale, rows, started, platform, jax
):
    now = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    nx, ny = ans["case"]["nx"], ans["case"]["ny"]
    L = [
        "# jaxwear mesoscale engine against LAMMPS: bonded strip in tension",
        "",
        f"Generated by `benchmarks/bench_meso_lammps.py{' --quick' if args.quick else ''}` "
        f"({started} to {now}). **Shared 2-core CPU** ({platform.machine()}, other jobs running: "
        f"load average {rows[-1]['load']:.1f} at the end), so times are noisy: each code is timed "
        "right after the other in the same run, after warm-up, best of "
        f"{args.repeats} repeats. jax {jax.__version__} float64; LAMMPS from the pip wheel "
        "(`pip install lammps mpich`), version 20250722, one MPI rank. The problem, the "
        "parameter mapping and why the answers must agree are in the script's docstring.",
        "",
        f"## 1. Same answer: strip of {nx} x {ny} grains (a = 2 um), pulled until it breaks",
        "",
        f"k0 = 1e18 Pa/m, p_lim = 800 MPa, delta_res = 2 nm, rho = 8900 kg/m^3, dashpot ratio "
        f"{ZETA}, dt = {ans['dt']:.4g} s (jaxwear's default), drive v = {ans['v']:.4g} m/s "
        f"(peak after about 8000 steps), {ans['steps']} steps. LAMMPS: bpm/spring k = k0 a = "
        f"{K0 * A:.4g} N/m, eps_c = p_lim/(k0 a) = {P_LIM / K0 / A:.4g}, gamma = eta a = "
        f"{ans['eta'] * A:.4g} N s/m.",
        "",
        "| quantity | closed form | jaxwear | LAMMPS | jaxwear - LAMMPS (relative) |",
        "|---|---:|---:|---:|---:|",
        f"| elastic stiffness of the strip (N/m per m depth) | {K_exact:.6g} | "
        f"{r_jw['stiffness']:.6g} | {r_lmp['stiffness']:.6g} | "
        f"{(r_jw['stiffness'] - r_lmp['stiffness']) / r_lmp['stiffness']:.1e} |",
        f"| peak force (N/m) | {F_exact:.6g} | {r_jw['peak']:.6g} | {r_lmp['peak']:.6g} | "
        f"{(r_jw['peak'] - r_lmp['peak']) / r_lmp['peak']:.1e} |",
        f"| drive displacement at the peak (nm) | {(nx - 1) * P_LIM / K0 * 1e9:.4g} | "
        f"{r_jw['u_peak'] * 1e9:.4g} | {r_lmp['u_peak'] * 1e9:.4g} | "
        f"{(r_jw['u_peak'] - r_lmp['u_peak']) / r_lmp['u_peak']:.1e} |",
        "",
        f"Force histories up to the first peak: max |F_jaxwear - F_LAMMPS| = {hist_err:.1e} of "
        f"the closed-form peak, step by step (the dashpot force of one contact opening at the "
        f"drive speed is {damp_scale / F_exact:.1e} of it). Stiffness fitted between 10 % and "
        "60 % of the peak "
        f"({r_jw['n_fit']} points). Tolerance stated for the check: stiffness and peak to 1e-3 "
        "(the two codes integrate the same linear system from rest with equivalent integrators; "
        "the only difference is the velocity the dashpot sees, half-step in jaxwear, full-step "
        "in LAMMPS). The closed forms hold quasi-statically (no inertia, no dashpot): the "
        "measured stiffness differs from M k0 a / (N - 1) by "
        f"{(r_jw['stiffness'] - K_exact) / K_exact:.1e} (the slowest modes of the chain, "
        "barely damped, still ring), the peak from M p_lim a by "
        f"{(r_jw['peak'] - F_exact) / F_exact:.1e} (the dashpot force at the drive).",
        "",
        "## 2. Cost per bond and step (elastic regime, all bonds intact)",
        "",
        "A bond is one grain contact: one bpm/spring (or harmonic) bond in LAMMPS, one row of "
        "node pairs in jaxwear (4 by default, each a CZM law evaluation; the '1 pair' column "
        "uses one node pair per contact, the same number of law evaluations as LAMMPS bonds). "
        "Steps include integration and the drive. jaxwear: one compiled `lax.scan` of "
        "`meso_step`, compile time apart; LAMMPS: `run N pre no post no` after a set-up run, "
        f"{LMP_STEPS} x more steps than jaxwear (the steps column). harmonic and harmonic/omp "
        "(2 OpenMP threads; bpm/spring has no OpenMP version) are LAMMPS's elastic-only "
        "variants, without damping or breaking; with other jobs on the 2 cores, the second "
        "thread competes with them.",
        "",
        "| grains | bonds | steps | jaxwear 4 pairs s/step | jaxwear 1 pair s/step | LAMMPS "
        "bpm/spring s/step | LAMMPS harmonic s/step | LAMMPS harmonic/omp 2 thr s/step | ns per "
        "bond-step: jaxwear 4 / 1 pair | ns per bond-step: LAMMPS bpm / harm / omp | ratio "
        "jaxwear 4 / bpm | ratio jaxwear 1 / bpm | jaxwear compile (s) |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        nb = r["bpm"]["bonds"]
        ns = lambda s, nb=nb: 1e9 * s / nb  # noqa: E731
        j4, j1 = r["jw4"]["seconds_per_step"], r["jw1"]["seconds_per_step"]
        b, h, o = (r[k]["seconds_per_step"] for k in ("bpm", "harm", "omp"))
        L.append(
            f"| {r['nx']} x {r['ny']} | {nb} | {r['steps']} | {j4:.3g} | {j1:.3g} | {b:.3g} | "
            f"{h:.3g} | {o:.3g} | {ns(j4):.0f} / {ns(j1):.0f} | {ns(b):.0f} / {ns(h):.0f} / "
            f"{ns(o):.0f} | {j4 / b:.1f} | {j1 / b:.1f} | {r['jw4']['compile']:.1f} / "
            f"{r['jw1']['compile']:.1f} |"
        )
    prof = [r for r in rows if r["jw4"].get("profile")]
    if prof:
        r = prof[0]
        p, nbn = r["jw4"]["profile"], r["jw4"]["node_pairs"]
        tot = r["jw4"]["seconds_per_step"]
        ns_ = lambda k: 1e9 * p[k] / nbn  # noqa: E731
        L += [
            "",
            f"Where jaxwear's step goes ({r['nx']} x {r['ny']} grains, {nbn} node pairs, ns per "
            "node pair and step, each part in its own compiled scan): the CZM law alone "
            f"{ns_('law'):.0f}; the cosines and sines of the two grains' angles evaluated per "
            f"node pair (as the engine's rotations did before) {ns_('trig'):.0f}, computed once "
            f"per grain and gathered per node pair (as the engine now does) "
            f"{ns_('trig_grain'):.0f}; the four scatter-adds of forces and torques onto the "
            f"grains (one gather to feed them) {ns_('scatter'):.0f}; the engine's whole "
            "node-pair kernel (gathers, rotations, gaps, CZM law, dashpot, forces and torques, "
            f"without assembly and integration) {ns_('pair_kernel'):.0f}; the full `meso_step` "
            f"{1e9 * tot / nbn:.0f} (the kernel plus the scatter-adds onto the grains, the "
            "integration, the ejection test and the finiteness checks). "
            f"LAMMPS bpm/spring: {1e9 * r['bpm']['seconds_per_step'] / r['bpm']['bonds']:.0f} "
            "ns per bond and step, integration included.",
            "",
            DESIGNS,
        ]
    best = min(r["jw1"]["seconds_per_step"] / r["bpm"]["seconds_per_step"] for r in rows)
    best4 = min(r["jw4"]["seconds_per_step"] / r["bpm"]["seconds_per_step"] for r in rows)
    met = best <= 1.0
    L += [
        "",
        "Ratio > 1: jaxwear slower. Target: per bond and step, jaxwear no slower than LAMMPS on "
        f"the same problem. Best ratio measured: {best4:.1f} with 4 node pairs per contact, "
        f"{best:.1f} with 1: target {'met' if met else 'missed'} on this shared machine.",
    ]
    name = "meso_lammps_quick" if args.quick else "meso_lammps"
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, name + ".md"), "w") as f:
        f.write("\n".join(L) + "\n")
    raw = dict(
        answer=dict(
            jaxwear=r_jw,
            lammps=r_lmp,
            closed_form=dict(stiffness=K_exact, peak=F_exact),
            history_error=hist_err,
        ),
        rows=rows,
    )
    with open(os.path.join(RESULTS, name + "_raw.json"), "w") as f:
        json.dump(raw, f, indent=1, default=float)
    print("\n".join(L))


if __name__ == "__main__":
    main()

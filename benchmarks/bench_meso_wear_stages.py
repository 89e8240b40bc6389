"""Wear stages, p_lim and dD_f on the reduced RVE (thesis C.2): how far the CPU reaches.

Three groups of runs of the default reduced RVE of ``jaxwear/_meso/engine/scene.py``
(L_x = 40 um, h_m = 8 um, 60 grains, 10 debris grains in h_TB = 12 um, p_n = 3.4 MPa, v_t = 50 m/s):

1. ``flow``: why the debris layer does not flow. Short runs (``FLOW_STEPS``) of the default scene
   and of variants (impact law without its unloading branch, ``zeta = 1``; debris contact
   stiffness x10; a workpiece 100x heavier; 40 smaller debris; a rigid asperity of the
   workpiece, :func:`add_teeth`; a rough (sinusoidal) workpiece under pressure control,
   ``[workpiece] amplitude / wavelength`` of the scene); for each: the debris mean
   x-velocity / v_t over the second half and the workpiece's mean tangential force / (p_n L)
   (from the drive's work, ``mu_eff``).
2. ``sweep``: p_lim = 800 MPa, dD_f = ``SWEEP`` (1/Pa) under the flat workpiece (the thesis's
   loading), with the deep asperity and under the rough workpiece (the third-body set-up: the
   sinusoid A = 1 um, lambda = 10 um of ``SETUP_SCENE``, pressure-controlled, no tooth; its runs
   go in segments of ``SEGMENT`` steps and stop at ``--deadline``) (``SETUPS``),
   ``SWEEP_STEPS`` steps: wear level z_w(t),
   damage level z_d(t), damaged / ejected grains; the wear rate after the incubation (ejected
   grains per us after the first ejection; the least-squares slope of z_w with its standard
   error beside it) and a power law ``rate = chi_1 dD_f^chi_2`` fitted in log-log (chi_2 with its
   standard error), beside the thesis's chi_2 = 0.4363 (Fig. C-30, dD_f = 1e-4 ... 1e-1 MPa^-1).
3. ``plim``: p_lim = 50 MPa at ``PLIM_DDF`` (and, for the set-ups of ``PLIM_SWEEP``, at further
   dD_f: a 50 MPa sweep with its own power law, stored under ``plim_sweep``; figures
   ``meso_wear_stages_rough_p50sweep_{curves,powerlaw}.png``) against the sweeps' 800 MPa runs at
   the same dD_f:
   damaged / ejected counts, matrix grains detached but still in the system (the thesis's matrix
   grains in the third body), where the damage sits (mean grain damage against depth).
4. ``hm``: the matrix thickness h_m (thesis Annex IV: 10 and 20 um) at ``HM_DDF``, p_lim = 800
   MPa, the deep tooth, the cases ``HM_CASES`` (h_m, steps, seed): same L_x and grain-size law
   (so h_m = 16 um holds about twice the grains of 8 um). The tooth's depth is measured from the
   matrix surface: h_m = 8 um, 15000 steps, seed 1 is the sweep's run (drop 2.5 um, reused when
   the JSON holds it); the others' tooth is lowered so that its lowest point is as far below
   their surface as in that run. Per h_m: grains, first ejection, ejections / us after it, fraction
   ejected, max bond damage, mean damage of the grains left within the tooth's reach and below
   it; stored under ``hm`` in the same JSON, table in section 4 of the same report, figures
   ``meso_wear_stages_hm.png`` and ``meso_wear_stages_hm{4,8,16}_frames.png``.

Each case is stored in ``meso_wear_stages.json`` as it finishes and skipped when the JSON already
holds it with the same scene (``--only`` runs one group; ``--redo`` reruns); the table and the
figures are rebuilt from the JSON every time.

    .venv/bin/python benchmarks/bench_meso_wear_stages.py [--quick] [--only flow|sweep|plim|hm]
        [--redo] [--report-only] [--setup flat|asperity|rough] [--deadline 2026-12-16T22:31]

writes ``benchmarks/results/meso_wear_stages.md`` / ``.json`` and the figures
``meso_wear_stages_{flat,asperity,rough}_curves.png``, ``meso_wear_stages_asperity_powerlaw.png``,
``meso_wear_stages_{flat,asperity,rough}_p{800,50}_frames.png``, ``meso_wear_stages_depth.png``,
``meso_wear_stages_hm.png``, ``meso_wear_stages_hm{4,8,16}_frames.png``
(``--quick``: a small subset, files ``meso_wear_stages_quick*``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import platform
import time
from pathlib import Path

import numpy as np

import jaxwear  # noqa: F401  (x64)
from jaxwear._meso.engine.outputs import (
    fit_steady_rate,
    grain_damage,
    plot_frames,
    wear_history,
)
from jaxwear._meso.engine.run import Frame, frame_of, meso_simulate
from jaxwear._meso.engine.scene import build_scene, load_scene
from jaxwear._meso.engine.state import initial_state

OUT = Path(__file__).resolve().parent / "results"
THESIS_CHI2 = 0.4363

FLOW_STEPS = 10000
# name: (scene overrides, teeth, drop (m), tooth selection)
FLOW = {
    "flat workpiece, default (Tab. C-6: impact MC zeta = 0.1)": ({}, 0, 0.0, ""),
    "flat, impact MC without unloading branch (zeta = 1)": (
        {"friction": {"zeta": 1.0}},
        0,
        0.0,
        "",
    ),
    "flat, debris contact stiffness x10": ({"friction": {"k0": 8.36e15}}, 0, 0.0, ""),
    "flat, workpiece 100x heavier": ({"loading": {"workpiece_mass": 6.48e-6}}, 0, 0.0, ""),
    "flat, 40 smaller debris (d_d = 2.7 um, h_TB / d_d = 4.5)": (
        {"debris": {"mean_diameter": 5e-6, "std": 1.35e-6, "n_grains": 40}},
        0,
        0.0,
        "",
    ),
    "asperity: shallow tooth, 0.5 um below the plane": ({}, 1, 0.5e-6, "shallow"),
    "asperity: shallow tooth, 1.5 um below the plane": ({}, 1, 1.5e-6, "shallow"),
    "asperity: deep tooth, 2.5 um below the plane": ({}, 1, 2.5e-6, "highest"),
    "rough workpiece: sinusoid A = 0.5 um, lambda = 10 um": (
        {"workpiece": {"amplitude": 0.5e-6, "wavelength": 10e-6}},
        0,
        0.0,
        "",
    ),
    "rough workpiece: sinusoid A = 1 um, lambda = 10 um": (
        {"workpiece": {"amplitude": 1e-6, "wavelength": 10e-6}},
        0,
        0.0,
        "",
    ),
    "rough workpiece: sinusoid A = 0.5 um, lambda = 5 um": (
        {"workpiece": {"amplitude": 0.5e-6, "wavelength": 5e-6}},
        0,
        0.0,
        "",
    ),
}
# the three workpieces of the sweeps: (teeth, drop, selection); "rough": the third-body set-up,
# the sinusoidal workpiece (SETUP_SCENE) under pressure control, no tooth
SETUPS = {
    "flat": (0, 0.0, ""),
    "asperity": (1, 2.5e-6, "highest"),
    "rough": (0, 0.0, ""),
}
# scene overrides of a set-up, beside dD_f / p_lim
SETUP_SCENE = {"rough": {"workpiece": {"amplitude": 1e-6, "wavelength": 10e-6}}}
# run order (the rough runs: PLIM_DDF first, its 50 MPa partner right after, then the others)
SWEEP = {
    "flat": [1e-6, 1e-5, 1e-4],
    "asperity": [1e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4],
    "rough": [1e-5, 1e-4, 1e-6, 1e-7],
}  # 1/Pa
SWEEP_STEPS = {"flat": 20000, "asperity": 15000, "rough": 300000}
# the rough runs are cut in segments of this many steps; past --deadline (UTC) a run stops at
# the end of a segment and is stored as it is ("truncated")
SEGMENT = 50000
SAVE_EVERY = 500
PLIM_DDF = 1e-5
# p_lim = 50 MPa at further dD_f (1/Pa), beside the plim run at PLIM_DDF: a power law at 50 MPa
# (same steps as the set-up's sweep; stored under "plim_sweep")
PLIM_SWEEP = {"rough": [1e-4, 1e-6, 1e-7, 3e-5, 3e-6]}
# matrix thickness (Annex IV): dD_f, h_m values (m), steps; the tooth as in SETUPS["asperity"]
HM_DDF = 1e-5
HM_REF = (8e-6, 15000, 1)  # (h_m, steps, seed): the sweep's run; it sets the tooth's depth
HM_CASES = [
    HM_REF,
    (16e-6, 15000, 1),
    (4e-6, 15000, 1),
    (16e-6, 30000, 1),
    (8e-6, 30000, 1),
    (8e-6, 15000, 2),
    (16e-6, 15000, 2),
    (8e-6, 30000, 2),
    (16e-6, 30000, 2),
]
# cell capacity of the runs beside the reference: with the default 24 a debris cell overflowed
# (25 segments at h_m = 4 um, step 13500; 46-59 in the 30000-step runs, the ejected grains
# crowding); array sizes only: the counts up to the overflow were the same
HM_NUMERICS = {"cell_capacity": 96}
# (h_m, seed): h_m = 16 um, seed 2 has a matrix cell of 65 segments at step 0 (> 64)
HM_NUMERICS_EXTRA = {(16e-6, 2): {"cell_capacity_matrix": 96}}
HM_WINDOW = 4  # frame intervals of the peak ejection rate

QUICK_FLOW = {k: FLOW[k] for k in list(FLOW)[:1]}
QUICK_SWEEP = {"flat": [1e-5], "asperity": [1e-6, 1e-5, 1e-4], "rough": [1e-5]}
QUICK_STEPS = {"flat": 5000, "asperity": 6000, "rough": 5000}
QUICK_FLOW_STEPS = 4000
QUICK_HM_CASES = [(8e-6, 6000, 1), (16e-6, 6000, 1)]


def _scene(over, steps, every):
    over = json.loads(json.dumps(over))
    over.setdefault("scene", {}).update(steps=steps, save_every=every)
    return over


def _frame_dict(f: Frame):
    return dict(
        step=f.step,
        time=f.time,
        position=f.position.tolist(),
        angle=f.angle.tolist(),
        active=f.active.tolist(),
        damage=f.damage.tolist(),
        workpiece=f.workpiece.tolist(),
        work=f.work,
    )


def _as_frame(d):
    return Frame(
        step=d["step"],
        time=d["time"],
        position=np.asarray(d["position"]),
        angle=np.asarray(d["angle"]),
        active=np.asarray(d["active"], bool),
        damage=np.asarray(d["damage"]),
        workpiece=np.asarray(d["workpiece"]),
        work=d["work"],
        workpiece_force=np.zeros(2),
        n_contacts=0,
        n_builds=0,
    )


def flow_stats(model, frames, exclude=()):
    """Debris mean x-velocity (m/s) and mu_eff = mean tangential force of the plane / (p_n L) over
    the second half (free debris only: the `exclude` grains, teeth, left out)."""
    nm, L, v = model.n_matrix, model.length, float(model.velocity)
    k0 = len(frames) // 2
    t = np.array([f.time for f in frames])
    P = np.array([f.position[nm:, 0] for f in frames])
    dx = np.diff(P, axis=0)
    dx -= L * np.round(dx / L)
    vx = dx[k0:].sum(0) / (t[-1] - t[k0])
    vx = np.delete(vx, list(exclude))
    wy = np.array([f.workpiece[1] for f in frames])
    W = np.array([f.work for f in frames])
    f_load = -float(model.pressure) * L
    drive = (W[-1] - W[k0]) - f_load * (wy[-1] - wy[k0])
    fx = drive / (v * (t[-1] - t[k0]))  # the drive's force, = -(the debris' x force on it)
    return dict(
        debris_vx=float(vx.mean()),
        debris_vx_ratio=float(vx.mean() / v),
        debris_vx_each=vx.tolist(),
        mu_eff=float(fx / (float(model.pressure) * L)),
    )


def add_teeth(model, state, n_teeth, drop, select="shallow"):
    """Turn the `n_teeth` debris grains reaching highest into asperities of the workpiece:
    rigid, moved at (v_t, 0) (driven, no rotation), lowered by `drop` (m) so that the plane
    keeps pressing on the free debris. **Returns:** (model, state, tooth indices, tooth tops)."""
    import equinox as eqx
    import jax.numpy as jnp

    from jaxwear._meso.engine.kinematics import node_positions

    nm = model.n_matrix
    P = np.asarray(node_positions(model, state.position, state.angle))
    nb = np.asarray(model.node_body)
    top = np.array([P[nb == b, 1].max() for b in range(nm, model.n_bodies)])
    bot = np.array([P[nb == b, 1].min() for b in range(nm, model.n_bodies)])
    # asperities, not columns: among the grains touching the plane (top within 0.2 um of the
    # highest) and taller than 2 um, those reaching least far down (a grain spanning the layer
    # would gouge the matrix at a fixed depth)
    # (select = "shallow"); "highest": the grains reaching highest, whatever their depth
    if select == "highest":
        idx = nm + np.argsort(-top)[:n_teeth]
    else:
        touch = (top > top.max() - 0.2e-6) & (top - bot > 2e-6)
        cand = np.nonzero(touch)[0]
        idx = nm + cand[np.argsort(-bot[cand])][:n_teeth]
    drv = np.asarray(model.driven).copy()
    dvel = np.asarray(model.driven_velocity).copy()
    im, ii = np.asarray(model.inv_mass).copy(), np.asarray(model.inv_inertia).copy()
    drv[idx] = True
    dvel[idx] = [float(model.velocity), 0.0]
    im[idx] = 0.0
    ii[idx] = 0.0
    model = eqx.tree_at(
        lambda m: (m.driven, m.driven_velocity, m.inv_mass, m.inv_inertia),
        model,
        (jnp.asarray(drv), jnp.asarray(dvel), jnp.asarray(im), jnp.asarray(ii)),
    )
    pos = state.position.at[jnp.asarray(idx), 1].add(-drop)
    vel = state.velocity.at[jnp.asarray(idx)].set(jnp.asarray(dvel[idx]))
    om = state.omega.at[jnp.asarray(idx)].set(0.0)
    state = eqx.tree_at(lambda s: (s.position, s.velocity, s.omega), state, (pos, vel, om))
    return model, state, idx, top[idx - nm] - drop, bot[idx - nm] - drop


def run_case(
    over,
    steps,
    every,
    teeth=0,
    drop=1.5e-6,
    settle=2500,
    select="shallow",
    depth=None,
    segment=None,
    deadline=None,
):
    """One run; with `teeth`, the first `settle` steps compact the layer under the flat
    workpiece, then the highest debris become workpiece asperities (:func:`add_teeth`),
    lowered by `drop`, or, with `depth` (m), by what puts the lowest tooth point `depth` below
    the initial matrix surface (y = h_m). Without teeth, `segment` steps per call of
    :func:`meso_simulate`; past `deadline` (a UTC datetime) the run stops after a segment
    (``truncated``; ``steps`` is then the steps done)."""
    cfg = load_scene(_scene(over, steps, every))
    micro, debris, model, info = build_scene(cfg)
    s0 = initial_state(model)
    t0 = time.perf_counter()
    tooth = {}
    truncated, steps_requested = False, steps
    if teeth:
        pre = meso_simulate(model, s0, settle, save_every=every, throw=False)
        if depth is not None:
            *_, bots0 = add_teeth(model, pre.state, teeth, 0.0, select)
            drop = float(bots0.min() - (micro.thickness - depth))
        model2, st, idx, tops, bots = add_teeth(model, pre.state, teeth, drop, select)
        run = meso_simulate(model2, st, steps - settle, save_every=every, throw=False)
        frames = pre.frames + run.frames
        gaps = np.array([f.workpiece[1] for f in run.frames]) - tops.max()
        tooth = dict(
            teeth=[int(i - model.n_matrix) for i in idx],
            select=select,
            drop=drop,
            settle=settle,
            tooth_top=float(tops.max()),
            tooth_bottom=float(bots.min()),
            tooth_clearance=float(bots.min() - micro.thickness),
            plane_gap_min=float(gaps.min()),
            plane_gap_mean=float(gaps.mean()),
            plane_on_tooth_fraction=float(np.mean(gaps < 0)),
        )
        steps_per_second = steps / (pre.run_seconds + run.run_seconds)
        ok, msg = pre.ok and run.ok, pre.message + run.message
    elif segment:
        frames, st, done, secs, ok, msg = [], s0, 0, 0.0, True, ""
        while done < steps and ok:
            if deadline is not None and datetime.datetime.now(datetime.UTC) > deadline:
                msg = f"truncated at the deadline after {done} of {steps} steps"
                break
            n = min(segment, steps - done)
            run = meso_simulate(model, st, n, save_every=every, throw=False)
            frames += run.frames
            st, secs, ok, msg = run.state, secs + run.run_seconds, run.ok, run.message
            done += len(run.frames) * every
            print(f"  {done} steps, {done / max(secs, 1e-9):.0f} steps/s", flush=True)
        truncated = done < steps
        steps = done
        steps_per_second = done / max(secs, 1e-9)
    else:
        run = meso_simulate(model, s0, steps, save_every=every, throw=False)
        frames = run.frames
        steps_per_second, ok, msg = run.steps_per_second, run.ok, run.message
    wall = time.perf_counter() - t0
    hist = wear_history(micro, model, frames, frame_of(s0))
    res = dict(
        scene=over,
        steps=steps,
        save_every=every,
        teeth=teeth,
        tooth=tooth,
        ok=ok,
        message=msg,
        steps_per_second=steps_per_second,
        wall_seconds=wall,
        thickness=float(micro.thickness),
        dt=float(model.dt),
        time=hist.time.tolist(),
        z_w=hist.wear_level.tolist(),
        z_s=hist.surface_level.tolist(),
        z_d=hist.damage_level.tolist(),
        n_damaged=hist.n_damaged.tolist(),
        n_ejected=hist.n_ejected.tolist(),
        ra=hist.ra.tolist(),
        rsk=hist.rsk.tolist(),
        rku=hist.rku.tolist(),
        max_bond_damage=[float(np.max(f.damage)) for f in frames],
        broken_bonds=[int(np.sum(f.damage >= 1)) for f in frames],
        frames_kept={},
        n_matrix=model.n_matrix,
        truncated=truncated,
        steps_requested=steps_requested,
        **flow_stats(model, frames, exclude=tooth.get("teeth", [])),
    )
    # a few frames for the maps (and the last one for the depth profile of damage)
    idx = np.unique(np.linspace(0, len(frames) - 1, 4).round().astype(int))
    res["frames_kept"] = {str(int(i)): _frame_dict(frames[i]) for i in idx}
    res["grain_damage_depth"] = damage_depth(micro, model, frames[-1], s0)
    return res


def damage_depth(micro, model, frame, s0):
    """Grain mean damage against the depth of its reference centroid below the initial surface."""
    nm = model.n_matrix
    dmg, broken = grain_damage(model, frame.damage)
    y0 = np.asarray(model.ref_position)[:nm, 1]
    depth = micro.thickness - y0
    present = frame.active[:nm]
    return dict(
        depth=depth.tolist(), damage=dmg.tolist(), broken=broken.tolist(), present=present.tolist()
    )


def rate_fit(res):
    """Wear rate after the incubation: slope of z_w (m/s) over the frames from the first
    ejection on, with its standard error corrected for correlated frames (None when
    :func:`fit_steady_rate` refuses the window as noise, the reason in ``rate_refused``); also
    the ejected grains per us after it."""
    t = np.asarray(res["time"])
    z = np.asarray(res["z_w"])
    ne = np.asarray(res["n_ejected"])
    first = np.nonzero(ne > 0)[0]
    out = dict(t_incubation=None, rate=None, rate_se=None, ejections_per_us=None, n_fit=0)
    if first.size == 0:
        return out
    i0 = int(first[0])
    out["t_incubation"] = float(t[i0])
    i0 = max(i0 - 1, 0)  # from the last frame before the first ejection
    sel = slice(i0, None)
    ts, zs = t[sel], z[sel]
    out["n_fit"] = int(ts.size)
    if ts.size >= 3 and ts[-1] > ts[0]:
        fit = fit_steady_rate(ts, zs)
        out["rate"] = fit.rate if fit.ok else None
        out["rate_se"] = fit.stderr
        out["rate_refused"] = fit.reason
        out["ejections_per_us"] = float((ne[-1] - ne[i0]) / ((ts[-1] - ts[0]) * 1e6))
    return out


def power_law(x, y):
    """OLS of log y on log x: chi_1, chi_2, SE(chi_2), R^2."""
    lx, ly = np.log(np.asarray(x)), np.log(np.asarray(y))
    n = lx.size
    A = np.c_[lx, np.ones(n)]
    coef, *_ = np.linalg.lstsq(A, ly, rcond=None)
    resid = ly - A @ coef
    sxx = float(((lx - lx.mean()) ** 2).sum())
    se = math.sqrt(float(resid @ resid) / (n - 2) / sxx) if n > 2 else float("nan")
    r2 = 1.0 - float(resid @ resid) / float(((ly - ly.mean()) ** 2).sum())
    return dict(chi1=float(math.exp(coef[1])), chi2=float(coef[0]), chi2_se=se, r2=r2, n=n)


def stages(res, rf):
    """Which of the thesis's stages show in a run (I incubation, II fast wear, III steady)."""
    t = np.asarray(res["time"])
    ne = np.asarray(res["n_ejected"])
    if rf["t_incubation"] is None:
        return "I only (no grain ejected)"
    i0 = int(np.nonzero(ne > 0)[0][0])
    rest = ne[i0:]
    tr = t[i0:]
    if tr.size < 6:
        return "I, then wear starts at the end of the run"
    h = tr.size // 2
    r1 = (rest[h] - rest[0]) / (tr[h] - tr[0])
    r2 = (rest[-1] - rest[h]) / (tr[-1] - tr[h])
    nm = res["n_matrix"]
    if ne[-1] >= 0.9 * nm:
        return "I, II, then the base reached (matrix worn through)"
    if r1 <= 0:
        return "I, a burst at the first ejection, then isolated ejections"
    if r2 < 0.5 * r1:
        return f"I, II (fast), slowing (rate {r2 / max(r1, 1e-30):.2f}x the first half's)"
    if r2 > 1.5 * r1:
        return f"I, II accelerating ({r2 / max(r1, 1e-30):.1f}x the first half's rate)"
    return "I, II at a steady rate (no III yet)"


# ------------------------------------------------------------------ figures


def fig_curves(sweep, path, plim=None, setup="", plim_mpa=800):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rough = setup in SETUP_SCENE
    fig, ax = plt.subplots(1, 3 if rough else 2, figsize=(16 if rough else 11, 4.2))
    cmap = plt.get_cmap("viridis")
    keys = sorted(sweep, key=float)
    for k, key in enumerate(keys):
        r = sweep[key]
        t = np.asarray(r["time"]) * 1e6
        c = cmap(k / max(len(keys) - 1, 1))
        lab = f"dD_f = {float(key) * 1e6:g} MPa$^{{-1}}$"
        ax[0].plot(t, np.asarray(r["z_w"]) * 1e6, color=c, label=lab)
        ax[0].plot(t, np.asarray(r["z_d"]) * 1e6, color=c, ls=":", lw=1)
        ax[1].plot(t, r["n_ejected"], color=c, label=lab)
        ax[1].plot(t, r["n_damaged"], color=c, ls=":", lw=1)
        if rough:
            ax[2].plot(t[1:], r["max_bond_damage"], color=c, label=lab)  # t: initial state first
    if plim is not None:
        t = np.asarray(plim["time"]) * 1e6
        lab = f"p_lim = 50 MPa, dD_f = {PLIM_DDF * 1e6:g} MPa$^{{-1}}$"
        ax[0].plot(t, np.asarray(plim["z_w"]) * 1e6, color="tab:red", label=lab)
        ax[0].plot(t, np.asarray(plim["z_d"]) * 1e6, color="tab:red", ls=":", lw=1)
        ax[1].plot(t, plim["n_ejected"], color="tab:red", label=lab)
        ax[1].plot(t, plim["n_damaged"], color="tab:red", ls=":", lw=1)
        if rough:
            ax[2].plot(t[1:], plim["max_bond_damage"], color="tab:red", label=lab)
    if rough:
        ax[2].set(xlabel="t (µs)", ylabel="D", title="max bond damage", ylim=(0, 1.03))
    ax[0].set(
        xlabel="t (µs)",
        ylabel="µm",
        title="wear level $z_m^w$ (solid), damage level $z_m^d$ (dotted)",
    )
    ax[1].set(
        xlabel="t (µs)",
        ylabel="grains (of 60)",
        title="ejected (solid), damaged D = 1 (dotted)",
    )
    ax[0].legend(fontsize=8)
    wp = (
        f"rough workpiece (A = {SETUP_SCENE[setup]['workpiece']['amplitude'] * 1e6:g} µm, "
        f"λ = {SETUP_SCENE[setup]['workpiece']['wavelength'] * 1e6:g} µm, no tooth)"
        if rough
        else f"{setup} workpiece"
    )
    fig.suptitle(
        f"Reduced RVE, {wp}, p_lim = {plim_mpa} MPa unless marked, "
        "p_n = 3.4 MPa, v_t = 50 m/s"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_powerlaw(points, fit, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.array([p[0] for p in points]) * 1e6  # MPa^-1
    y = np.array([p[1] for p in points])  # ejections / us
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    ax.plot(x, y, "o", label="jaxwear, reduced RVE")
    if fit is not None:
        xx = np.geomspace(x.min() / 1.5, x.max() * 1.5, 50)
        yy = fit["chi1"] * (xx * 1e-6) ** fit["chi2"]
        ax.plot(
            xx,
            yy,
            label=f"fit: exponent {fit['chi2']:.3f} ± {fit['chi2_se']:.3f} (R² = {fit['r2']:.2f})",
        )
        y_ref = yy[len(yy) // 2] * (xx / xx[len(xx) // 2]) ** THESIS_CHI2
        ax.plot(xx, y_ref, ls="--", color="0.5", label=f"slope {THESIS_CHI2} (thesis, 1e-4..1e-1)")
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="dD_f (MPa$^{-1}$)",
        ylabel="ejected grains / µs after the first ejection",
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_depth(cases, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nc = min(2, len(cases))
    nr = -(-len(cases) // nc)
    fig, ax = plt.subplots(nr, nc, figsize=(5.5 * nc, 3.6 * nr), squeeze=False)
    for a, (name, r) in zip(ax.ravel(), cases.items(), strict=False):
        g = r["grain_damage_depth"]
        d = np.asarray(g["depth"]) * 1e6
        D = np.asarray(g["damage"])
        pres = np.asarray(g["present"], bool)
        a.scatter(D[pres], d[pres], s=12, label="in the matrix")
        a.scatter(D[~pres], d[~pres], s=12, marker="x", color="tab:red", label="ejected")
        a.invert_yaxis()
        a.set_xlim(-0.03, 1.03)
        a.set(xlabel="grain damage D (mean over its bonds)", ylabel="depth below the surface (µm)")
        a.set_title(name, fontsize=9)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_hm(runs, path):
    """Ejected (solid) and damaged (dotted) grains against time per h_m (the longest run of each
    h_m and seed; seed 2 dashed): counts and fractions of the matrix grains."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    longest = {}
    for (h, n, seed), r in runs.items():
        if (h, seed) not in longest or n > longest[(h, seed)][0]:
            longest[(h, seed)] = (n, r)
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.8))
    colors = {4e-6: "tab:orange", 8e-6: "tab:blue", 16e-6: "tab:green"}
    for (h, seed) in sorted(longest):
        n, r = longest[(h, seed)]
        t = np.asarray(r["time"]) * 1e6
        nm = r["n_matrix"]
        c = colors.get(h)
        ls = "-" if seed == 1 else "--"
        lab = f"h_m = {h * 1e6:g} µm, seed {seed} ({nm} grains)"
        ne, nd = np.asarray(r["n_ejected"]), np.asarray(r["n_damaged"])
        ax[0].plot(t, ne, color=c, ls=ls, lw=2, label=lab)
        ax[0].plot(t, nd, color=c, ls=":", lw=1)
        ax[1].plot(t, ne / nm, color=c, ls=ls, lw=2, label=lab)
    r0 = next(iter(runs.values()))
    t_tooth = r0["tooth"]["settle"] * r0["dt"] * 1e6
    n_short = min(k[1] for k in runs)
    t_short = n_short * r0["dt"] * 1e6
    for a in ax:
        a.axvline(t_tooth, color="0.5", ls="--", lw=0.8)
        a.axvline(t_short, color="0.5", ls=":", lw=0.8)
        a.set_xlabel("t (µs)")
        a.grid(alpha=0.3)
    ax[0].text(t_tooth, 0.98, " tooth in", transform=ax[0].get_xaxis_transform(), va="top",
               fontsize=8, color="0.3")
    ax[0].text(t_short, 0.98, f"{n_short} steps ", transform=ax[0].get_xaxis_transform(),
               ha="right", va="top", fontsize=8, color="0.3")
    ax[0].set(ylabel="grains", title="ejected grains (solid / dashed), damaged D = 1 (dotted)")
    ax[1].set(ylabel="ejected / matrix grains", title="fraction of the matrix grains ejected",
              ylim=(0, 1))
    ax[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, 0.92))
    ax[1].legend(fontsize=8, loc="upper left")
    depth = -r0["tooth"]["tooth_clearance"] * 1e6
    fig.suptitle(
        f"Reduced RVE, L_x = 40 µm, deep tooth {depth:.2f} µm into the matrix, "
        f"dD_f = {HM_DDF * 1e6:g} MPa$^{{-1}}$, p_lim = 800 MPa, p_n = 3.4 MPa, v_t = 50 m/s",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_frames(r, path):
    over = r["scene"]
    cfg = load_scene(_scene(over, r["steps"], r["save_every"]))
    micro, debris, model, info = build_scene(cfg)
    frames = [_as_frame(r["frames_kept"][k]) for k in sorted(r["frames_kept"], key=int)]
    plot_frames(
        micro,
        model,
        frames,
        str(path),
        n=len(frames),
        debris_vertices=np.asarray(debris.vertices_body),
    )


# ------------------------------------------------------------------ report


def _where(r):
    """Mean damage of the present grains in the top third of h_m and below it; slope dD/dz."""
    g = r["grain_damage_depth"]
    d = np.asarray(g["depth"])
    D = np.asarray(g["damage"])
    pres = np.asarray(g["present"], bool)
    h = 8e-6
    top = pres & (d < h / 3)
    low = pres & (d >= h / 3)
    slope = np.polyfit(d[pres] * 1e6, D[pres], 1)[0] if pres.sum() > 2 else float("nan")
    return (
        float(D[top].mean()) if top.any() else float("nan"),
        float(D[low].mean()) if low.any() else float("nan"),
        float(slope),
    )


def damage_growth(r):
    """At the kept frames: time, max / mean bond damage, bonds with D >= 0.5, broken bonds; and
    the least-squares slope of the max bond damage over the second half of the frames (1/us)."""
    rows = []
    for k in sorted(r["frames_kept"], key=int):
        f = r["frames_kept"][k]
        D = np.asarray(f["damage"])
        rows.append((f["time"] * 1e6, float(D.max()), float(D.mean()), int((D >= 0.5).sum()),
                     int((D >= 1).sum()), D.size))
    m = np.asarray(r["max_bond_damage"])
    t = np.asarray(r["time"])[-m.size:] * 1e6  # time has the initial state first
    h = t.size // 2
    slope = float(np.polyfit(t[h:], m[h:], 1)[0]) if t.size - h >= 3 else float("nan")
    g = np.asarray(r["grain_damage_depth"]["damage"])
    pres = np.asarray(r["grain_damage_depth"]["present"], bool)
    return rows, slope, int((pres & (g >= 0.5)).sum()), int(pres.sum())


def damage_growth_table(runs):
    lines = [
        "Damage growth (the frames kept: 4 evenly spaced; bonds: matrix-matrix and matrix-base "
        "bond nodes): max / mean bond D, bonds at D >= 0.5 / broken (D = 1), and the slope of the "
        "max bond D over the second half of the run; grains left (not ejected) whose mean bond "
        "damage is >= 0.5 at the end.",
        "",
        "| run | t (us) | max bond D | mean bond D | bonds D >= 0.5 | broken | "
        "d(max D)/dt, 2nd half (1/us) | grains left with mean D >= 0.5, end |",
        "|---|---|---|---|---|---|---:|---:|",
    ]
    for name, r in runs.items():
        rows, slope, n_half, n_left = damage_growth(r)
        col = [" / ".join(fmt.format(x[i]) for x in rows)
               for i, fmt in ((0, "{:.3g}"), (1, "{:.3f}"), (2, "{:.4f}"), (3, "{}"), (4, "{}"))]
        lines.append(f"| {name} | {col[0]} | {col[1]} | {col[2]} | {col[3]} | {col[4]} of "
                     f"{rows[0][5]} | {slope:+.3g} | {n_half} of {n_left} |")
    lines.append("")
    return lines


def common_window_rates(sweep, pts):
    """Ejected grains per us over the same span W after each first ejection (from the last frame
    before it), W the shortest such span of the runs `pts`: (W in s, [(dD_f, rate)], power law or
    None)."""
    spans = {}
    for x, _, _rf in pts:
        r = sweep[repr(x)]
        t, ne = np.asarray(r["time"]), np.asarray(r["n_ejected"])
        i0 = max(int(np.nonzero(ne > 0)[0][0]) - 1, 0)
        spans[x] = (t, ne, i0)
    if len(spans) < 3:
        return None
    w = min(t[-1] - t[i0] for t, ne, i0 in spans.values())
    if w <= 0:
        return None
    rates = []
    for x, (t, ne, i0) in sorted(spans.items()):
        n_w = np.interp(t[i0] + w, t, ne)
        rates.append((x, float((n_w - ne[i0]) / (w * 1e6))))
    ok = [(x, y) for x, y in rates if y > 0]
    fit = power_law(*zip(*ok, strict=True)) if len(ok) >= 3 else None
    return w, rates, fit


def sweep_series(data):
    """The dD_f sweeps of the report: name -> (set-up, {repr(dD_f): run}, p_lim in MPa); the 800
    MPa sweeps under their set-up's name, the 50 MPa ones (the plim run at PLIM_DDF and the
    plim_sweep runs) as "<set-up>, p_lim = 50 MPa"."""
    out = {}
    for setup in SETUPS:
        sweep = data.get("sweep", {}).get(setup, {})
        if sweep:
            out[setup] = (setup, sweep, 800)
    for setup in PLIM_SWEEP:
        s50 = dict(data.get("plim_sweep", {}).get(setup, {}))
        if setup in data.get("plim", {}):
            s50[repr(PLIM_DDF)] = data["plim"][setup]
        if len(s50) > 1:
            out[f"{setup}, p_lim = 50 MPa"] = (setup, s50, 50)
    return out


def report(data, quick):
    stamp = data.get("stamp", "")
    lines = [
        "# Wear stages, p_lim and dD_f on the reduced RVE" + (" (quick subset)" if quick else ""),
        "",
        f"Written by `benchmarks/bench_meso_wear_stages.py{' --quick' if quick else ''}` "
        f"({stamp}; {data.get('machine', '')}). Default reduced RVE of "
        "`jaxwear/_meso/engine/scene.py` (L_x = 40 um, h_m = 8 um, 60 grains, 10 debris grains in "
        "h_TB = 12 um, p_n = 3.4 MPa, v_t = 50 m/s, rho_d = 27 kg/m^3, k0 = E_m/100/(1.06 d_m), "
        "delta_res = 2.5 delta_lim, p_f = 10 MPa, p_lim = 800 MPa), values changed per row as "
        "listed. *Asperity*: after 2500 steps of compaction under the flat workpiece, one debris "
        "grain becomes a rigid tooth of the workpiece (moved at (v_t, 0), no rotation), lowered "
        "by the drop given; *shallow*: the grain touching the plane that reaches least far down, "
        "*deep*: the grain reaching highest (it spans the layer, so the drop pushes it into the "
        "matrix). *Rough*: the third-body set-up, no tooth: a sinusoidal workpiece of amplitude "
        "A = 1 um and wavelength lambda = 10 um (largest slope 0.63, `[workpiece] amplitude / "
        "wavelength`), pressure-controlled at p_n like the plane, the debris free.",
        "",
    ]
    flow = data.get("flow", {})
    if flow:
        lines += [
            "## 1. Debris flow: mean x-velocity and the workpiece's friction",
            "",
            "Second half of each run; mu_eff = mean tangential force of the workpiece, plane or "
            "rough (from the drive's work) / (p_n L_x) (a tooth's force is not in it); rough "
            "workpiece: a sinusoidal profile of amplitude A and wavelength lambda (largest slope "
            "2 pi A / lambda), pressure-controlled like the plane; plane on tooth: fraction "
            "of frames with the plane resting on the tooth; tooth clearance: its lowest point "
            "above the initial matrix surface (y = h_m).",
            "",
            "| case | steps | debris mean v_x / v_t | per-grain v_x (m/s) | mu_eff (plane) | "
            "plane on tooth | tooth clearance (um) | max bond D | ejected | steps/s |",
            "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|",
        ]
        for name, r in flow.items():
            each = ", ".join(f"{v:+.0f}" for v in r["debris_vx_each"])
            t = r.get("tooth") or {}
            on = f"{t['plane_on_tooth_fraction']:.2f}" if t else "-"
            cl = f"{t['tooth_clearance'] * 1e6:+.2f}" if t else "-"
            lines.append(
                f"| {name} | {r['steps']} | {r['debris_vx_ratio']:.3f} | {each} | "
                f"{r['mu_eff']:.3f} | {on} | {cl} | {r['max_bond_damage'][-1]:.3f} | "
                f"{r['n_ejected'][-1]} | {r['steps_per_second']:.0f} |"
            )
        lines.append("")
    all_pts = {}
    for series, (setup, sweep, plim_mpa) in sweep_series(data).items():
        pts = []
        lines += [
            f"## 2{'abcd'[list(sweep_series(data)).index(series)]}. dD_f sweep, {setup} "
            f"workpiece (p_lim = {plim_mpa} MPa)",
            "",
            "Rates from the last frame before the first ejection to the end: ejected grains / us "
            "(the power law's quantity) and the least-squares slope of z_w (± its standard error; "
            "not a wear rate where grains pried up but still bonded stand above the initial "
            "surface, z_w < 0); detached: damaged (every bond broken) but not yet ejected.",
            "",
            "| dD_f (MPa^-1) | steps | t (us) | first ejection (us) | max bond D | bonds broken | "
            "damaged | ejected | detached | z_w (um) | z_d (um) | wear rate (m/s) | "
            "ejections / us | debris v_x / v_t | stages |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
        ]
        for key in sorted(sweep, key=float):
            r = sweep[key]
            rf = rate_fit(r)
            inc = "-" if rf["t_incubation"] is None else f"{rf['t_incubation'] * 1e6:.3f}"
            rate = "-" if rf["rate"] is None else f"{rf['rate']:.3g} ± {rf['rate_se']:.2g}"
            ej = "-" if rf["ejections_per_us"] is None else f"{rf['ejections_per_us']:.1f}"
            nd, ne = r["n_damaged"][-1], r["n_ejected"][-1]
            lines.append(
                f"| {float(key) * 1e6:g} | {r['steps']} | {r['time'][-1] * 1e6:.3f} | {inc} | "
                f"{r['max_bond_damage'][-1]:.3f} | {r['broken_bonds'][-1]} | {nd} | {ne} | "
                f"{nd - ne} | {r['z_w'][-1] * 1e6:.3f} | {r['z_d'][-1] * 1e6:.3f} | {rate} | "
                f"{ej} | "
                f"{r['debris_vx_ratio']:.3f} | {stages(r, rf)} |"
            )
            if r.get("truncated") or not r["ok"]:
                lines.append(f"| | stopped: {r['message']} | |||||||||||||")
            if rf["ejections_per_us"] is not None and rf["ejections_per_us"] > 0:
                pts.append((float(key), rf["ejections_per_us"], rf))
        lines.append("")
        if setup in SETUP_SCENE:
            runs = {
                f"dD_f = {float(k) * 1e6:g} MPa^-1, p_lim = {plim_mpa} MPa": sweep[k]
                for k in sorted(sweep, key=float)
            }
            lines += damage_growth_table(runs)
        all_pts[series] = pts
        fit = None
        if len(pts) >= 3:
            fit = power_law([p[0] for p in pts], [p[1] for p in pts])
            zr = [(p[0], p[2]["rate"]) for p in pts if p[2]["rate"] and p[2]["rate"] > 0]
            fit_z = power_law(*zip(*zr, strict=True)) if len(zr) >= 3 else None
            data.setdefault("fit", {})[series] = dict(ejections=fit, z_w=fit_z)
            lines += [
                f"Power law over dD_f = {min(p[0] for p in pts) * 1e6:g} ... "
                f"{max(p[0] for p in pts) * 1e6:g} MPa^-1 ({fit['n']} runs with ejections): "
                f"ejections / us = {fit['chi1']:.3g} dD_f^chi_2 (dD_f in 1/Pa), "
                f"chi_2 = {fit['chi2']:.3f} ± {fit['chi2_se']:.3f} (standard error), "
                f"R^2 = {fit['r2']:.3f}"
                + (
                    f"; z_w slope: chi_2 = {fit_z['chi2']:.3f} ± {fit_z['chi2_se']:.3f}, "
                    f"R^2 = {fit_z['r2']:.3f}"
                    if fit_z
                    else ""
                )
                + f". Thesis (Fig. C-30, z_w/t in the steady stage, dD_f = 1e-4 ... 1e-1 MPa^-1): "
                f"chi_2 = {THESIS_CHI2}, R^2 = 0.9099.",
                "",
            ]
            # the runs end at different times (stopped by an overflow, or their step budget): the
            # same rate over a common window, the shortest span after a first ejection
            win = common_window_rates(sweep, pts)
            if win is not None:
                w, rates, fit_w = win
                data["fit"][series]["ejections_common_window"] = dict(window=w, **fit_w)
                lines += [
                    f"Over a common window of {w * 1e6:.2f} us from the last frame before each "
                    "first ejection (the shortest such span of these runs): ejections / us = "
                    + ", ".join(f"{y:.1f} (dD_f = {x * 1e6:g})" for x, y in rates)
                    + f"; chi_2 = {fit_w['chi2']:.3f} ± {fit_w['chi2_se']:.3f}, "
                    f"R^2 = {fit_w['r2']:.3f}"
                    if fit_w
                    else "",
                    "",
                ]
        else:
            lines += [f"Power law: fewer than 3 runs with ejections ({len(pts)}).", ""]
    plim = data.get("plim_pairs", {})
    if plim:
        lines += [
            f"## 3. p_lim = 50 MPa against 800 MPa (dD_f = {PLIM_DDF * 1e6:g} MPa^-1)",
            "",
            "Damage location: mean damage of the grains still in the matrix in the top third of "
            "h_m (depth of the reference centroid < 2.67 um) and below it, and the slope "
            "dD/d(depth) (per um) over them; detached: damaged (every bond broken) but not yet "
            "ejected, at the end / averaged over the frames.",
            "",
            "| workpiece, p_lim | steps | first ejection (us) | max bond D | bonds broken | "
            "damaged | ejected | detached (end / mean) | z_w (um) | z_d (um) | mean D top third "
            "| mean D below | dD/d(depth) (1/um) | ejections / us |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for name, r in plim.items():
            rf = rate_fit(r)
            top, low, slope = _where(r)
            nd, ne = np.asarray(r["n_damaged"]), np.asarray(r["n_ejected"])
            inc = "-" if rf["t_incubation"] is None else f"{rf['t_incubation'] * 1e6:.3f}"
            ej = "-" if rf["ejections_per_us"] is None else f"{rf['ejections_per_us']:.1f}"
            lines.append(
                f"| {name} | {r['steps']} | {inc} | {r['max_bond_damage'][-1]:.3f} | "
                f"{r['broken_bonds'][-1]} | {nd[-1]} | {ne[-1]} | {nd[-1] - ne[-1]} / "
                f"{np.mean(nd - ne):.2f} | {r['z_w'][-1] * 1e6:.3f} | {r['z_d'][-1] * 1e6:.3f} | "
                f"{top:.3f} | {low:.3f} | {slope:+.3f} | {ej} |"
            )
        lines.append("")
    hm = data.get("hm_runs", {})
    if hm:
        lines += hm_report(hm)
    return lines, all_pts


def hm_where(r):
    """Where the damage sits: mean damage of the grains left within the tooth's reach (reference
    centroid less deep than the tooth's lowest point) and below it; ejected grains above / below
    the tooth's lowest point and the deepest one's depth (m)."""
    g = r["grain_damage_depth"]
    d = np.asarray(g["depth"])
    D = np.asarray(g["damage"])
    pres = np.asarray(g["present"], bool)
    reach = -r["tooth"]["tooth_clearance"]
    up, low = pres & (d < reach), pres & (d >= reach)

    def m(x):
        return float(D[x].mean()) if x.any() else float("nan")

    ej = ~pres
    return dict(
        reach=reach,
        d_left_up=m(up),
        d_left_low=m(low),
        n_left_up=int(up.sum()),
        n_left_low=int(low.sum()),
        ej_up=int((ej & (d < reach)).sum()),
        ej_low=int((ej & (d >= reach)).sum()),
        n_up=int((d < reach).sum()),
        n_low=int((d >= reach).sum()),
        ej_deepest=float(d[ej].max()) if ej.any() else float("nan"),
    )


def peak_rate(r, k=HM_WINDOW):
    """Largest ejected grains per us over `k` consecutive frame intervals."""
    t, ne = np.asarray(r["time"]), np.asarray(r["n_ejected"])
    if t.size <= k:
        return float("nan")
    return float(np.max((ne[k:] - ne[:-k]) / (t[k:] - t[:-k])) * 1e-6)


def hm_left(r):
    """Matrix grains still in the system at the last frame: in the matrix (0 <= y <= h_m + 2 um),
    below the base's top (y < 0: passed into the rigid base), above h_m + 2 um (in the layer)."""
    nm, h = r["n_matrix"], r.get("thickness", HM_REF[0])
    f = r["frames_kept"][max(r["frames_kept"], key=int)]
    y = np.asarray(f["position"])[:nm, 1]
    a = np.asarray(f["active"], bool)[:nm]
    below, above = a & (y < 0), a & (y > h + 2e-6)
    return int((a & ~below & ~above).sum()), int(below.sum()), int(above.sum())


def hm_report(runs):
    lines = [
        f"## 4. Matrix thickness h_m (thesis Annex IV), deep tooth, dD_f = {HM_DDF * 1e6:g} "
        "MPa^-1, p_lim = 800 MPa",
        "",
        "Same L_x = 40 um and grain-size law; h_m = 8 um, seed 1, 15000 steps is the sweep's "
        "run (2b, drop 2.5 um); the others' tooth is lowered so that its lowest point is as far "
        "below their matrix surface (reach). Seed 2: another matrix and debris layer (so another "
        "tooth grain). Depth: of a grain's reference centroid below the initial surface; mean D "
        "left: mean damage of the grains still in the matrix within the reach / below it (their "
        "number in brackets); ejected: within the reach / below it, of the grains there; peak: "
        f"the largest count over {HM_WINDOW} frame intervals ({HM_WINDOW * SAVE_EVERY} steps, "
        "0.16 us); left: the grains not ejected at the end, in place (0 <= y <= h_m + 2 um), "
        "in the base (y < 0: these runs predate the base contact of loose grains, so a grain "
        "whose bonds to the base broke met no contact there and passed into it) and above "
        "h_m + 2 um (carried in the debris layer, still bonded to "
        "another grain). The "
        "generated surface is flat (R_a = 0 at t = 0), so the thesis's roughness comparison "
        "(Tab. IV-1) has no counterpart here.",
        "",
        "| h_m (um) | seed | grains | steps | t (us) | tooth drop (um) | reach (um) | "
        "tooth above base (um) | first ejection (us) | ejections / us | peak ejections / us | "
        "ejected / grains | "
        "damaged | max bond D | mean D left, within reach | mean D left, below | "
        "ejected within reach / below | deepest ejected (um) | left: in place / in the base / "
        "above | stages | steps/s |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
        "---:|---:|---|---:|",
    ]
    for (h, _n, seed), r in sorted(runs.items(), key=lambda kv: (kv[0][0], kv[0][2], kv[0][1])):
        rf = rate_fit(r)
        w = hm_where(r)
        inc = "-" if rf["t_incubation"] is None else f"{rf['t_incubation'] * 1e6:.3f}"
        ej = "-" if rf["ejections_per_us"] is None else f"{rf['ejections_per_us']:.1f}"
        nm, ne, nd = r["n_matrix"], r["n_ejected"][-1], r["n_damaged"][-1]
        lines.append(
            f"| {h * 1e6:g} | {seed} | {nm} | {r['steps']} | {r['time'][-1] * 1e6:.3f} | "
            f"{r['tooth']['drop'] * 1e6:.2f} | {w['reach'] * 1e6:.2f} | "
            f"{(h - w['reach']) * 1e6:.2f} | {inc} | {ej} | {peak_rate(r):.0f} | "
            f"{ne} / {nm} = {ne / nm:.2f} | {nd} | {r['max_bond_damage'][-1]:.3f} | "
            f"{w['d_left_up']:.3f} ({w['n_left_up']}) | {w['d_left_low']:.3f} "
            f"({w['n_left_low']}) | {w['ej_up']} of {w['n_up']} / {w['ej_low']} of {w['n_low']} | "
            f"{w['ej_deepest'] * 1e6:.2f} | {' / '.join(map(str, hm_left(r)))} | "
            f"{stages(r, rf)} | {r['steps_per_second']:.0f} |"
        )
        if not r["ok"]:
            lines.append(f"| | | | stopped: {r['message']} | |||||||||||||||")
    lines += [
        "",
        "Thesis (Annex IV): h_m = 10 and 20 um, dD_f = 0.05 MPa^-1, k0 = 1e6 MPa/um, flat "
        "workpiece: the wear rate z_m^w/t is smaller for the thinner matrix (Fig. IV-2, no values "
        "in the text); both show the three stages; at 10 um the damage reaches the "
        "non-degradable base quickly and perturbs the steady stage from t = 10 s (Fig. IV-3), "
        "so 10 um is judged too thin.",
        "",
    ]
    return lines


def hm_key(h, n, seed):
    return f"h_m = {h * 1e6:g} um, {n} steps, seed {seed}"


def hm_over(h, seed, h_ref):
    over = {"bond": {"dD_f": HM_DDF}}
    if h != h_ref:
        over["matrix"] = {"thickness": h}
    if seed != 1:
        over["scene"] = {"seed": seed}
    over["numerics"] = {**HM_NUMERICS, **HM_NUMERICS_EXTRA.get((h, seed), {})}
    return over


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", choices=["flow", "sweep", "plim", "hm"])
    ap.add_argument("--redo", action="store_true")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--setup", choices=list(SETUPS),
                    help="run only this set-up's sweep and plim runs (no flow, no hm)")
    ap.add_argument("--deadline", help="UTC time (ISO, e.g. 2026-12-16T22:33) after which a "
                    "segmented run stops at the end of its segment")
    a = ap.parse_args(argv)
    tag = "meso_wear_stages_quick" if a.quick else "meso_wear_stages"
    jpath = OUT / f"{tag}.json"
    data = json.loads(jpath.read_text()) if jpath.exists() else {}
    data["stamp"] = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    data["machine"] = f"{platform.machine()}, shared 2-core CPU"
    flow_cases = QUICK_FLOW if a.quick else FLOW
    flow_steps = QUICK_FLOW_STEPS if a.quick else FLOW_STEPS
    sweep_vals = QUICK_SWEEP if a.quick else SWEEP
    steps = QUICK_STEPS if a.quick else SWEEP_STEPS
    hm_cases = QUICK_HM_CASES if a.quick else HM_CASES

    def save():
        jpath.write_text(json.dumps(data))

    def want(group, setup=None):
        if a.setup is not None and (group in ("flow", "hm") or setup != a.setup):
            return False
        return not a.report_only and (a.only is None or a.only == group)

    def done(store, key, over, n, setup=None):
        # a run stopped (overflow) or truncated (deadline) counts as done for the steps it was
        # asked for (--redo reruns it)
        r = store.get(key)
        asked = None if r is None else r.get("steps_requested", n if not r["ok"] else r["steps"])
        return (
            (not a.redo)
            and r is not None
            and r["scene"] == over
            and asked == n
            and (setup is None or r.get("setup") == list(setup))
        )

    if want("flow"):
        store = data.setdefault("flow", {})
        for name, (over, teeth, drop, sel) in flow_cases.items():
            if done(store, name, over, flow_steps, (teeth, drop, sel)):
                continue
            print(f"flow: {name}", flush=True)
            r = run_case(over, flow_steps, 100, teeth=teeth, drop=drop, select=sel or "shallow")
            r.pop("frames_kept")
            r["setup"] = [teeth, drop, sel]
            store[name] = r
            save()
    deadline = (
        datetime.datetime.fromisoformat(a.deadline).replace(tzinfo=datetime.UTC)
        if a.deadline
        else None
    )
    for setup, (teeth, drop, sel) in SETUPS.items():
        extra = SETUP_SCENE.get(setup, {})
        seg = SEGMENT if (setup in SETUP_SCENE and not a.quick) else None
        # (group, dD_f): the sweep's values in order, the 50 MPa run right after PLIM_DDF's
        jobs = [("sweep", d) for d in sweep_vals[setup]]
        k = next((i for i, j in enumerate(jobs) if j[1] == PLIM_DDF), len(jobs) - 1)
        jobs.insert(k + 1, ("plim", PLIM_DDF))
        jobs[k + 2 : k + 2] = [("plim_sweep", d) for d in PLIM_SWEEP.get(setup, [])]
        for group, ddf in jobs:
            if not want("plim" if group == "plim_sweep" else group, setup):
                continue
            if group == "plim_sweep":
                store = data.setdefault("plim_sweep", {}).setdefault(setup, {})
                key, over = repr(ddf), {"bond": {"dD_f": ddf, "p_lim": 50e6}, **extra}
                label = f"plim ({setup}): 50 MPa, dD_f = {ddf}"
            elif group == "sweep":
                store = data.setdefault("sweep", {}).setdefault(setup, {})
                key, over = repr(ddf), {"bond": {"dD_f": ddf}, **extra}
                label = f"sweep ({setup}): dD_f = {ddf}"
            else:
                store = data.setdefault("plim", {})
                key, over = setup, {"bond": {"dD_f": PLIM_DDF, "p_lim": 50e6}, **extra}
                label = f"plim ({setup}): 50 MPa"
            if done(store, key, over, steps[setup], (teeth, drop, sel)):
                continue
            print(label, flush=True)
            r = run_case(over, steps[setup], SAVE_EVERY, teeth=teeth, drop=drop,
                         select=sel or "shallow", segment=seg, deadline=deadline)
            r["setup"] = [teeth, drop, sel]
            store[key] = r
            save()
    ref_case = hm_cases[0]  # HM_REF (QUICK: the quick sweep's run at HM_DDF)
    if want("hm"):
        # the reference is the sweep's run at HM_DDF (run here if missing); its tooth depth below
        # the matrix surface is the one the other cases get
        teeth, drop, sel = SETUPS["asperity"]
        store = data.setdefault("sweep", {}).setdefault("asperity", {})
        over = {"bond": {"dD_f": HM_DDF}}
        if not done(store, repr(HM_DDF), over, ref_case[1], (teeth, drop, sel)):
            print(f"hm: h_m = {ref_case[0] * 1e6:g} um (the sweep's run)", flush=True)
            r = run_case(over, ref_case[1], SAVE_EVERY, teeth=teeth, drop=drop, select=sel)
            r["setup"] = [teeth, drop, sel]
            store[repr(HM_DDF)] = r
            save()
        depth = -store[repr(HM_DDF)]["tooth"]["tooth_clearance"]
        store = data.setdefault("hm", {})
        for h, n, seed in hm_cases[1:]:
            over = hm_over(h, seed, ref_case[0])
            setup = (teeth, "depth", depth, sel)
            if done(store, hm_key(h, n, seed), over, n, setup):
                continue
            print(f"hm: {hm_key(h, n, seed)}, tooth {depth * 1e6:.2f} um deep", flush=True)
            r = run_case(over, n, SAVE_EVERY, teeth=teeth, select=sel, depth=depth)
            r["setup"] = list(setup)
            r["case"] = [h, n, seed]
            store[hm_key(h, n, seed)] = r
            save()
    hm_runs = {}
    for h, n, seed in hm_cases:
        if (h, n, seed) == ref_case:
            r = data.get("sweep", {}).get("asperity", {}).get(repr(HM_DDF))
        else:
            r = data.get("hm", {}).get(hm_key(h, n, seed))
        if r is not None and r["steps"] == n:
            hm_runs[(h, n, seed)] = r
    data["hm_runs"] = hm_runs
    # the 800 MPa partners of the contrast are the sweeps' runs at PLIM_DDF
    pairs = {}
    for setup in SETUPS:
        r800 = data.get("sweep", {}).get(setup, {}).get(repr(PLIM_DDF))
        r50 = data.get("plim", {}).get(setup)
        if r800 is not None and r50 is not None:
            pairs[f"{setup}, 800 MPa"] = r800
            pairs[f"{setup}, 50 MPa"] = r50
    data["plim_pairs"] = pairs
    lines, all_pts = report(data, a.quick)
    figs = []
    for series, (setup, sweep, plim_mpa) in sweep_series(data).items():
        sfx = setup if plim_mpa == 800 else f"{setup}_p50sweep"
        p = OUT / f"{tag}_{sfx}_curves.png"
        if plim_mpa == 800:
            fig_curves(sweep, p, data.get("plim", {}).get(setup), setup)
        else:
            fig_curves(sweep, p, None, setup, plim_mpa=plim_mpa)
        figs.append(p.name)
        pts = all_pts.get(series, [])
        fit = data.get("fit", {}).get(series, {}).get("ejections")
        if len(pts) >= 3:
            p = OUT / f"{tag}_{sfx}_powerlaw.png"
            fig_powerlaw([(x, y, 0.0) for x, y, _ in pts], fit, p)
            figs.append(p.name)
    if pairs:
        for name, r in pairs.items():
            setup, pl = name.split(", ")
            p = OUT / f"{tag}_{setup}_p{pl.split()[0]}_frames.png"
            fig_frames(r, p)
            figs.append(p.name)
        p = OUT / f"{tag}_depth.png"
        fig_depth(pairs, p)
        figs.append(p.name)
    if hm_runs:
        p = OUT / f"{tag}_hm.png"
        fig_hm(hm_runs, p)
        figs.append(p.name)
        # damage maps of the longest seed-1 run of each h_m
        for h in sorted({k[0] for k in hm_runs}):
            ks = [k for k in hm_runs if k[0] == h and k[2] == 1]
            if ks:
                p = OUT / f"{tag}_hm{h * 1e6:g}_frames.png"
                fig_frames(hm_runs[max(ks, key=lambda k: k[1])], p)
                figs.append(p.name)
    data.pop("plim_pairs")
    data.pop("hm_runs")
    save()
    if figs:
        lines += ["Figures: " + ", ".join(f"`{f}`" for f in figs) + ".", ""]
    (OUT / f"{tag}.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()

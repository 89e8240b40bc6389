"""The numerical scratch test (thesis C.3.2-C.3.3): passes of the rigid indenter, what they
measure, and the maps after each pass.

:func:`scratch_run` drives a model built with an :class:`~.indenter.Indenter` for a number of
passes (one pass: the indenter's centre moves by the period ``L``) in compiled chunks of
records, each record ``record_every`` steps: the indenter's x and tip height at the record's
end and its contact force averaged over the record. From them:

- the indentation depth ``h_s(x) = y_tip(0) - y_tip(x)`` (C.3.3: the indenter is never
  released, the depth is that of its tip under load), from the tip's height at the first touch;
- the apparent friction ``mu_s = F_t / F_s`` (C.24), ``F_t`` the matrix's force on the
  indenter against its motion, ``F_s`` the load;
- per pass their means ``h_s``, ``mu_s`` over the pass; the first pass leaves out its first
  `skip_first` of L (the load's ramp and the first contact: the thesis's experimental means
  leave out the start of each scratch, C.3.1; a later pass starts where the former ended, in
  steady sliding, and is averaged whole);
- the wear depth of pass s, ``h_{s-1} = |h_s - h_1|`` (C.25), to be held against the
  experiment's ``h_r,s - h_r,1`` (C.26, :func:`experimental_wear_depths`).

Frames (poses, damage) and grain stresses are kept at t = 0 and after each pass (the first
chunk end past the pass's end). Grain stress (Love-Weber): ``sigma = (1/A) sum r (x) f`` over
the bond node pairs and tip nodes acting on the grain, ``r`` the lever from its centroid; its
von Mises value in the plane, ``sqrt(s_xx^2 - s_xx s_yy + s_yy^2 + 3 s_xy^2)``.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..._validation import check_range
from .indenter import indenter_terms
from .kinematics import rotate_xy
from .results import RESULTS
from .run import _status, meso_frame
from .step import _bond_terms, _frames, _loose, _presence, meso_step

__all__ = [
    "ScratchPass",
    "ScratchRun",
    "scratch_run",
    "grain_stress",
    "von_mises",
    "experimental_wear_depths",
]


@dataclasses.dataclass(frozen=True)
class ScratchPass:
    """One pass: its index (1-based), the averaged window of the centre's x (m, unwrapped),
    the mean indentation depth (m), the mean apparent friction (-), the wear depth
    ``|h_s - h_1|`` (m, C.25) and the number of records averaged."""

    index: int
    x_from: float
    x_to: float
    mean_depth: float
    mean_friction: float
    wear_depth: float
    n_records: int


@dataclasses.dataclass
class ScratchRun:
    """Outcome of :func:`scratch_run` (SI).

    - `x` (m, the centre's unwrapped x), `depth` (m), `force` (r, 2) N/m (the matrix's force on
      the indenter, averaged over each record), `friction` (-) per record; `load` N/m.
    - `passes`: list of :class:`ScratchPass`; `frames`: :class:`Frame` at t = 0 and after each
      pass; `stress`: (n, 3) grain stresses (s_xx, s_yy, s_xy, Pa) of each frame.
    - `state`: the final state; `steps`; `compile_seconds`, `run_seconds`, `steps_per_second`,
      `contact_updates_per_second`; `result`, `message`, `ok`.
    """

    x: np.ndarray
    depth: np.ndarray
    force: np.ndarray
    friction: np.ndarray
    load: float
    passes: list
    frames: list
    stress: list
    state: object
    steps: int
    compile_seconds: float
    run_seconds: float
    steps_per_second: float
    contact_updates_per_second: float
    result: object
    message: str

    @property
    def ok(self) -> bool:
        return bool(self.result == RESULTS.successful)


def grain_stress(model, state, density) -> jax.Array:
    """(n, 3) mean stress (s_xx, s_yy, s_xy), Pa (tension > 0), of each body from the bond
    node pairs and the indenter's tip nodes acting on it (Love-Weber: ``(1/A) sum r (x) f``
    over the forces f on the grain at the levers r from its centroid, symmetrised; its drive's
    force, on a driven body, is not counted), ``A = mass / density`` the grain's area;
    `density` kg/m^3 is the grains' density times the model's mass scale. Under a smooth
    deactivation each force carries the weight it acts with in the step, so a fading grain's
    stress fades with it."""
    fr = _frames(state)
    n = model.n_bodies
    sxx = jnp.zeros(n)
    syy = jnp.zeros(n)
    sxy = jnp.zeros(n)
    alpha = _presence(model, state.position) if model.smooth_ejection else None
    if model.has_bonds:
        loose = _loose(model, state) if model.has_base_contact else None
        fx, fy, _, fbx, fby, _, bi, base, (rax, ray), (rbx, rby), _ = _bond_terms(
            model, state, fr, loose
        )
        a = model.bond_a
        if alpha is not None:
            wab = alpha[a] * jnp.where(base, 1.0, alpha[bi])
            fx, fy, fbx, fby = fx * wab, fy * wab, fbx * wab, fby * wab
        sxx = sxx.at[a].add(rax * fx).at[bi].add(jnp.where(base, 0.0, rbx * fbx))
        syy = syy.at[a].add(ray * fy).at[bi].add(jnp.where(base, 0.0, rby * fby))
        sxy = sxy.at[a].add(0.5 * (rax * fy + ray * fx))
        sxy = sxy.at[bi].add(jnp.where(base, 0.0, 0.5 * (rbx * fby + rby * fbx)))
    if model.has_indenter:
        fx, fy, _, tb, _, _, _ = indenter_terms(model, state, fr)
        if alpha is not None:
            fx, fy = fx * alpha[tb], fy * alpha[tb]
        rx, ry = rotate_xy(model.tip_local[:, 0], model.tip_local[:, 1], fr.c[tb], fr.s[tb])
        sxx = sxx.at[tb].add(rx * fx)
        syy = syy.at[tb].add(ry * fy)
        sxy = sxy.at[tb].add(0.5 * (rx * fy + ry * fx))
    area = model.mass / density
    return jnp.stack([sxx, syy, sxy], -1) / area[:, None]


def von_mises(stress) -> np.ndarray:
    """Plane von Mises value (Pa) of (..., 3) stresses (s_xx, s_yy, s_xy)."""
    s = np.asarray(stress)
    sx, sy, t = s[..., 0], s[..., 1], s[..., 2]
    return np.sqrt(np.maximum(sx * sx - sx * sy + sy * sy + 3 * t * t, 0.0))


@eqx.filter_jit
def _records(model, state, n_rec: int, every: int):
    """`n_rec` records of `every` steps: (x, y_tip) at each record's end, the mean force on the
    indenter over it, and the contact updates of the whole chunk."""

    def record(s, _):
        def step(carry, _):
            s, f, u = carry
            s, info = meso_step(model, s)
            return (s, f + info.workpiece_force, u + info.n_contact_updates), None

        zero = (jnp.zeros(2, s.workpiece.dtype), jnp.asarray(0, jnp.int32))
        (s, f, u), _ = jax.lax.scan(step, (s, *zero), None, length=every)
        return s, (s.workpiece[0], s.workpiece[1], f / every, u)

    state, (x, y, f, u) = jax.lax.scan(record, state, None, length=n_rec)
    return state, x, y, f, jnp.sum(u)


def _pass_means(x, depth, friction, L, n_passes, skip_first):
    out = []
    h1 = None
    for p in range(n_passes):
        lo = p * L + (skip_first * L if p == 0 else 0.0)
        hi = (p + 1) * L
        sel = (x > lo) & (x <= hi)
        if not np.any(sel):
            break
        h = float(np.mean(depth[sel]))
        h1 = h if h1 is None else h1
        out.append(ScratchPass(index=p + 1, x_from=float(lo), x_to=float(hi), mean_depth=h,
                               mean_friction=float(np.mean(friction[sel])),
                               wear_depth=abs(h - h1), n_records=int(np.sum(sel))))
    return out


def scratch_run(
    model,
    state,
    n_passes: int,
    *,
    density: float,
    record_every: int = 10,
    chunk_records: int = 100,
    skip_first: float = 0.3,
    progress=None,
    throw: bool = True,
) -> ScratchRun:
    """Run `n_passes` passes of the indenter of `model` (built with ``indenter=``) from
    `state` (e.g. :func:`jaxwear._meso.engine.state.initial_state`, the indenter just touching).

    **Arguments:**

    - `n_passes`: passes (whole number >= 1).
    - `density`: the matrix grains' density times the model's mass scale, kg/m^3 (for the grain
      stresses: area = mass / density).
    - `record_every`: steps per record (>= 1); `chunk_records`: records per compiled chunk.
    - `skip_first`: fraction of the first pass left out of its means, in [0, 1).
    - `progress`: optional callable ``progress(fraction_done)``.
    - `throw`: raise ``RuntimeError`` on a failure (overflow, non-finite state); False returns
      the run so far with its result code.

    **Returns:** :class:`ScratchRun`.
    """
    if not model.has_indenter:
        raise ValueError("scratch_run needs a model built with indenter=Indenter(...)")
    check_range("n_passes", n_passes, 1, 1e4, unit="passes")
    if int(n_passes) != n_passes:
        raise ValueError(f"n_passes = {n_passes!r} must be a whole number of passes")
    check_range("record_every", record_every, 1, 1e7, unit="steps")
    check_range("chunk_records", chunk_records, 1, 1e7, unit="records")
    check_range("skip_first", skip_first, 0.0, 1.0, unit="(fraction of a pass)", hi_open=True)
    L = model.length
    dt = float(model.dt)
    v = float(model.velocity)
    load = float(model.pressure) * L
    steps_pass = L / (v * dt)
    chunk_steps = int(record_every) * int(chunk_records)
    n_chunks = max(1, math.ceil(n_passes * steps_pass / chunk_steps))
    y0 = float(state.workpiece[1])
    x0 = float(state.workpiece[0])

    def stress_of(s):
        return np.asarray(grain_stress(model, s, density))

    frames, stresses = [meso_frame(state)], [stress_of(state)]
    xs, ys, fs = [], [], []
    t0 = _time.perf_counter()
    state, x, y, f, u = _records(model, state, int(chunk_records), int(record_every))
    jax.block_until_ready(state)
    compile_s = _time.perf_counter() - t0  # the first chunk: compilation and its steps
    t_steps = 0.0
    updates = 0
    done_passes = 0
    result, message = RESULTS.successful, ""
    for k in range(n_chunks):
        if k:
            t1 = _time.perf_counter()
            state, x, y, f, u = _records(model, state, int(chunk_records), int(record_every))
            jax.block_until_ready(state)
            t_steps += _time.perf_counter() - t1
            updates += int(u)
        xs.append(np.asarray(x))
        ys.append(np.asarray(y))
        fs.append(np.asarray(f))
        result, message = _status(model, state)
        if result != RESULTS.successful:
            break
        while done_passes < n_passes and float(state.workpiece[0]) - x0 >= (done_passes + 1) * L:
            frames.append(meso_frame(state))
            stresses.append(stress_of(state))
            done_passes += 1
        if progress is not None:
            progress(min(1.0, (k + 1) / n_chunks))
    if result != RESULTS.successful and throw:
        raise RuntimeError(message)
    x = np.concatenate(xs) - x0
    keep = x <= n_passes * L  # the last chunk runs past the last pass's end
    x = x[keep]
    depth = y0 - np.concatenate(ys)[keep]
    force = np.concatenate(fs)[keep]
    friction = -force[:, 0] / load if load > 0 else np.zeros_like(x)
    steps_timed = (n_chunks - 1) * chunk_steps
    return ScratchRun(
        x=x, depth=depth, force=force, friction=friction, load=load,
        passes=_pass_means(x, depth, friction, L, int(n_passes), skip_first),
        frames=frames, stress=stresses, state=state, steps=int(state.step),
        compile_seconds=compile_s, run_seconds=t_steps,
        steps_per_second=steps_timed / t_steps if t_steps > 0 else math.nan,
        contact_updates_per_second=updates / t_steps if t_steps > 0 else math.nan,
        result=result, message=message,
    )


def experimental_wear_depths(residual_depth, passes=None) -> np.ndarray:
    """The experiment's wear depth per pass (C.26), ``h_r,s - h_r,1``, m, from the mean
    residual depths ``h_r,s`` (m) of passes 1, 2, ... (e.g. ``jw.load_scratch_series()``)."""
    h = np.asarray(residual_depth, float)
    if h.ndim != 1 or h.size < 1:
        raise ValueError(f"residual_depth must be a 1-D array of passes (got shape {h.shape})")
    return h - h[0]



# ---------------------------------------------------------------- outputs


def plot_scratch(run: ScratchRun, length: float, path: str) -> None:
    """Indentation depth and apparent friction along x for each pass (as Fig. C-38)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(2, 1, figsize=(7.5, 6), sharex=True, layout="constrained")
    p = np.floor(run.x / length - 1e-12).astype(int)
    for k in range(int(p.max()) + 1 if p.size else 0):
        sel = p == k
        u = (run.x[sel] - k * length) * 1e6
        ax.plot(u, run.depth[sel] * 1e6, lw=1, label=f"pass {k + 1}")
        bx.plot(u, run.friction[sel], lw=0.8, label=f"pass {k + 1}")
    for q in run.passes:
        c = f"C{q.index - 1}"
        ax.axhline(q.mean_depth * 1e6, color=c, ls=":", lw=0.8)
        bx.axhline(q.mean_friction, color=c, ls=":", lw=0.8)
    ax.set_ylabel("indentation depth h_s (µm)")
    ax.invert_yaxis()
    ax.legend(fontsize=8)
    ax.set_title("numerical scratch: depth under load and apparent friction (dotted: the pass's "
                 "mean)", fontsize=9)
    bx.set_ylabel("apparent friction µ_s = F_t / F_s")
    bx.set_xlabel("x of the indenter's centre within the pass (µm)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_scratch_passes(run: ScratchRun, experimental, path: str) -> None:
    """Mean wear depth h_{s-1} (C.25) and friction per pass, beside the experiment's wear depth
    (C.26) where given (as Fig. C-39, C-40)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9, 3.6), layout="constrained")
    idx = np.array([q.index for q in run.passes])
    ax.bar(idx - 0.2, [q.wear_depth * 1e6 for q in run.passes], 0.4, label="numerical (C.25)")
    if experimental is not None:
        e = np.asarray(experimental)[: idx.size]
        ax.bar(idx[: e.size] + 0.2, e * 1e6, 0.4, label="experiment h_r,s - h_r,1 (C.26)")
    ax.set_xlabel("pass")
    ax.set_ylabel("wear depth h_{s-1} (µm)")
    ax.set_xticks(idx)
    ax.legend(fontsize=8)
    bx.bar(idx, [q.mean_friction for q in run.passes], 0.5, color="C2")
    bx.set_xlabel("pass")
    bx.set_ylabel("mean apparent friction µ_s")
    bx.set_xticks(idx)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_scratch_maps(micro, model, run: ScratchRun, path: str, depth: float = 20e-6) -> None:
    """Grain damage and von Mises stress after each pass (as Fig. C-41, C-45), the top `depth`
    (m) of the matrix; ejected grains left out, the indenter drawn where it stood."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    from .outputs import grain_damage, grain_polygons

    frames = run.frames[1:] or run.frames
    stresses = run.stress[1:] or run.stress
    nm, nv = model.n_matrix, np.asarray(micro.n_vertices)
    L, H = micro.length, micro.thickness
    R = float(model.indenter_radius)
    fig, axes = plt.subplots(len(frames), 2, figsize=(13, 1.9 * len(frames) + 0.8),
                             squeeze=False, layout="constrained")
    vm_max = max(float(np.max(von_mises(s[:nm]))) for s in stresses) / 1e9
    for row, (f, s) in enumerate(zip(frames, stresses, strict=True)):
        polys = grain_polygons(micro, f)
        keep = np.nonzero(f.active[:nm])[0]
        dmg, _ = grain_damage(model, f.damage)
        vm = von_mises(s[:nm]) / 1e9
        for col, (val, cmap, lim, lab) in enumerate(
            ((dmg, "inferno_r", 1.0, "grain damage D"),
             (vm, "viridis", vm_max, "von Mises stress (GPa)"))):
            ax = axes[row, col]
            pc = PolyCollection(
                [polys[i, : nv[i]] * 1e6 + [sh, 0] for sh in (-L * 1e6, 0.0, L * 1e6)
                 for i in keep],
                array=np.tile(val[keep], 3), cmap=cmap, edgecolors="k", linewidths=0.1)
            pc.set_clim(0, lim)
            ax.add_collection(pc)
            cx = np.mod(f.workpiece[0], L)
            th = np.linspace(-0.5, 0.5, 200)
            for sh in (-L, 0.0, L):
                ax.plot((cx + sh + R * np.sin(th)) * 1e6,
                        (f.workpiece[1] + R - R * np.cos(th)) * 1e6, color="tab:blue", lw=1)
            ax.set_xlim(0, L * 1e6)
            ax.set_ylim((H - depth) * 1e6, (H + 0.1 * depth) * 1e6)
            ax.set_aspect("equal")
            ax.set_title(f"after pass {row + 1 if run.frames[1:] else 0} (t = "
                         f"{f.time * 1e6:.3g} µs)", fontsize=8)
            if row == len(frames) - 1:
                ax.set_xlabel("x (µm)")
                fig.colorbar(pc, ax=axes[:, col].tolist(), label=lab, shrink=0.7)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------- differentiable form


def scratch_window_means(model, state, windows, n_blocks: int, block: int):
    """Mean indentation depths (m) and mean apparent friction ``-F_x / F_s`` (-) over windows of
    steps, differentiable (reverse mode through ``n_blocks`` blocks of ``block`` steps, each
    under ``jax.checkpoint``: the memory holds one state per block plus one block's residuals;
    forward mode holds one state and its tangents, whatever the steps).

    **Arguments:**

    - `model`, `state`: a model with an indenter (for gradients, built with a
      :class:`jaxwear.SmoothRelaxation`, and without deactivation: an ejection is a jump) and
      the state to start from (its tip height is the depth's reference).
    - `windows`: a tuple of static ``(first, last)`` step offsets from `state` (``first <= k <
      last``); e.g. the steps of each pass.
    - `n_blocks`, `block`: static ints (steps = product; the windows must end by then).

    **Returns:** ``(depth, friction)``, each (nw,): the mean of ``y_tip(0) - y_tip`` (m) and of
    ``-F_x / F_s`` over each window's steps.
    """
    lo = jnp.asarray([w[0] for w in windows])
    hi = jnp.asarray([w[1] for w in windows])
    if not all(0 <= a < b <= n_blocks * block for a, b in windows):
        raise ValueError(
            f"windows = {windows} must satisfy 0 <= first < last <= n_blocks * block = "
            f"{n_blocks * block} (steps)"
        )
    y0 = state.workpiece[1]
    k0 = state.step
    load = model.pressure * model.length

    @jax.checkpoint
    def run_block(carry):
        def body(c, _):
            s, acc_h, acc_f = c
            s, info = meso_step(model, s)
            k = s.step - k0 - 1
            inside = (k >= lo) & (k < hi)
            acc_h = acc_h + jnp.where(inside, y0 - s.workpiece[1], 0.0)
            acc_f = acc_f + jnp.where(inside, -info.workpiece_force[0], 0.0)
            return (s, acc_h, acc_f), None

        return jax.lax.scan(body, carry, None, length=block)[0]

    def outer(c, _):
        return run_block(c), None

    acc0 = jnp.zeros(len(windows), state.workpiece.dtype)
    (_, acc_h, acc_f), _ = jax.lax.scan(outer, (state, acc0, acc0), None, length=n_blocks)
    return acc_h / (hi - lo), acc_f / ((hi - lo) * load)


def scratch_window_depths(model, state, windows, n_blocks: int, block: int):
    """The depths of :func:`scratch_window_means` alone: (nw,) mean ``y_tip(0) - y_tip`` over
    each window's steps (m)."""
    return scratch_window_means(model, state, windows, n_blocks, block)[0]

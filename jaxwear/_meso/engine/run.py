"""Runs that last: chunks of ``lax.scan``, saved frames, checkpoints, restart, progress, checks.

:func:`meso_simulate` advances a state by ``n_steps`` in chunks of ``save_every`` steps (one
compiled ``lax.scan``, reused for every chunk: no recompilation), records a :class:`Frame` after
each chunk, writes a checkpoint if asked, and stops with an error (or a flag) as soon as the
neighbour list overflowed or a value became NaN / inf. A run restarted from a checkpoint equals
the uninterrupted run bit for bit (same compiled chunk, same state).

:func:`meso_rollout` is the differentiable form: ``n_blocks`` blocks of ``block`` steps, each
block under ``jax.checkpoint``, so that reverse-mode memory holds one state per block plus one
block of steps instead of every step.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time as _time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .results import RESULTS, meso_result
from .stability import critical_frequency
from .step import meso_step

__all__ = [
    "Frame",
    "frame_of",
    "MesoRun",
    "meso_simulate",
    "meso_rollout",
    "save_checkpoint",
    "load_checkpoint",
    "SceneChecks",
    "scene_checks",
]


@dataclasses.dataclass(frozen=True)
class Frame:
    """A saved snapshot (host numpy arrays, SI).

    `step`, `time` (s), `position` (n, 2) m, `angle` (n,) rad, `active` (n,) bool,
    `damage` (nb,) bond damage, `workpiece` (3,) (x m, y m, v_y m/s), `work` J/m,
    `workpiece_force` (2,) N/m (at the last step of the chunk), `n_contacts` (debris-segment
    pairs in contact at that step), `n_builds` (neighbour-list builds so far).
    """

    step: int
    time: float
    position: np.ndarray
    angle: np.ndarray
    active: np.ndarray
    damage: np.ndarray
    workpiece: np.ndarray
    work: float
    workpiece_force: np.ndarray
    n_contacts: int
    n_builds: int


@dataclasses.dataclass
class MesoRun:
    """Outcome of :func:`meso_simulate`: the final state, the frames, timings and status.

    - `state`: the final :class:`MesoState`; `frames`: list of :class:`Frame`.
    - `compile_seconds`, `run_seconds`: compilation of the chunk and wall time of the steps after.
    - `steps_per_second`; `contact_updates_per_second`: contact updates (bond node pairs that
      carry load and contact pairs in contact, counted at every step as in
      :func:`jaxwear._meso.engine.step.forces`) per second of the full step (detection
      included).
    - `result`: a :class:`jaxwear._meso.engine.results.RESULTS` item, ``RESULTS.successful``
      or why the run stopped (overflow of the neighbour list, a non-finite value; only with
      ``throw=False``); `ok` ``= result == RESULTS.successful``; `message`: the result's
      message with the step and the sizes reached.
    """

    state: object
    frames: list
    compile_seconds: float
    run_seconds: float
    steps_per_second: float
    contact_updates_per_second: float
    ok: bool
    message: str
    result: RESULTS = dataclasses.field(default_factory=lambda: RESULTS.successful)


def meso_frame(state) -> Frame:
    """A :class:`Frame` of a state (e.g. the initial one, the reference of :func:`wear_history`);
    the per-step fields (`workpiece_force`, `n_contacts`) are zero."""

    class _NoInfo:
        workpiece_force = np.zeros(2)
        n_contacts = 0

    return _frame(state, _NoInfo())


frame_of = meso_frame  # the name inside the engine


def _frame(state, info) -> Frame:
    h = jax.device_get
    return Frame(
        step=int(state.step),
        time=float(state.time),
        position=np.asarray(h(state.position)),
        angle=np.asarray(h(state.angle)),
        active=np.asarray(h(state.active)),
        damage=np.asarray(h(state.bonds.damage)),
        workpiece=np.asarray(h(state.workpiece)),
        work=float(state.work),
        workpiece_force=np.asarray(h(info.workpiece_force)),
        n_contacts=int(info.n_contacts),
        n_builds=int(state.nlist.n_builds),
    )


@eqx.filter_jit
def _chunk(model, state, n: int):
    def body(s, _):
        s, info = meso_step(model, s)
        return s, info

    state, infos = jax.lax.scan(body, state, None, length=n)
    last = jax.tree_util.tree_map(lambda x: x[-1], infos)
    # the last step's info, with the contact updates of the whole chunk
    last = eqx.tree_at(lambda i: i.n_contact_updates, last, jnp.sum(infos.n_contact_updates))
    return state, last


def _overflow_message(model, state) -> str:
    """What overflowed, by name: each capacity the run's lists exceeded (the most reached
    against the capacity set) and a value with room to spare (twice the most reached)."""
    nl = state.nlist
    cells = np.asarray(nl.max_cell).tolist()
    seen = [
        ("capacity", "candidate segments of a node", int(nl.max_candidates), int(model.capacity)),
        ("cell_capacity_matrix", "matrix segments in a cell", cells[0],
         int(model.cell_capacity_matrix)),
        ("cell_capacity", "debris segments in a cell", cells[1], int(model.cell_capacity)),
    ]
    over = [
        f"[numerics] {key} = {cap} < {most} {what} reached: raise it (e.g. to {2 * most})"
        for key, what, most, cap in seen
        if most > cap
    ]
    n_pair = int(nl.segment.shape[0])
    if int(nl.max_pairs) > n_pair:
        over.append(
            f"a build listed {int(nl.max_pairs)} pairs > the pair list's {n_pair} (capacity x "
            "debris nodes / 4): raise [numerics] capacity"
        )
    if not over:  # the flag is sticky: reached before the maxima were recorded
        over.append("raise [numerics] capacity / cell_capacity / cell_capacity_matrix")
    # debris below the grid crowd its clipped bottom cells: say why they are there
    y = np.asarray(state.position)[:, 1]
    below = np.flatnonzero((np.asarray(model.kind) == 1) & np.asarray(state.active) & (y < 0.0))
    if below.size:
        over.append(
            f"debris grain(s) {below.tolist()} lie below the base plane (centroid y down to "
            f"{y[below].min():.3g} m): "
            + (
                "they went through the base where the matrix is worn through (harder than the "
                "base contact's penalty holds); the run has reached the base"
                if model.has_base_contact
                else "the scene has no base contact (build_model(base_contact=...)), so "
                "nothing holds them"
            )
        )
    return f"neighbour list overflow at step {int(state.step)}: " + "; ".join(over)


def _status(model, state):
    """``(result, message)`` of a state: its :class:`RESULTS` item and, for a failure, the
    step and what to change ("" when successful)."""
    result = meso_result(state)
    if result == RESULTS.neighbour_overflow:
        return result, _overflow_message(model, state)
    if result == RESULTS.nonfinite:
        return result, f"non-finite position or velocity at step {int(state.step)}: lower dt"
    return result, ""


CHECKPOINT_FORMAT = "jaxwear.meso checkpoint 1"


def save_checkpoint(path: str, state, *, scene_digest: str = "") -> None:
    """Write ``state`` to ``path`` (``.npz``), atomically (a temporary file, then a rename).

    `scene_digest`: the digest of the scene the state belongs to
    (:func:`jaxwear._meso.engine.scene.scene_digest`), stored so that :func:`load_checkpoint`
    can refuse a checkpoint of another scene with the same array shapes."""
    leaves = jax.tree_util.tree_leaves(state)
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as fh:
        np.savez(
            fh,
            *[np.asarray(jax.device_get(x)) for x in leaves],
            format=np.array(CHECKPOINT_FORMAT),
            scene_digest=np.array(scene_digest),
            step=np.array(int(state.step)),
        )
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_checkpoint(path: str, *, scene_digest: str | None = None):
    """The arrays of a checkpoint file and its step, checked for what can be checked without
    the scene's state: a readable ``.npz`` of :data:`CHECKPOINT_FORMAT` and, when
    `scene_digest` is given, of that scene. **Returns** ``(arrays, step)``; raises
    ``ValueError`` with a one-line message naming the file and what is wrong."""
    try:
        with np.load(path, allow_pickle=False) as z:
            names = list(z.files)
            data = {k: z[k] for k in names}
    except Exception as e:  # empty, truncated or not an npz: zipfile, EOF, OS or value errors
        first = str(e).splitlines()[0] if str(e) else ""
        raise ValueError(
            f"checkpoint {path} is not readable ({type(e).__name__}{': ' + first if first else ''}"
            "): it is empty, truncated or not a checkpoint"
        ) from None
    if "format" not in data or str(data["format"]) != CHECKPOINT_FORMAT:
        raise ValueError(
            f"checkpoint {path} is not a {CHECKPOINT_FORMAT!r} file (written by another "
            "program or an older jaxwear)"
        )
    if scene_digest is not None and str(data["scene_digest"]) != scene_digest:
        raise ValueError(
            f"checkpoint {path} belongs to another scene (scene digest "
            f"{str(data['scene_digest'])[:12]}..., this scene's {scene_digest[:12]}...): a "
            "value of the scene file differs from the run's"
        )
    n = sum(1 for k in names if k.startswith("arr_"))
    return [data[f"arr_{i}"] for i in range(n)], int(data["step"])


def load_meso_checkpoint(path: str, like, *, scene_digest: str | None = None):
    """Read a state written by :func:`save_checkpoint`; ``like`` gives its structure (any state
    of the same model). With `scene_digest`, a checkpoint of another scene is refused. Raises
    ``ValueError`` (one line naming the file) for an unreadable, foreign or mismatched file."""
    arrs, _ = read_checkpoint(path, scene_digest=scene_digest)
    leaves, tree = jax.tree_util.tree_flatten(like)
    if len(arrs) != len(leaves):
        raise ValueError(
            f"checkpoint {path} does not match this scene ({len(arrs)} arrays, the state has "
            f"{len(leaves)})"
        )
    for a, b in zip(arrs, leaves, strict=True):
        if a.shape != np.shape(b):
            raise ValueError(
                f"checkpoint {path} does not match this scene (array of shape {a.shape}, "
                f"expected {np.shape(b)})"
            )
    return jax.tree_util.tree_unflatten(
        tree,
        [jnp.asarray(a, dtype=jnp.asarray(b).dtype) for a, b in zip(arrs, leaves, strict=True)],
    )


load_checkpoint = load_meso_checkpoint  # the name inside the engine


_COMPILED: dict = {}


def compile_cached(cache: dict, jitted, *args):
    """``jitted`` (an ``eqx.filter_jit`` function) lowered and compiled for `args`, once per
    process for their structure (tree, array shapes and dtypes, the values of the static
    arguments) and kept in `cache` (the 4 latest); and the seconds its compilation took now (0
    when reused: a resumed run, or a second run of the same scene)."""
    leaves, tree = jax.tree_util.tree_flatten(args)
    key = (tree, tuple((np.shape(x), str(x.dtype)) if eqx.is_array(x) else x for x in leaves))
    try:
        hash(key)
    except TypeError:
        key = None
    if key is not None and key in cache:
        return cache[key], 0.0
    t0 = _time.perf_counter()
    compiled = jitted.lower(*args).compile()
    t = _time.perf_counter() - t0
    if key is not None:
        if len(cache) >= 4:
            cache.pop(next(iter(cache)))
        cache[key] = compiled
    return compiled, t


def _compiled_chunk(model, state, n: int):
    """The compiled chunk of `n` steps for this model's and state's structure
    (:func:`compile_cached`), and the seconds its compilation took now."""
    return compile_cached(_COMPILED, _chunk, model, state, n)


def meso_simulate(
    model,
    state,
    n_steps: int,
    *,
    save_every: int | None = None,
    checkpoint: str | None = None,
    scene_digest: str = "",
    progress: bool | None = False,
    throw: bool = True,
    stream=None,
    on_chunk=None,
) -> MesoRun:
    """Advance ``state`` by ``n_steps`` steps of ``model.dt``.

    **Arguments:**

    - `model`: :class:`MesoModel`; `state`: :class:`MesoState` (e.g. :func:`initial_state`, or
      one read back with :func:`load_checkpoint`).
    - `n_steps`: steps to take (a multiple of `save_every`).
    - `save_every`: steps per chunk; a :class:`Frame` is saved after each (default: one chunk).
    - `checkpoint`: path of a ``.npz`` checkpoint rewritten after every chunk (this run's own
      output file; :func:`load_checkpoint` restarts from it), carrying `scene_digest`.
    - `progress`: a progress bar with the time left (:func:`jaxwear._progress.progress_bar`) on
      `stream` (default ``sys.stderr``): True, False, or None for "only on a terminal".
    - `throw`: raise ``RuntimeError`` on overflow of the neighbour list or a non-finite value
      (default); with False the run stops and returns ``ok = False`` with the message.
    - `on_chunk`: optional ``f(frame, state)`` called after each chunk, before the checkpoint
      is written (the command line writes the frame and the history there, so that a
      checkpoint never runs ahead of the outputs).

    **Returns:** a :class:`MesoRun`.
    """
    from ..._progress import progress_bar

    n_steps = int(n_steps)
    save_every = n_steps if save_every is None else int(save_every)
    if save_every < 1 or n_steps < 1 or n_steps % save_every:
        raise ValueError(
            f"n_steps = {n_steps} must be a positive multiple of save_every = {save_every} (steps)"
        )
    stream = sys.stderr if stream is None else stream
    result, msg = _status(model, state)
    if msg:
        if throw:
            raise RuntimeError(msg)
        return MesoRun(state, [], 0.0, 0.0, 0.0, 0.0, False, msg, result)
    compiled, t_compile = _compiled_chunk(model, state, save_every)

    def run(m, s):
        return compiled(m, s, save_every)

    frames = []
    updates = 0
    ok, msg = True, ""
    n_chunks = n_steps // save_every
    with progress_bar(n_steps, "meso steps", unit="step", stream=stream, enabled=progress) as bar:
        t0 = _time.perf_counter()
        for _ in range(n_chunks):
            state, info = run(model, state)
            jax.block_until_ready(state.position)
            updates += int(info.n_contact_updates)
            frames.append(_frame(state, info))
            if on_chunk is not None:
                on_chunk(frames[-1], state)
            if checkpoint is not None:
                save_checkpoint(checkpoint, state, scene_digest=scene_digest)
            bar.update(save_every)
            result, msg = _status(model, state)
            if msg:
                ok = False
                if throw:
                    raise RuntimeError(msg)
                break
        el = _time.perf_counter() - t0
    done = len(frames) * save_every
    return MesoRun(
        state,
        frames,
        t_compile,
        el,
        done / el if el > 0 else math.inf,
        updates / el if el > 0 else math.inf,
        ok,
        msg,
        result,
    )


def meso_rollout(model, state, n_blocks: int, block: int):
    """``n_blocks * block`` steps, differentiable, with ``jax.checkpoint`` around each block.

    **Arguments:** `model`, `state`; `n_blocks`, `block`: static ints (steps = product).

    **Returns:** the final :class:`MesoState`. Memory in reverse mode: ``n_blocks`` states plus
    the residuals of one block (recomputed during the backward pass).
    """

    @jax.checkpoint
    def run_block(s):
        def body(s, _):
            return meso_step(model, s)[0], None

        return jax.lax.scan(body, s, None, length=block)[0]

    def outer(s, _):
        return run_block(s), None

    return jax.lax.scan(outer, state, None, length=n_blocks)[0]


@dataclasses.dataclass(frozen=True)
class SceneChecks:
    """Numerical-acceleration checks of C.1.1.4 for a scene (SI).

    - `dt` s, `dt_critical` s (``2 / omega_max``), `stability` = ``dt omega_max`` (stable < 2).
    - `youngs_modulus` Pa: effective matrix modulus ``E_eff = c k_s d_m`` (``k_s`` the bonds'
      series stiffness, c from the compression test, ``docs/mesoscale_engine.md``);
      `matrix_density` kg/m^3 after mass scaling.
    - `wave_speed` m/s ``sqrt(E_eff / rho_m)`` (C.8); `velocity_ratio` ``v_t / v_waves``.
    - `shear_rate` 1/s ``v_t / h_TB``; `inertial_number` ``gdot d_d / sqrt(p_n / rho_d)`` (C.9),
      dense-flow range 1e-3 .. 1e-1; `dense_flow` whether it lies there.
    """

    dt: float
    dt_critical: float
    stability: float
    youngs_modulus: float
    matrix_density: float
    wave_speed: float
    velocity_ratio: float
    shear_rate: float
    inertial_number: float
    dense_flow: bool

    def lines(self) -> list[str]:
        return [
            f"time step {self.dt:.3e} s, critical {self.dt_critical:.3e} s, "
            f"dt*omega_max = {self.stability:.3f} (stable < 2)",
            f"E_eff {self.youngs_modulus:.3e} Pa, rho_m {self.matrix_density:.4g} kg/m^3, "
            f"v_waves {self.wave_speed:.4g} m/s, "
            f"v_t/v_waves = {self.velocity_ratio:.3g}",
            f"shear rate {self.shear_rate:.3e} 1/s, inertial number I = {self.inertial_number:.3g} "
            f"({'dense flow' if self.dense_flow else 'outside the dense-flow range 1e-3..1e-1'})",
        ]


# E_eff / (k0 d_m) measured by the compression test on random Voronoi strips (1.01-1.11 over three
# strips of 60-134 grains, docs/mesoscale_engine.md; tests/test_meso_elastic.py)
MODULUS_COEFFICIENT = 1.06


def meso_scene_checks(
    model,
    *,
    matrix_density: float,
    debris_density: float,
    mean_grain_diameter: float,
    debris_diameter: float,
    layer_thickness: float,
    mass_scale: float = 1.0,
    modulus_coefficient: float = None,
) -> SceneChecks:
    """Compute the C.1.1.4 checks of a scene (see :class:`SceneChecks`; arguments in SI:
    densities kg/m^3 before mass scaling, diameters and the debris-layer thickness h_TB in m)."""
    c = MODULUS_COEFFICIENT if modulus_coefficient is None else modulus_coefficient
    k_s = float(np.mean(np.asarray(model.laws.bond.series_stiffness)))  # the stiffness that acts
    E = c * k_s * mean_grain_diameter
    rho = matrix_density * mass_scale
    vw = math.sqrt(E / rho)
    om = critical_frequency(model)
    dt = float(model.dt)
    v = abs(float(model.velocity))
    gdot = v / layer_thickness
    p = float(model.pressure)
    inum = (
        gdot * debris_diameter / math.sqrt(p / (debris_density * mass_scale)) if p > 0 else math.inf
    )
    return SceneChecks(
        dt=dt,
        dt_critical=2.0 / om,
        stability=dt * om,
        youngs_modulus=E,
        matrix_density=rho,
        wave_speed=vw,
        velocity_ratio=v / vw,
        shear_rate=gdot,
        inertial_number=inum,
        dense_flow=bool(1e-3 <= inum <= 1e-1),
    )


scene_checks = meso_scene_checks  # the name inside the engine

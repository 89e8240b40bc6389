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
    - `ok`: False if the run stopped on overflow or a non-finite value (only with ``throw=False``);
      `message`: why.
    """

    state: object
    frames: list
    compile_seconds: float
    run_seconds: float
    steps_per_second: float
    contact_updates_per_second: float
    ok: bool
    message: str


def frame_of(state) -> Frame:
    """A :class:`Frame` of a state (e.g. the initial one, the reference of :func:`wear_history`);
    the per-step fields (`workpiece_force`, `n_contacts`) are zero."""

    class _NoInfo:
        workpiece_force = np.zeros(2)
        n_contacts = 0

    return _frame(state, _NoInfo())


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


def _status(state):
    if bool(state.nlist.overflow):
        return (
            f"neighbour list overflow at step {int(state.step)}: a node had up to "
            f"{int(state.nlist.max_candidates)} candidate segments (capacity), a build up to "
            f"{int(state.nlist.max_pairs)} pairs (pair list of {state.nlist.segment.shape[0]}: "
            "capacity x debris nodes / 4) and a cell up to "
            f"{np.asarray(state.nlist.max_cell).tolist()} segments (cell capacities); "
            "raise the one exceeded"
        )
    if bool(state.nonfinite):
        return f"non-finite position or velocity at step {int(state.step)}: lower dt"
    return ""


def save_checkpoint(path: str, state) -> None:
    """Write ``state`` to ``path`` (``.npz``), atomically (a temporary file, then a rename)."""
    leaves = jax.tree_util.tree_leaves(state)
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as fh:
        np.savez(fh, *[np.asarray(jax.device_get(x)) for x in leaves])
    os.replace(tmp, path)


def load_checkpoint(path: str, like):
    """Read a state written by :func:`save_checkpoint`; ``like`` gives its structure (any state
    of the same model)."""
    leaves, tree = jax.tree_util.tree_flatten(like)
    with np.load(path) as z:
        arrs = [z[f"arr_{i}"] for i in range(len(leaves))]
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


def _bar(done, total, t0, stream):
    frac = done / total if total else 1.0
    w = 30
    el = _time.perf_counter() - t0
    eta = el / frac - el if frac > 0 else math.nan
    stream.write(
        f"\r[{'#' * int(w * frac):<{w}}] {done}/{total} steps, {el:.1f} s, eta {eta:.1f} s"
    )
    stream.flush()
    if done >= total:
        stream.write("\n")


def meso_simulate(
    model,
    state,
    n_steps: int,
    *,
    save_every: int | None = None,
    checkpoint: str | None = None,
    progress: bool = False,
    throw: bool = True,
    stream=None,
) -> MesoRun:
    """Advance ``state`` by ``n_steps`` steps of ``model.dt``.

    **Arguments:**

    - `model`: :class:`MesoModel`; `state`: :class:`MesoState` (e.g. :func:`initial_state`, or
      one read back with :func:`load_checkpoint`).
    - `n_steps`: steps to take (a multiple of `save_every`).
    - `save_every`: steps per chunk; a :class:`Frame` is saved after each (default: one chunk).
    - `checkpoint`: path of a ``.npz`` checkpoint rewritten after every chunk (this run's own
      output file; :func:`load_checkpoint` restarts from it).
    - `progress`: print a progress bar to `stream` (default ``sys.stderr``).
    - `throw`: raise ``RuntimeError`` on overflow of the neighbour list or a non-finite value
      (default); with False the run stops and returns ``ok = False`` with the message.

    **Returns:** a :class:`MesoRun`.
    """
    n_steps = int(n_steps)
    save_every = n_steps if save_every is None else int(save_every)
    if save_every < 1 or n_steps < 1 or n_steps % save_every:
        raise ValueError(
            f"n_steps = {n_steps} must be a positive multiple of save_every = {save_every} (steps)"
        )
    stream = sys.stderr if stream is None else stream
    msg = _status(state)
    if msg:
        if throw:
            raise RuntimeError(msg)
        return MesoRun(state, [], 0.0, 0.0, 0.0, 0.0, False, msg)
    t0 = _time.perf_counter()
    compiled = (
        _chunk.lower(model, state, save_every).compile() if hasattr(_chunk, "lower") else None
    )
    t_compile = _time.perf_counter() - t0
    run = (
        (lambda m, s: compiled(m, s, save_every))
        if compiled is not None
        else (lambda m, s: _chunk(m, s, save_every))
    )
    frames = []
    t0 = _time.perf_counter()
    updates = 0
    ok, msg = True, ""
    n_chunks = n_steps // save_every
    for c in range(n_chunks):
        state, info = run(model, state)
        jax.block_until_ready(state.position)
        updates += int(info.n_contact_updates)
        frames.append(_frame(state, info))
        if checkpoint is not None:
            save_checkpoint(checkpoint, state)
        if progress:
            _bar((c + 1) * save_every, n_steps, t0, stream)
        msg = _status(state)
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
    - `youngs_modulus` Pa: effective matrix modulus ``E_eff = c k0 d_m`` (the constant c from the
      compression test, ``docs/mesoscale_engine.md``); `matrix_density` kg/m^3 after mass scaling.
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


def scene_checks(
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
    k0 = float(np.mean(np.asarray(model.laws.bond.k0)))
    E = c * k0 * mean_grain_diameter
    rho = matrix_density * mass_scale
    vw = math.sqrt(E / rho)
    om = _omega_max(model)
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


def _omega_max(model) -> float:
    """Largest natural frequency estimate (rad/s) of the bodies on their bonds and contacts."""
    inv_m = np.asarray(model.inv_mass)
    inv_i = np.asarray(model.inv_inertia)
    m = np.asarray(model.mass)
    inertia = np.asarray(model.inertia)
    n = m.size
    k_lin = np.zeros(n)
    k_rot = np.zeros(n)
    if model.has_bonds:
        k0 = float(np.max(np.asarray(model.laws.bond.k0)))
        a, b = np.asarray(model.bond_a), np.asarray(model.bond_b)
        tr = np.asarray(model.bond_trib)
        ra, rb = np.asarray(model.bond_ra), np.asarray(model.bond_rb)
        np.add.at(k_lin, a, k0 * tr)
        np.add.at(k_rot, a, k0 * tr * (ra**2).sum(1))
        inner = b >= 0
        np.add.at(k_lin, b[inner], k0 * tr[inner])
        np.add.at(k_rot, b[inner], k0 * tr[inner] * (rb[inner] ** 2).sum(1))
    if model.has_debris:
        kd = float(np.max(np.asarray(model.laws.debris_matrix.k0)))
        nb = np.asarray(model.node_body)
        per = np.zeros(n)
        np.add.at(per, nb, np.asarray(model.node_trib))
        r = np.asarray(model.radius)
        k_lin += kd * 0.1 * per
        k_rot += kd * 0.1 * per * r**2
    free = (inv_m > 0) | (inv_i > 0)
    om = np.sqrt(np.maximum(k_lin / m, k_rot / np.maximum(inertia, 1e-300)))
    om = om[free] if free.any() else om
    return float(np.max(om))

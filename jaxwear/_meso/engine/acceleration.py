"""Fatigue cycle jumping: wear over many workpiece passes from a few resolved ones.

A *pass* is the workpiece sliding one period ``L_x`` of the cell (``L_x / v_t`` s, about 1.2e4
steps of the small test scene). In the thesis's law (C.17) the fatigue damage of a bond grows by a
small amount at every load increment above ``p_f``; over a pass, under a load that is
statistically the same pass after pass, each bond gains a nearly constant increment. Cycle
jumping (the classical method of fatigue computations, applied bond by bond) resolves a few
passes, measures that increment per bond, and adds ``N`` of them at once:

1. *settle*: run ``settle_passes`` unaccelerated (``warmup_passes`` the first time), so that
   the state after the previous jump re-equilibrates;
2. *measure*: run ``measure_passes`` unaccelerated and take each bond's change of damage over the
   window, divided by the window's passes: its fatigue increment per pass ``dD_i``. Bonds that
   were in **monotonic softening** at some step of the window are left out (``dD_i = 0``): a
   step in which the bond's damage grew while its traction sat on the softening envelope
   (``max(p_n, |p_t| / NT) >= (1 - envelope_tol) p_max(D)``, ``p_max(D) = p_lim (1 - D) +
   p_res D``; cases A2-A4 of Annex III) — that damage is set by the peak load, not by the number
   of cycles; so are bonds already broken;
3. *jump*: ``N = floor(max_increment / max_i dD_i)`` passes (at most `max_passes`; with
   `stop_at_break`, at most the passes after which the first bond reaches the ceiling), every
   bond ``D_i += N dD_i``; a bond that would cross the ceiling ``1 - break_margin`` is set to
   exactly it and flagged (with a margin, it breaks only in the resolved steps that follow;
   with 0 it breaks at the jump, and the next settle resolves the redistribution of its load).
   With `hold_on_event`, a window in which a bond broke or a grain was ejected gives no jump
   (``N = 0``): the load paths changed and the measured rate is not the next passes' one.

The equivalent sliding distance ``s = x_w + L_x sum N`` (``x_w`` the workpiece's resolved
travel) and the equivalent time ``s / v_t`` are tracked, so that the wear curve is plotted
against them. Every run also reports its :class:`RunInvariants` (v_t / v_waves, the inertial
number, the largest contact overlap against the node spacing, the damage per pass) and warns when
one is violated.

:func:`extrapolate_damage` is the jump itself (pure, jnp); :func:`cycle_jump_simulate` the host
loop (over jumps only: the resolved steps run in one compiled ``lax.scan`` of
:func:`jaxwear.meso_step`, reused for every chunk).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time as _time
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..._validation import check_positive, check_range
from .model import bond_law
from .run import _status as run_status
from .run import frame_of
from .step import meso_step

__all__ = [
    "CycleJump",
    "InvariantLimits",
    "RunInvariants",
    "Jump",
    "JumpRecord",
    "CycleJumpRun",
    "extrapolate_damage",
    "fatigue_increment",
    "run_invariants",
    "cycle_jump_simulate",
    "resolved_simulate",
]


@dataclasses.dataclass(frozen=True)
class CycleJump:
    """Parameters of fatigue cycle jumping (see the module's docstring).

    - `max_increment`: ΔD_max, the largest damage any bond may gain in one jump (-), in
      (0, 0.5]; the thesis-scale default 0.05.
    - `measure_passes`: passes resolved to measure the per-pass increments (> 0).
    - `settle_passes`: passes resolved after each jump before measuring (>= 0).
    - `warmup_passes`: passes resolved before the first measurement (>= 0): the initial
      compaction and first impacts, whose damage is not fatigue.
    - `max_passes`: the most passes one jump may add (int >= 1).
    - `stop_at_break`: shorten a jump to the passes after which the first extrapolated bond
      reaches D = 1, so that breaks happen in order and the others' rates are not used past
      the first one.
    - `hold_on_event`: no jump after a measurement window in which a bond broke (D reached 1)
      or a grain was ejected.
    - `envelope_tol`: relative distance to the softening envelope within which a damaging step
      counts as monotonic softening (-), in [0, 0.1].
    - `break_margin`: bonds are extrapolated up to the ceiling ``1 - break_margin`` at most
      (-), in [0, 0.1]: with 0, a bond that would cross 1 is set to exactly 1 (broken by the
      extrapolation); with a margin (default 1e-3), it stops at the ceiling (flagged) and breaks
      only if the resolved steps that follow take it there — a bond whose damage creeps towards
      1 at a decaying rate (it sheds its load as it softens) is not broken by a constant-rate
      extrapolation. Bonds at or above the ceiling are not extrapolated.
    - `rate`: the per-pass increment extrapolated: ``"min_halves"`` (default), per bond the
      smaller of the rates over the two halves of the measurement window (a burst of damage in
      one half, a load-path change, is not extrapolated; nor a rate that is decaying faster than
      the window), or ``"window"``, the rate over the whole window.
    """

    max_increment: float = 0.05
    measure_passes: float = 1.0
    settle_passes: float = 0.25
    warmup_passes: float = 0.5
    max_passes: int = 1_000_000
    stop_at_break: bool = True
    hold_on_event: bool = True
    envelope_tol: float = 1e-6
    rate: str = "min_halves"
    break_margin: float = 1e-3

    def __post_init__(self):
        if self.rate not in ("min_halves", "window"):
            raise ValueError(f"rate = {self.rate!r} must be 'min_halves' or 'window'")
        check_range("max_increment", self.max_increment, 0.0, 0.5, unit="(-)", lo_open=True)
        check_positive("measure_passes", self.measure_passes, "passes")
        check_range("settle_passes", self.settle_passes, 0.0, math.inf, unit="passes")
        check_range("warmup_passes", self.warmup_passes, 0.0, math.inf, unit="passes")
        if int(self.max_passes) != self.max_passes or self.max_passes < 1:
            raise ValueError(f"max_passes = {self.max_passes} must be an integer >= 1 (passes)")
        check_range("envelope_tol", self.envelope_tol, 0.0, 0.1, unit="(-)")
        check_range("break_margin", self.break_margin, 0.0, 0.1, unit="(-)")


@dataclasses.dataclass(frozen=True)
class InvariantLimits:
    """Limits of the invariants every run reports (see :class:`RunInvariants`).

    - `velocity_ratio`: largest v_t / v_waves (-), default 0.1 (thesis C.1.1.4, C.8).
    - `inertial_number`: (low, high) of the dense-flow range of I (C.9), default (1e-3, 1e-1).
    - `overlap_ratio`: largest contact overlap / node spacing (-), default 0.1.
    - `damage_per_pass`: largest fatigue damage increment of a bond per pass (-), default 0.1.
    """

    velocity_ratio: float = 0.1
    inertial_number: tuple = (1e-3, 1e-1)
    overlap_ratio: float = 0.1
    damage_per_pass: float = 0.1

    def __post_init__(self):
        check_positive("velocity_ratio", self.velocity_ratio, "(-)")
        lo, hi = self.inertial_number
        check_positive("inertial_number[0]", lo, "(-)")
        if not hi > lo:
            raise ValueError(f"inertial_number = ({lo}, {hi}) must have high > low (-)")
        check_positive("overlap_ratio", self.overlap_ratio, "(-)")
        check_positive("damage_per_pass", self.damage_per_pass, "(-)")


@dataclasses.dataclass(frozen=True)
class RunInvariants:
    """The invariants of a run against their limits (SI, dimensionless ratios).

    - `velocity_ratio`: v_t / v_waves, ``v_waves = sqrt(E_eff / rho_m)`` (C.8).
    - `inertial_number`: ``I = gdot d_d / sqrt(p_n / rho_d)`` (C.9).
    - `max_overlap` m: the largest normal overlap of a debris contact (with the matrix, another
      debris grain, the workpiece) over the resolved steps; `node_spacing` m: the mean
      tributary length of the debris contour nodes; `overlap_ratio` their ratio.
    - `damage_per_pass_max`, `damage_per_pass_mean`: the largest and the mean (over the bonds
      not broken) fatigue increment per pass, over the measurement windows (the largest of
      them); `monotonic_bonds`: the most bonds in monotonic softening in one window.
    - `limits`: :class:`InvariantLimits`; `violations`: one line per invariant violated.
    """

    velocity_ratio: float
    inertial_number: float
    max_overlap: float
    node_spacing: float
    overlap_ratio: float
    damage_per_pass_max: float
    damage_per_pass_mean: float
    monotonic_bonds: int
    limits: InvariantLimits
    violations: tuple

    @property
    def ok(self) -> bool:
        return not self.violations

    def lines(self) -> list[str]:
        lim = self.limits
        lo, hi = lim.inertial_number
        out = [
            f"v_t/v_waves = {self.velocity_ratio:.3g} (limit {lim.velocity_ratio:g})",
            f"inertial number I = {self.inertial_number:.3g} (range {lo:g}..{hi:g})",
            f"max contact overlap {self.max_overlap:.3e} m = {self.overlap_ratio:.3g} node "
            f"spacing ({self.node_spacing:.3e} m; limit {lim.overlap_ratio:g})",
            f"fatigue damage per pass: max {self.damage_per_pass_max:.3g}, mean "
            f"{self.damage_per_pass_mean:.3g} (limit {lim.damage_per_pass:g}); "
            f"{self.monotonic_bonds} bonds in monotonic softening in a window at most",
        ]
        out += [f"VIOLATED: {v}" for v in self.violations]
        return out

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["limits"] = dataclasses.asdict(self.limits)
        d["violations"] = list(self.violations)
        d["ok"] = self.ok
        return d


def run_invariants(
    checks,
    *,
    max_overlap: float,
    node_spacing: float,
    damage_per_pass_max: float,
    damage_per_pass_mean: float,
    monotonic_bonds: int = 0,
    limits: InvariantLimits = InvariantLimits(),
    warn: bool = True,
) -> RunInvariants:
    """:class:`RunInvariants` from a scene's checks and a run's measurements; warns
    (``RuntimeWarning``, one per violation) when `warn`.

    **Arguments:** `checks`: the scene's :class:`jaxwear.meso_scene_checks` result (its
    `velocity_ratio` and `inertial_number`); `max_overlap`, `node_spacing` m;
    `damage_per_pass_max`, `damage_per_pass_mean` (-) per pass; `monotonic_bonds` count;
    `limits`: :class:`InvariantLimits`.
    """
    check_positive("node_spacing", node_spacing, "m")
    vr, inum = float(checks.velocity_ratio), float(checks.inertial_number)
    ratio = float(max_overlap) / float(node_spacing)
    bad = []
    if not vr <= limits.velocity_ratio:
        bad.append(f"v_t/v_waves = {vr:.3g} > {limits.velocity_ratio:g}")
    lo, hi = limits.inertial_number
    if not lo <= inum <= hi:
        bad.append(f"inertial number I = {inum:.3g} outside {lo:g}..{hi:g}")
    if not ratio <= limits.overlap_ratio:
        bad.append(f"contact overlap / node spacing = {ratio:.3g} > {limits.overlap_ratio:g}")
    if not damage_per_pass_max <= limits.damage_per_pass:
        bad.append(
            f"fatigue damage per pass {damage_per_pass_max:.3g} > {limits.damage_per_pass:g}"
        )
    if warn:
        for b in bad:
            warnings.warn(f"run invariant violated: {b}", RuntimeWarning, stacklevel=2)
    return RunInvariants(
        velocity_ratio=vr,
        inertial_number=inum,
        max_overlap=float(max_overlap),
        node_spacing=float(node_spacing),
        overlap_ratio=ratio,
        damage_per_pass_max=float(damage_per_pass_max),
        damage_per_pass_mean=float(damage_per_pass_mean),
        monotonic_bonds=int(monotonic_bonds),
        limits=limits,
        violations=tuple(bad),
    )


# ---------------------------------------------------------------- the jump (pure)


class Jump(eqx.Module):
    """One extrapolation: the new damage and what limited it.

    - `damage` (nb,): damage after the jump (-).
    - `n_passes` int: passes added, N (0: no jump).
    - `clipped` (nb,) bool: bonds whose extrapolated damage reached the ceiling
      ``1 - break_margin`` (set to exactly it).
    - `peak` (-): the largest increment per pass, ``max_i dD_i``.
    - `n_cap`, `n_break` int: N allowed by ΔD_max alone and by the first break alone (the
      bound on N when no bond is extrapolated).
    """

    damage: jax.Array
    n_passes: jax.Array
    clipped: jax.Array
    peak: jax.Array
    n_cap: jax.Array
    n_break: jax.Array


def fatigue_increment(damage_start, damage_end, monotonic, window_passes):
    """Per-bond fatigue increment per pass (-): ``(D_end - D_start) / window_passes`` for bonds
    neither in monotonic softening in the window (`monotonic`) nor broken at its end, else 0.

    **Arguments:** `damage_start`, `damage_end` (nb,) damage at the window's ends (-);
    `monotonic` (nb,) bool; `window_passes`: the window's length in passes (> 0).
    """
    d0 = jnp.asarray(damage_start, jnp.float64)
    d1 = jnp.asarray(damage_end, jnp.float64)
    keep = ~jnp.asarray(monotonic, bool) & (d1 < 1.0)
    return jnp.where(keep, (d1 - d0) / window_passes, 0.0)


def extrapolate_damage(damage, increment, strategy: CycleJump, max_passes=None) -> Jump:
    """Extrapolate every bond's damage over ``N`` passes (the jump of cycle jumping).

    ``N = min(floor(ΔD_max / max_i dD_i), max_passes)``; with ``strategy.stop_at_break`` also
    ``N <= min_i ceil((c - D_i) / dD_i)`` over the bonds with ``dD_i > 0`` and ``D_i < c``, with
    the ceiling ``c = 1 - strategy.break_margin``, so that the first bond to reach it does so at
    the jump's end. ``D_i + N dD_i >= c`` is set to exactly c (flagged in `clipped`; c = 1: the
    bond breaks). An increment per pass above ΔD_max gives ``N = 0`` (the state is returned
    unchanged).

    **Arguments:**

    - `damage` (nb,): damage before the jump, in [0, 1] (-).
    - `increment` (nb,): fatigue increment per pass (-), >= 0 (:func:`fatigue_increment`).
    - `strategy`: :class:`CycleJump`.
    - `max_passes`: optional further bound on N (e.g. the passes left to a run's horizon);
      default ``strategy.max_passes``.

    **Returns:** a :class:`Jump`.
    """
    D = jnp.asarray(damage, jnp.float64)
    inc = jnp.asarray(increment, jnp.float64)
    for name, v, lo, hi in (("damage", D, 0.0, 1.0), ("increment", inc, 0.0, math.inf)):
        try:
            arr = np.asarray(v)
        except (TypeError, jax.errors.TracerArrayConversionError):
            continue  # traced: the caller's concern
        check_range(name, arr, lo, hi, unit="(-)")
    if D.shape != inc.shape:
        raise ValueError(f"damage {D.shape} and increment {inc.shape} must have the same shape")
    cap = strategy.max_passes if max_passes is None else min(int(max_passes), strategy.max_passes)
    if cap < 0:
        raise ValueError(f"max_passes = {max_passes} must be >= 0 (passes)")
    big = jnp.asarray(cap, jnp.float64)
    top = 1.0 - strategy.break_margin  # the ceiling of extrapolated damage
    live = (inc > 0) & (D < top)
    peak = jnp.max(jnp.where(live, inc, 0.0), initial=0.0)
    n_cap = jnp.where(peak > 0, jnp.floor(strategy.max_increment / jnp.where(peak > 0, peak, 1.0)),
                      big)
    to_break = jnp.ceil((top - D) / jnp.where(live, inc, 1.0))
    # not bounded by `max_passes` of the call (the horizon), so that it names the first break
    n_break = jnp.min(
        jnp.where(live, to_break, float(strategy.max_passes)), initial=strategy.max_passes
    )
    n = jnp.minimum(n_cap, big)
    if strategy.stop_at_break:
        n = jnp.minimum(n, n_break)
    new = D + n * jnp.where(live, inc, 0.0)
    clipped = live & (new >= top)
    new = jnp.where(clipped, top, new)
    return Jump(
        damage=new,
        n_passes=n.astype(jnp.int64),
        clipped=clipped,
        peak=peak,
        n_cap=n_cap.astype(jnp.int64),
        n_break=n_break.astype(jnp.int64),
    )


# ---------------------------------------------------------------- resolved windows


class _Acc(eqx.Module):
    """Accumulated over a resolved window: bonds seen in monotonic softening, the largest
    contact overlap (m)."""

    monotonic: jax.Array
    overlap: jax.Array


def _acc0(model):
    return _Acc(
        monotonic=jnp.zeros(model.n_bond_nodes, bool), overlap=jnp.asarray(0.0, jnp.float64)
    )


def _on_envelope(bond, st, tol):
    """(nb,) bool: the bond's previous tractions sit on its softening envelope p_max(D)."""
    D = st.damage
    p_max = bond.p_lim * (1.0 - D) + bond.p_res * D
    p = jnp.maximum(st.p_n_prev, st.p_t_prev / bond.nt_ratio)
    return p >= (1.0 - tol) * p_max


def _overlap(state):
    worst = jnp.asarray(0.0, jnp.float64)
    for c in (state.contacts, state.wall):
        worst = jnp.maximum(worst, jnp.max(-c.gap_n_prev, initial=0.0))
    return worst


@eqx.filter_jit
def _window_chunk(model, state, acc, n: int, tol: float):
    def body(carry, _):
        s, a = carry
        new, _info = meso_step(model, s)
        if model.has_bonds:
            grew = new.bonds.damage > s.bonds.damage
            mono = a.monotonic | (grew & _on_envelope(bond_law(model), new.bonds, tol))
        else:
            mono = a.monotonic
        ov = jnp.maximum(a.overlap, _overlap(new)) if model.has_debris else a.overlap
        return (new, _Acc(monotonic=mono, overlap=ov)), None

    (state, acc), _ = jax.lax.scan(body, (state, acc), None, length=n)
    return state, acc


class _Runner:
    """Resolved windows in chunks of `chunk` steps (one compiled scan, reused)."""

    def __init__(self, model, chunk, tol):
        self.model, self.chunk, self.tol = model, int(chunk), float(tol)
        self.steps = 0
        self.seconds = 0.0

    def window(self, state, n_chunks, frames, on_frame):
        acc = _acc0(self.model)
        for _ in range(n_chunks):
            t0 = _time.perf_counter()
            state, acc = _window_chunk(self.model, state, acc, self.chunk, self.tol)
            jax.block_until_ready(state.position)
            self.seconds += _time.perf_counter() - t0
            self.steps += self.chunk
            frames.append(frame_of(state))
            on_frame(state)
            msg = run_status(self.model, state)[1]
            if msg:
                return state, acc, msg
        return state, acc, ""


def _node_spacing(model) -> float:
    if model.has_debris:
        return float(np.mean(np.asarray(model.node_trib)))
    return float(np.mean(np.asarray(model.bond_trib)))


# ---------------------------------------------------------------- the host loop


@dataclasses.dataclass(frozen=True)
class JumpRecord:
    """One cycle: where it started (equivalent distance, m), the measured increments per pass
    over the window (max, mean over the bonds not broken), the largest extrapolated one
    (`CycleJump.rate`), the bonds in monotonic softening, the events of its
    window (bonds broken, grains ejected), the passes added `n_passes`, the bonds broken by the
    extrapolation `n_clipped`, and what limited N (`"cap"`, `"break"`, `"horizon"`,
    `"max_passes"`, `"event"`, `"rate"`: an increment per pass above ΔD_max)."""

    distance: float
    peak: float
    mean: float
    peak_extrapolated: float
    monotonic: int
    broken_in_window: int
    ejected_in_window: int
    n_passes: int
    n_clipped: int
    limited_by: str


@dataclasses.dataclass
class CycleJumpRun:
    """Outcome of :func:`cycle_jump_simulate` (or of :func:`resolved_simulate`: no jumps).

    - `state`: the final :class:`MesoState`; `frames`: :class:`jaxwear.MesoRun`-like frames
      after each chunk and after each jump (its damage), with `distance` (m) and
      `equivalent_time` (s) beside them (one per frame).
    - `jumps`: list of :class:`JumpRecord`; `passes_jumped`: passes added in all.
    - `resolved_steps`, `run_seconds`; `equivalent_passes`; `speedup`: equivalent passes over
      resolved passes.
    - `invariants`: :class:`RunInvariants`; `ok`, `message`: False and why if the run stopped
      (overflow, non-finite) or an invariant is violated.
    """

    state: object
    frames: list
    distance: np.ndarray
    equivalent_time: np.ndarray
    jumps: list
    passes_jumped: int
    resolved_steps: int
    run_seconds: float
    equivalent_passes: float
    speedup: float
    invariants: RunInvariants
    ok: bool
    message: str

    def summary(self) -> dict:
        """A JSON-able summary (the run's invariants included)."""
        return dict(
            passes_jumped=self.passes_jumped,
            resolved_steps=self.resolved_steps,
            run_seconds=self.run_seconds,
            equivalent_passes=self.equivalent_passes,
            speedup=self.speedup,
            invariants=self.invariants.as_dict(),
            jumps=[dataclasses.asdict(j) for j in self.jumps],
            ok=self.ok,
            message=self.message,
        )


def _chunks(passes, pass_steps, chunk):
    return int(round(passes * pass_steps / chunk))


def cycle_jump_simulate(
    model,
    state,
    strategy: CycleJump,
    passes: float,
    *,
    checks,
    chunk: int = 500,
    limits: InvariantLimits = InvariantLimits(),
    throw: bool = True,
    progress: bool = False,
    stream=None,
) -> CycleJumpRun:
    """Run ``model`` from ``state`` to `passes` equivalent workpiece passes by fatigue cycle
    jumping (:class:`CycleJump`; the method in the module's docstring).

    **Arguments:**

    - `model`: :class:`jaxwear.MesoModel` with a workpiece (v_t != 0); `state`: its
      :class:`jaxwear.MesoState`.
    - `strategy`: :class:`CycleJump`.
    - `passes`: equivalent passes to reach (> 0); a pass is ``L_x / |v_t|`` s.
    - `checks`: the scene's :func:`jaxwear.meso_scene_checks` (v_t / v_waves, I).
    - `chunk`: steps per compiled chunk (a frame after each); the windows are rounded to whole
      chunks.
    - `limits`: :class:`InvariantLimits`.
    - `throw`: raise ``RuntimeError`` on overflow or a non-finite state (default); False stops
      and returns ``ok = False``.
    - `progress`: one line per cycle to `stream` (default ``sys.stderr``).

    **Returns:** a :class:`CycleJumpRun`; its invariants are warned about when violated.
    """
    return _drive(model, state, strategy, passes, checks, chunk, limits, throw, progress, stream)


def resolved_simulate(
    model,
    state,
    passes: float,
    *,
    checks,
    chunk: int = 500,
    measure_passes: float = 1.0,
    warmup_passes: float = 0.5,
    limits: InvariantLimits = InvariantLimits(),
    throw: bool = True,
) -> CycleJumpRun:
    """The unaccelerated reference of :func:`cycle_jump_simulate`: `passes` passes resolved
    step by step (the same compiled chunks), with the same invariants measured over windows
    of `measure_passes` passes after `warmup_passes` (whose damage is not counted in the
    damage per pass), and no jump."""
    strat = CycleJump(
        measure_passes=measure_passes, settle_passes=0.0, warmup_passes=warmup_passes,
        max_passes=1, max_increment=0.5, rate="window",
    )
    return _drive(model, state, strat, passes, checks, chunk, limits, throw, False, None,
                  jump=False)


def _drive(model, state, strategy, passes, checks, chunk, limits, throw, progress, stream,
           jump=True):
    check_positive("passes", passes, "passes")
    if int(chunk) != chunk or chunk < 1:
        raise ValueError(f"chunk = {chunk} must be an integer >= 1 (steps)")
    v = abs(float(model.velocity))
    if not (model.has_workpiece and v > 0):
        raise ValueError(
            f"cycle jumping needs a sliding workpiece (has_workpiece = {model.has_workpiece}, "
            f"v_t = {v} m/s): a pass is L_x / v_t"
        )
    stream = sys.stderr if stream is None else stream
    L = float(model.length)
    pass_steps = L / v / float(model.dt)
    n_warm = _chunks(strategy.warmup_passes, pass_steps, chunk)
    n_settle = _chunks(strategy.settle_passes, pass_steps, chunk)
    n_meas = max(1, _chunks(strategy.measure_passes, pass_steps, chunk))
    runner = _Runner(model, chunk, strategy.envelope_tol)
    x0 = float(state.workpiece[0])
    jumped = 0
    frames, dist = [frame_of(state)], [0.0]

    def on_frame(s):
        dist.append(float(s.workpiece[0]) - x0 + jumped * L)

    def here(s):
        return float(s.workpiece[0]) - x0 + jumped * L

    records = []
    worst = dict(overlap=0.0, peak=0.0, mean=0.0, mono=0)
    msg = ""
    target = float(passes) * L
    first = True
    step_len = chunk * v * float(model.dt)  # sliding distance of one chunk, m

    def left_chunks():
        # whole chunks up to the horizon (the last window is cut there)
        return max(0, math.ceil((target - here(state)) / step_len - 1e-6))

    while left_chunks() > 0 and not msg:
        pre = min(n_warm if first else n_settle, left_chunks())
        first = False
        if pre:
            state, acc, msg = runner.window(state, pre, frames, on_frame)
            worst["overlap"] = max(worst["overlap"], float(acc.overlap))
            if msg:
                break
        n_win = min(n_meas, left_chunks())
        if n_win == 0:
            break
        d_start = state.bonds.damage
        act0 = int(jnp.sum(state.active))
        halves = strategy.rate == "min_halves" and n_win >= 2
        h1 = n_win // 2 if halves else n_win
        state, acc, msg = runner.window(state, h1, frames, on_frame)
        d_mid = state.bonds.damage
        if halves and not msg:
            state, acc2, msg = runner.window(state, n_win - h1, frames, on_frame)
            acc = _Acc(monotonic=acc.monotonic | acc2.monotonic,
                       overlap=jnp.maximum(acc.overlap, acc2.overlap))
        worst["overlap"] = max(worst["overlap"], float(acc.overlap))
        if msg:
            break
        d_end = state.bonds.damage
        inc = fatigue_increment(d_start, d_end, acc.monotonic, n_win * chunk / pass_steps)
        if halves:
            i1 = fatigue_increment(d_start, d_mid, acc.monotonic, h1 * chunk / pass_steps)
            i2 = fatigue_increment(d_mid, d_end, acc.monotonic,
                                   (n_win - h1) * chunk / pass_steps)
            inc_jump = jnp.minimum(i1, i2)
        else:
            inc_jump = inc
        intact = np.asarray(d_end) < 1.0
        inc_np = np.asarray(inc)
        peak = float(inc_np.max(initial=0.0))
        mean = float(inc_np[intact].mean()) if intact.any() else 0.0
        n_mono = int(jnp.sum(acc.monotonic))
        worst["peak"] = max(worst["peak"], peak)
        worst["mean"] = max(worst["mean"], mean)
        worst["mono"] = max(worst["mono"], n_mono)
        broke = int(jnp.sum((d_start < 1.0) & (d_end >= 1.0)))
        ejected = act0 - int(jnp.sum(state.active))
        left = int(math.floor((target - here(state)) / L + 1e-9))
        n, n_clip, why = 0, 0, "horizon"
        if not jump:
            why = "resolved"
        elif strategy.hold_on_event and (broke or ejected):
            why = "event"
        elif left >= 1:
            j = extrapolate_damage(d_end, inc_jump, strategy, max_passes=left)
            n = int(j.n_passes)
            if n >= 1:
                state = eqx.tree_at(lambda s: s.bonds.damage, state, j.damage)
                n_clip = int(jnp.sum(j.clipped))
                jumped += n
                f = frame_of(state)
                frames.append(f)
                dist.append(here(state))
            bounds = {
                "cap": int(j.n_cap),
                "break": int(j.n_break) if strategy.stop_at_break else math.inf,
                "horizon": left,
                "max_passes": strategy.max_passes,
            }
            why = "rate" if n == 0 else min(bounds, key=bounds.get)  # ties: the first
        records.append(
            JumpRecord(
                distance=here(state) - n * L,
                peak=peak,
                mean=mean,
                peak_extrapolated=float(jnp.max(inc_jump, initial=0.0)),
                monotonic=n_mono,
                broken_in_window=broke,
                ejected_in_window=ejected,
                n_passes=n,
                n_clipped=n_clip,
                limited_by=why,
            )
        )
        if progress:
            stream.write(
                f"cycle {len(records)}: s = {here(state) / L:.2f} passes, peak dD/pass "
                f"{peak:.3g}, N = {n} ({why}), {runner.steps} steps resolved\n"
            )
            stream.flush()
    inv = run_invariants(
        checks,
        max_overlap=worst["overlap"],
        node_spacing=_node_spacing(model),
        damage_per_pass_max=worst["peak"],
        damage_per_pass_mean=worst["mean"],
        monotonic_bonds=worst["mono"],
        limits=limits,
    )
    if msg and throw:
        raise RuntimeError(msg)
    resolved_passes = runner.steps / pass_steps
    eq = here(state) / L
    dist_a = np.asarray(dist)
    return CycleJumpRun(
        state=state,
        frames=frames,
        distance=dist_a,
        equivalent_time=dist_a / v,
        jumps=records,
        passes_jumped=jumped,
        resolved_steps=runner.steps,
        run_seconds=runner.seconds,
        equivalent_passes=eq,
        speedup=eq / resolved_passes if resolved_passes > 0 else math.inf,
        invariants=inv,
        ok=(not msg) and inv.ok,
        message=msg or "; ".join(inv.violations),
    )


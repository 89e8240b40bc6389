"""A batch of scenes of the same shapes stepped as one program, the rebuild decided for the batch.

Under ``jax.vmap`` the ``lax.cond`` of :func:`meso_step`'s neighbour-list rebuild has a batched
predicate, so XLA turns it into a ``select`` that evaluates both branches: a batched step built
by ``vmap(meso_step)`` (what :func:`jaxwear.sweep` makes of a step) builds the list at every
step, 20x the unbatched step's cost at L_x = 20 um (``benchmarks/results/meso_thesis_rve.md``,
section "vmap"). Here the decision is taken once for the whole batch, outside the ``vmap``: the
members' predicates are reduced with ``any`` and one unbatched ``lax.cond`` either rebuilds
every member's list (``vmap`` of the build) or keeps them all. A member whose own list was still
valid is rebuilt early, which is always allowed (a build keeps every pair within the skin and
carries the histories of the pairs it keeps), so each member follows the physics of its own
unbatched run; its sums may be taken in another order after an extra build (last bits).

What may differ between members: every array of the model (a law parameter, a pressure, a
velocity) and every array of the state, as long as the shapes and the static configuration
(switches, capacities, counts) are the same. Scenes built from different microstructures have
other array shapes and cannot share a batch (:func:`stack_meso_models` says which array
differs). With several devices the members are split over them (as :func:`jaxwear.sweep`
splits its batch); only the rebuild decision is reduced across them.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from ..._numerics.sweep import batch_sharding
from .detection import build_neighbour_list, needs_rebuild
from .run import _status, compile_cached
from .step import advance, meso_step

__all__ = ["MesoBatch", "MesoBatchRun", "stack_meso_models", "stack_meso_states",
           "meso_batch_step", "meso_batch_simulate", "unstack"]


class MesoBatch(eqx.Module):
    """``size`` models of the same structure: ``model`` holds each leaf that differs between
    them with a leading axis of length ``size`` and each shared leaf once; ``axes`` (static) is
    the flat tuple of ``vmap`` axes of ``model``'s leaves (0: batched, None: shared)."""

    model: object
    axes: tuple = eqx.field(static=True)
    size: int = eqx.field(static=True)

    def member(self, i: int):
        """The model of member ``i`` (its own leaves, the shared ones)."""
        leaves, tree = jax.tree_util.tree_flatten(self.model)
        return jax.tree_util.tree_unflatten(
            tree, [x if a is None else x[i] for x, a in zip(leaves, self.axes, strict=True)]
        )

    @property
    def in_axes(self):
        """The ``vmap`` ``in_axes`` of ``model``: a pytree of 0 and None like it."""
        tree = jax.tree_util.tree_structure(self.model)
        return jax.tree_util.tree_unflatten(tree, list(self.axes))


def _paths(tree):
    return [jax.tree_util.keystr(k) for k, _ in jax.tree_util.tree_flatten_with_path(tree)[0]]


def _same(a, b) -> bool:
    if eqx.is_array(a) or eqx.is_array(b):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and a.dtype == b.dtype and bool(np.array_equal(a, b))
    return a == b


def stack_meso_models(models: Sequence) -> MesoBatch:
    """The :class:`MesoBatch` of `models` (:class:`MesoModel` of the same structure).

    A leaf equal in every model is kept once; a leaf that differs is stacked along a new
    leading axis. **Raises** ``ValueError`` before anything is computed when `models` is empty,
    when their static configuration differs (switches, capacities, counts: another tree), or
    when a leaf that differs has other shapes in different models (e.g. two microstructures),
    naming the leaf and the shapes."""
    models = list(models)
    if not models:
        raise ValueError("models is empty: give at least one MesoModel")
    leaves0, tree0 = jax.tree_util.tree_flatten(models[0])
    names = _paths(models[0])
    flat = [leaves0]
    for i, m in enumerate(models[1:], 1):
        leaves, tree = jax.tree_util.tree_flatten(m)
        if tree != tree0:
            raise ValueError(
                f"models[{i}] has another static configuration than models[0] (switches, "
                "capacities or counts differ): a batch needs one compiled step for all members"
            )
        flat.append(leaves)
    out, axes = [], []
    for j, name in enumerate(names):
        col = [f[j] for f in flat]
        if all(_same(col[0], x) for x in col[1:]):
            out.append(col[0])
            axes.append(None)
            continue
        shapes = {np.shape(x) for x in col}
        if len(shapes) > 1:
            raise ValueError(
                f"model leaf {name} has shapes {sorted(shapes)} in different models: members of "
                "a batch need the same array shapes (scenes of one microstructure and debris "
                "layer; other seeds or sizes run as separate programs)"
            )
        out.append(jnp.stack([jnp.asarray(x) for x in col]))
        axes.append(0)
    return MesoBatch(jax.tree_util.tree_unflatten(tree0, out), tuple(axes), len(models))


def stack_meso_states(states: Sequence):
    """`states` (:class:`MesoState` of the same shapes) stacked along a leading axis.
    **Raises** ``ValueError`` naming the first leaf whose shapes differ."""
    states = list(states)
    if not states:
        raise ValueError("states is empty: give at least one MesoState")
    names = _paths(states[0])
    cols = zip(*[jax.tree_util.tree_leaves(s) for s in states], strict=True)
    for name, col in zip(names, cols, strict=True):
        shapes = {np.shape(x) for x in col}
        if len(shapes) > 1:
            raise ValueError(f"state leaf {name} has shapes {sorted(shapes)} in different states")
    return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *states)


def unstack(tree, i: int):
    """Member ``i`` of a stacked pytree (states, step infos)."""
    return jax.tree_util.tree_map(lambda x: x[i], tree)


def meso_batch_step(batch: MesoBatch, states):
    """One step of every member of `batch` (:class:`MesoBatch`) from `states` (stacked
    :class:`MesoState`): the members' rebuild predicates reduced with ``any`` into one
    unbatched ``lax.cond``, then the rest of the step (:func:`step.advance`) under ``vmap``.
    **Returns:** ``(new_states, infos)``, both stacked."""
    model, axes = batch.model, batch.in_axes
    nlist, contacts = states.nlist, states.contacts
    if model.has_debris:
        need = jax.vmap(needs_rebuild, in_axes=(axes, 0))(model, states)
        nlist, contacts = jax.lax.cond(
            jnp.any(need),
            lambda: jax.vmap(build_neighbour_list, in_axes=(axes, 0, 0, 0))(
                model, states, states.nlist, states.contacts
            ),
            lambda: (states.nlist, states.contacts),
        )
    return jax.vmap(advance, in_axes=(axes, 0, 0, 0))(model, states, nlist, contacts)


def _member_chunks(batch, states, n: int):
    """Each member's own chunk of `n` steps (:func:`meso_step`, its own ``lax.cond``s), the
    members one after the other in one program (``lax.map``)."""
    leaves, tree = jax.tree_util.tree_flatten(batch.model)
    own = [x for x, a in zip(leaves, batch.axes, strict=True) if a == 0]

    def one(args):
        mine, state = args
        it = iter(mine)
        model = jax.tree_util.tree_unflatten(
            tree, [next(it) if a == 0 else x for x, a in zip(leaves, batch.axes, strict=True)]
        )

        def body(s, _):
            s, info = meso_step(model, s)
            return s, info.n_contact_updates

        state, updates = jax.lax.scan(body, state, None, length=n)
        return state, jnp.sum(updates)

    return jax.lax.map(one, (own, states))


@eqx.filter_jit
def _batch_chunk(batch, states, n: int, mode: str, devices: tuple):
    del devices  # static, so that each set of devices (the inputs' shardings) compiles its own
    if mode == "map":
        return _member_chunks(batch, states, n)

    def body(s, _):
        s, info = meso_batch_step(batch, s)
        return s, info.n_contact_updates

    states, updates = jax.lax.scan(body, states, None, length=n)
    return states, jnp.sum(updates, axis=0)


_COMPILED: dict = {}
MODES = ("auto", "vmap", "map")


def _compiled(batch, states, n: int, mode: str, devices: tuple):
    """The compiled chunk for this batch's and states' structure, mode and devices (one per
    process, :func:`run.compile_cached`), and the seconds its compilation took now."""
    return compile_cached(_COMPILED, _batch_chunk, batch, states, n, mode, devices)


@dataclass(frozen=True)
class MesoBatchRun:
    """What :func:`meso_batch_simulate` returns.

    - `states`: the stacked final :class:`MesoState`; `members`: the number of members;
    - `compile_seconds`, `run_seconds`: compilation and run wall time (s);
    - `steps_per_second`: batch steps per second (each advances every member by one step);
    - `contact_updates`: (members,) contact updates of each member over the run (counted as
      in :func:`step.forces`: pairs that act, not slots);
    - `builds`: (members,) neighbour-list builds of each member during the run (with
      ``mode="vmap"`` the same for every member: one decision for the batch; with ``"map"``
      each member's own);
    - `ok`, `messages`: False and each failing member's message when a member failed (an
      overflow or a non-finite state; the run stops at the chunk where it happened).
    """

    states: object
    members: int
    compile_seconds: float
    run_seconds: float
    steps_per_second: float
    contact_updates: np.ndarray
    builds: np.ndarray
    ok: bool
    messages: tuple

    def state_of(self, i: int):
        """The final :class:`MesoState` of member ``i``."""
        return unstack(self.states, i)

    @property
    def contact_updates_per_second(self) -> float:
        """All members' contact updates per second of wall time (1/s)."""
        u = float(np.sum(self.contact_updates))
        return u / self.run_seconds if self.run_seconds > 0 else math.inf


def _shard(batch: MesoBatch, states, devices):
    """`batch`'s batched leaves and `states` split along the batch axis over `devices`, the
    shared leaves replicated (as :func:`jaxwear.sweep` does)."""
    sh = batch_sharding(devices)
    rep = NamedSharding(sh.mesh, PartitionSpec())
    leaves, tree = jax.tree_util.tree_flatten(batch.model)
    leaves = [x if not eqx.is_array(x) else jax.device_put(x, rep if a is None else sh)
              for x, a in zip(leaves, batch.axes, strict=True)]
    batch = MesoBatch(jax.tree_util.tree_unflatten(tree, leaves), batch.axes, batch.size)
    return batch, jax.device_put(states, sh)


def meso_batch_simulate(batch: MesoBatch, states, n_steps: int, *, chunk: int | None = None,
                        throw: bool = True, devices: Sequence | None = None,
                        mode: str = "auto") -> MesoBatchRun:
    """Advance every member of `batch` by `n_steps` steps of its ``dt``, in compiled chunks of
    `chunk` steps (default: one chunk), checking every member after each chunk.

    **Arguments:** `batch`: :class:`MesoBatch` (:func:`stack_meso_models`); `states`: stacked
    :class:`MesoState` (:func:`stack_meso_states`) of ``batch.size`` members; `n_steps`: a
    positive multiple of `chunk`; `throw`: raise ``RuntimeError`` with the failing members'
    messages (default) or return ``ok = False``; `devices`: the devices to split the members
    over (default every local device; one device: a plain batch). Each device steps its
    members; only the rebuild decision (one boolean) is reduced over the devices. `mode`:
    ``"vmap"``, the members vectorised (:func:`meso_batch_step`: one rebuild decision for the
    batch; the step's inner block skips become ``select`` s that evaluate every block);
    ``"map"``, each member's own compiled chunk one after the other in the same program
    (``lax.map``: every ``lax.cond`` stays a branch, the cost is the members' unbatched cost);
    ``"auto"`` (default), ``"map"`` on one CPU device, where vectorising across members gains
    nothing against the skipped blocks (``benchmarks/results/meso_thesis_rve.md``, section 2), and
    ``"vmap"`` on an accelerator or several devices.

    **Raises** ``ValueError`` before anything runs when the batch sizes disagree, the steps
    are not a multiple of the chunk, or the members' time steps differ (a batch step advances
    them together).
    """
    n_steps = int(n_steps)
    chunk = n_steps if chunk is None else int(chunk)
    if chunk < 1 or n_steps < 1 or n_steps % chunk:
        raise ValueError(
            f"n_steps = {n_steps} must be a positive multiple of chunk = {chunk} (steps)"
        )
    b = {int(np.shape(x)[0]) for x in jax.tree_util.tree_leaves(states)}
    if b != {batch.size}:
        raise ValueError(
            f"states has leading sizes {sorted(b)}; the batch has {batch.size} members: stack "
            "one state per model with stack_meso_states"
        )
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r}: expected one of {', '.join(map(repr, MODES))}")
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices is empty: give at least one jax.Device")
    if mode == "auto":
        mode = "map" if jax.default_backend() == "cpu" and len(devices) == 1 else "vmap"
    if mode == "map" and len(devices) > 1:
        raise ValueError(f"mode = 'map' steps the members one after the other on one device, "
                         f"got {len(devices)} devices: give devices=[one] or mode='vmap'")
    if batch.size % len(devices):
        raise ValueError(
            f"the batch's {batch.size} members do not divide over {len(devices)} devices: give "
            "a multiple of the device count, or devices=[...] with fewer"
        )
    dts = np.atleast_1d(np.asarray(batch.model.dt))
    if dts.size > 1 and not np.all(dts == dts[0]):
        raise ValueError(f"the members' time steps dt differ ({dts.min():.3g}..{dts.max():.3g} s):"
                         " give every member the same dt")
    msgs = tuple(m for i in range(batch.size)
                 if (m := _status(batch.member(i), unstack(states, i))[1]))
    if msgs:
        if throw:
            raise RuntimeError("; ".join(msgs))
        return MesoBatchRun(states, batch.size, 0.0, 0.0, 0.0, np.zeros(batch.size, np.int64),
                            np.zeros(batch.size, np.int64), False, msgs)
    reshard = None
    if len(devices) > 1:
        batch, states = _shard(batch, states, devices)
        # XLA may hand back some outputs (empty or replicated arrays) with another sharding
        # than the chunk was compiled for: put them back on the batch's before the next chunk
        reshard = batch_sharding(devices)
    builds0 = np.asarray(states.nlist.n_builds)
    dev = tuple(d.id for d in devices)
    compiled, t_compile = _compiled(batch, states, chunk, mode, dev)
    updates = np.zeros(batch.size, np.int64)
    done = 0
    t0 = _time.perf_counter()
    for _ in range(n_steps // chunk):
        states, u = compiled(batch, states, chunk, mode, dev)
        if reshard is not None:
            states = jax.device_put(states, reshard)
        jax.block_until_ready(states.position)
        updates += np.asarray(u, np.int64)
        done += chunk
        msgs = tuple(m for i in range(batch.size)
                     if (m := _status(batch.member(i), unstack(states, i))[1]))
        if msgs:
            break
    el = _time.perf_counter() - t0
    if msgs and throw:
        raise RuntimeError("; ".join(msgs))
    return MesoBatchRun(
        states, batch.size, t_compile, el, done / el if el > 0 else math.inf, updates,
        np.asarray(states.nlist.n_builds) - builds0, not msgs, msgs,
    )

"""Many scenes at once: ``jax.vmap`` over parameter sets, sharded over devices.

:func:`sweep` evaluates ``fn`` for every entry along the leading axis of its arguments, as one
compiled ``jit(vmap(fn))``. With ``devices`` (or by default every local device when there are
several) the batch is split along that axis over a one-axis device mesh
(``jax.sharding.NamedSharding(Mesh(devices, ("batch",)), PartitionSpec("batch"))``): each device
computes its slice, nothing is communicated, and the outputs come back sharded the same way. A
batch that does not divide by the device count is padded by repeating its last entry; the padding
is dropped from the outputs.

Everything ``fn`` closes over (grids, strategies, settings) is a constant of the compiled sweep;
only the batched arguments vary. The compiled ``jit(vmap(fn))`` is cached per ``fn`` (pass the
same function object to reuse it: a new ``lambda`` per call recompiles).

On CPU, several host devices can be forced for testing with
``XLA_FLAGS=--xla_force_host_platform_device_count=2`` set before JAX is imported.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

__all__ = ["batch_sharding", "sweep"]


def batch_sharding(devices: Sequence[jax.Device] | None = None) -> NamedSharding:
    """The sharding that splits an array's leading (batch) axis over ``devices`` (default: every
    local device) and replicates its other axes."""
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices is empty: give at least one jax.Device")
    return NamedSharding(Mesh(np.asarray(devices), ("batch",)), PartitionSpec("batch"))


@functools.lru_cache(maxsize=64)
def _compiled(fn: Callable) -> Callable:
    return jax.jit(jax.vmap(fn))


def _batch_size(args) -> int:
    sizes = {np.shape(x)[0] if np.ndim(x) else None for x in jax.tree_util.tree_leaves(args)}
    if None in sizes or len(sizes) != 1:
        raise ValueError(
            "every array in the swept arguments needs the same leading (batch) axis; got "
            f"leading sizes {sorted(s for s in sizes if s is not None)}"
            + (" and scalars" if None in sizes else "")
        )
    return sizes.pop()


def sweep(
    fn: Callable[..., Any],
    *args: Any,
    devices: Sequence[jax.Device] | None = None,
) -> Any:
    """``fn`` applied to every entry along the leading axis of ``args``, vmapped and sharded.

    **Arguments:**

    - ``fn``: ``(*entries) -> pytree``, pure and jit-able; called on one entry of each argument
      (the argument without its leading axis). Units: those of ``fn``.
    - ``args``: pytrees of arrays sharing one leading batch axis of size B >= 1.
    - ``devices``: the devices to split the batch over; default every local device (a plain
      ``vmap`` on one device when there is only one). ``[jax.devices()[0]]`` forces one.

    **Returns:** ``fn``'s outputs stacked along a leading axis of size B (sharded over
    ``devices`` when there are several).
    """
    if not args:
        raise ValueError("sweep needs at least one batched argument")
    b = _batch_size(args)
    if b == 0:
        raise ValueError("the batch is empty: the leading axis has size 0")
    devices = list(jax.local_devices() if devices is None else devices)
    compiled = _compiled(fn)
    if len(devices) == 1:
        args = jax.device_put(args, devices[0])
        return compiled(*args)
    pad = (-b) % len(devices)
    if pad:
        args = jax.tree_util.tree_map(
            lambda x: jnp.concatenate([x, jnp.repeat(jnp.asarray(x)[-1:], pad, axis=0)]), args
        )
    args = jax.device_put(args, batch_sharding(devices))
    out = compiled(*args)
    if pad:
        out = jax.tree_util.tree_map(lambda x: x[:b], out)
    return out

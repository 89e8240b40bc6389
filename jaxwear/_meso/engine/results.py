"""Result codes of a mesoscale run (the ``RESULTS`` pattern of optimistix / diffrax, as the film's
:class:`jaxwear._numerics.results.RESULTS`).

A run's state carries two sticky flags, set inside the compiled step: the neighbour list
overflowed (``MesoState.nlist.overflow``: a node had more candidate segments than the list's
capacity, or a cell more segments than its cell capacity, so a contact may have been missed) and a
position or velocity became NaN or infinite (``MesoState.nonfinite``). :func:`meso_result` turns
them into an item of :class:`RESULTS` (a JAX array underneath: it can be computed under ``jit``
and ``vmap``, e.g. for a batch of seeds); ``RESULTS.successful`` is the only success. When both
hold, the overflow is reported (a missed contact is the likelier cause of the blow-up).

The film's enumeration is not reused: its items (Newton, line search, film quadrature) are not
failures of an explicit time loop, and an item's message is what ``throw=True`` raises.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

__all__ = ["RESULTS", "meso_result", "result_name"]


class RESULTS(eqx.Enumeration):
    """Outcome of a mesoscale run; ``RESULTS.successful`` or one failure with its message."""

    successful = ""
    neighbour_overflow = (
        "neighbour list overflow: a node had more candidate segments than the list's capacity "
        "or a cell more segments than its cell capacity, so a contact may have been missed "
        "(the run is invalid from there); raise [numerics] capacity / cell_capacity / "
        "cell_capacity_matrix"
    )
    nonfinite = (
        "a position or velocity became NaN or infinite: the explicit step is unstable here; "
        "lower [numerics] dt_safety"
    )


def meso_result(state) -> RESULTS:
    """The :class:`RESULTS` item of a :class:`MesoState` (traced or not)."""
    out = RESULTS.where(jnp.asarray(state.nonfinite), RESULTS.nonfinite, RESULTS.successful)
    return RESULTS.where(jnp.asarray(state.nlist.overflow), RESULTS.neighbour_overflow, out)


def result_name(result: RESULTS) -> str:
    """The name of a (concrete) :class:`RESULTS` item, e.g. ``"neighbour_overflow"``."""
    code = int(result._value)
    for name, item in RESULTS._name_to_item.items():
        if int(item._value) == code:
            return name
    raise ValueError(f"result code {code} is not an item of RESULTS")

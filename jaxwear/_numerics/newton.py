"""Newton globalisation shared by the film stress solve and the Reynolds solves: a backtracking
line search with the Armijo test, and the stall stop.

Line search (:func:`backtracking`). From the current iterate with merit ``m0`` (a norm or a
squared norm of the residual) along a Newton direction, trials at ``t = 1, 1/2, 1/4, ...`` are
evaluated until one passes the Armijo test ``m(t) <= (1 - c t) m0`` with ``c = 1e-4`` (or ``m0 =
0``) and is finite, or until `max_trials` trials. ``t``, the merit and the acceptance can be
arrays: each entry then keeps its first accepted trial (the film solves all its points at once),
and the loop runs until every entry has one.

Stall stop (:func:`stall_update`): a solve that creeps is stopped after `max_stall` consecutive
steps that do not halve the merit since the last halving.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Int

__all__ = ["ARMIJO", "LineSearchState", "backtracking", "stall_update"]

ARMIJO = 1e-4  # sufficient-decrease constant of the Armijo test


class LineSearchState(eqx.Module):
    """State (and result) of :func:`backtracking`.

    - `trials`: trials evaluated; `step`: the accepted step ``t`` where `accepted`, else the
      next one that would be tried; `out`: the evaluated pytree of the accepted trial where
      `accepted`, else that of the last trial; `accepted` (scalar or per entry).
    """

    trials: Int[Array, ""]
    step: Array
    out: Any
    accepted: Array


def _select(take, new, old):
    return jax.tree_util.tree_map(
        lambda a, b: jnp.where(jnp.reshape(take, jnp.shape(take) + (1,) * (jnp.ndim(a)
                                                                          - jnp.ndim(take))),
                               a, b), new, old)


def backtracking(
    evaluate: Callable[[Array], tuple[Array, Any]],
    merit0: Array,
    init_out: Any,
    *,
    max_trials: int,
    accepted: Array | None = None,
    step0: Array | None = None,
) -> LineSearchState:
    """Backtracking line search with the Armijo test (module notes).

    **Arguments:**

    - `evaluate`: ``t -> (merit(t), out(t))``, `out` any pytree of arrays (the trial iterate,
      its residual, ...), evaluated at the step ``t`` (scalar or per entry).
    - `merit0`: the merit at ``t = 0`` (same shape as ``t``).
    - `init_out`: the pytree returned where no trial is ever evaluated (for entries already
      accepted on entry, see `accepted`).
    - `max_trials`: most trials (static).
    - `accepted`: entries that need no step (default none: a scalar False).
    - `step0`: first step (default 1, the shape of `merit0`).

    **Returns:** :class:`LineSearchState`.
    """
    m0 = merit0
    t0 = jnp.ones(jnp.shape(m0), jnp.result_type(m0)) if step0 is None else step0
    ok0 = jnp.zeros(jnp.shape(m0), bool) if accepted is None else accepted

    def cond(ls: LineSearchState):
        return (ls.trials < max_trials) & ~jnp.all(ls.accepted)

    def body(ls: LineSearchState):
        t = ls.step
        m_t, out_t = evaluate(t)
        good = ((m_t <= (1.0 - ARMIJO * t) * m0) | (m0 == 0)) & jnp.isfinite(m_t)
        take = good & ~ls.accepted
        # scalar search: the last trial is kept whether accepted or not; per entry: accepted
        # entries keep their first accepted trial
        out = out_t if jnp.ndim(take) == 0 else _select(take | ~ls.accepted, out_t, ls.out)
        ok = ls.accepted | good
        return LineSearchState(trials=ls.trials + 1, step=jnp.where(ok, t, 0.5 * t), out=out,
                               accepted=ok)

    return jax.lax.while_loop(
        cond, body, LineSearchState(trials=jnp.asarray(0), step=t0, out=init_out, accepted=ok0))


def stall_update(merit, mark, stall):
    """``(mark, stall)`` after a step to `merit`: a step that halves the merit since the last
    halving (`mark`) resets the stall count and moves the mark, any other adds one."""
    halved = merit <= 0.5 * mark
    return jnp.where(halved, merit, mark), jnp.where(halved, 0, stall + 1)

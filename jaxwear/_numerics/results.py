"""Result codes of every solve and fit (the optimistix / diffrax ``RESULTS`` pattern).

Each solution carries a ``result`` (an item of :class:`RESULTS`, a JAX array underneath, so it
can be produced inside ``jit`` and ``vmap``). ``result == RESULTS.successful`` is the only
success; every other item names one failure and holds the message that ``throw=True`` raises
(``result.error_if(x, result != RESULTS.successful)``). The booleans of the solutions
(``converged``, ``film_converged``) are derived from it.

When several failures hold at once, the first in this order is reported: nonfinite (NaN or inf
in the iterate or its residual), film_failed (a film stress solve of the final iterate did not
converge: the residuals are then not to be trusted either), outside_bounds, linear_solve_failed,
line_search_failed, stalled, max_steps_reached.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

__all__ = ["RESULTS", "first_failure"]


class RESULTS(eqx.Enumeration):
    """Outcome of a solve or a fit; ``RESULTS.successful`` or one failure with its message."""

    successful = ""
    max_steps_reached = (
        "did not converge: the most steps (max_newton or max_steps) were taken before the "
        "tolerance was met; raise the limit or loosen rtol, or pass throw=False to inspect the "
        "result")
    nonfinite = (
        "did not converge: the iterate or its residual became NaN or infinite; check the "
        "inputs (gap, rheology, velocities) or pass throw=False to inspect the result")
    stalled = (
        "did not converge: Newton stalled, max_stall consecutive steps did not halve the "
        "residual (the problem is too stiff for this grid or start); pass throw=False to "
        "inspect the result")
    line_search_failed = (
        "did not converge: the line search found no step that decreases the residual within "
        "max_backtracks halvings; pass throw=False to inspect the result")
    film_failed = (
        "did not converge: a film stress solve across the gap failed at some face point (see "
        "FilmQuadrature.max_steps and rtol); pass throw=False to inspect the result")
    linear_solve_failed = (
        "did not converge: the linear solve (CG with multigrid) did not reach rtol within "
        "max_iter; pass throw=False to inspect the result")
    diamond_exposed = (
        "the matrix receded beyond max_protrusion below the diamond tip (the diamond would be "
        "pulled out): the wear transient stopped there")
    integration_failed = (
        "the wear transient failed (a film solve did not converge, max_steps was reached or the "
        "step size collapsed); see solution.stats")
    outside_bounds = (
        "did not converge to a physical solution: a void fraction left [0, 1]; pass "
        "throw=False to inspect the result")


def first_failure(*cases) -> RESULTS:
    """The result of the first ``(condition, RESULTS item)`` pair whose condition holds, else
    ``RESULTS.successful`` (conditions are boolean scalars, traced or not)."""
    out = RESULTS.successful
    for cond, item in reversed(cases):
        out = RESULTS.where(jnp.asarray(cond), item, out)
    return out


def raise_if_failed(x, result: RESULTS, where: str = ""):
    """`x` unchanged, with a run-time error (``equinox.error_if``) raising the message of
    `result` when it is not ``RESULTS.successful``; `where` names the solve in the message.

    One ``error_if`` per failure item (a static loop over the enumeration): unlike
    ``result.error_if`` this also works on a result that comes out of a differentiated solve
    (``jax.grad`` of a ``custom_vjp``), whose integer code is then a JVP tracer.
    """
    for name, item in RESULTS._name_to_item.items():
        if name == "successful":
            continue
        message = RESULTS._index_to_message[int(item._value)]
        x = eqx.error_if(x, result == item, f"{where}: {message}" if where else message)
    return x

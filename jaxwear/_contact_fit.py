"""Calibration of CZM-fatigue parameters with optax (gradient descent through the law).

The measured (or synthetic) response of one bond along a prescribed gap history -- a
traction-separation curve, a fatigue damage curve, or both -- is compared with the law driven
along the same history (:func:`jaxwear.drive_contact`); the free parameters are optimised in
log-space (each one scaled by its initial value, so all start at 0 and stay positive) with
``optax.lbfgs``. Optional first stages use the smooth relaxation (:class:`Smooth`) at decreasing
temperatures, a continuation that gives a gradient where the exact law has none (a fatigue
threshold above every pressure of the data leaves the exact loss flat); the last stage and the
reported loss are always the exact law's.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import optax
from jaxtyping import Array, ArrayLike, Float

from ._contact import EXACT, Smooth, drive_contact
from ._czm import CZMParams, czm_fatigue, czm_initial_state
from ._validation import check_positive

__all__ = ["CZMFit", "fit_czm"]

_FREE = ("k0", "p_lim", "delta_res", "p_res", "p_f", "dD_f_n", "dD_f_t", "nt_ratio")


class CZMFit(eqx.Module):
    """Result of :func:`fit_czm`.

    **Arguments:**

    - `params`: the fitted :class:`CZMParams`.
    - `loss`: final loss with the exact law (dimensionless, see :func:`fit_czm`).
    - `loss_history`: loss at each iteration, shape ``(steps,)`` (with the relaxed law while the
      temperature is on).
    """

    params: CZMParams
    loss: Float[Array, ""]
    loss_history: Float[Array, " steps"]


def _with(params: CZMParams, names: Sequence[str], values: Array) -> CZMParams:
    return eqx.tree_at(lambda p: [getattr(p, n) for n in names], params, list(values))


def _loss(x, rel, problem):
    params_init, free, scale0, gaps_n, gaps_t, targets = problem
    params = _with(params_init, free, scale0 * jnp.exp(x))
    pn, pt, st = drive_contact(czm_fatigue, params, czm_initial_state(), gaps_n, gaps_t, rel)
    model = {"pn": pn, "pt": pt, "D": st.damage}
    return sum(
        jnp.mean((model[k] - v) ** 2) / jnp.maximum(jnp.max(jnp.abs(v)), 1e-300) ** 2
        for k, v in targets.items()
    )


_loss_jit = eqx.filter_jit(_loss)


@eqx.filter_jit
def _stage(x0, rel, problem, iterations):
    """``iterations`` L-BFGS steps (zoom line search) on the loss with relaxation ``rel``."""

    def f(x):
        return _loss(x, rel, problem)

    opt = optax.lbfgs()
    vg = optax.value_and_grad_from_state(f)

    def body(c, _):
        x, s = c
        val, g = vg(x, state=s)
        upd, s = opt.update(g, s, x, value=val, grad=g, value_fn=f)
        return (optax.apply_updates(x, upd), s), val

    (x, _), hist = jax.lax.scan(body, (x0, opt.init(x0)), None, length=iterations)
    return x, hist


def fit_czm(
    params_init: CZMParams,
    gaps_n: Float[ArrayLike, " T"],
    gaps_t: Float[ArrayLike, " T"],
    *,
    traction_n: Float[ArrayLike, " T"] | None = None,
    traction_t: Float[ArrayLike, " T"] | None = None,
    damage: Float[ArrayLike, " T"] | None = None,
    free: Sequence[str] = ("p_lim", "delta_res", "p_res"),
    iterations: int = 60,
    temperatures: Sequence[float] = (),
) -> CZMFit:
    """Fit CZM-fatigue parameters to the response of one bond along a gap history.

    The loss is the sum, over the targets given, of the mean squared misfit scaled by the
    target's largest magnitude: ``mean((p_model - p_data)^2) / max|p_data|^2`` for tractions and
    ``mean((D_model - D_data)^2) / max|D_data|^2`` for damage (dimensionless). It is minimised
    with ``optax.lbfgs`` (zoom line search) over ``log(value / initial value)`` of the free
    parameters: first one stage of `iterations` per temperature of the smooth relaxation in
    `temperatures` (a continuation: use decreasing values), then one stage with the exact law.

    **Arguments:**

    - `params_init`: starting :class:`CZMParams` (scalar leaves); the fixed parameters keep
      their values. Free parameters must start > 0.
    - `gaps_n`, `gaps_t`: the gap history, shape ``(T,)``, m.
    - `traction_n`, `traction_t`: target tractions after each step, shape ``(T,)``, Pa.
    - `damage`: target damage after each step, shape ``(T,)``, dimensionless.
    - `free`: names of the fitted fields of :class:`CZMParams`.
    - `iterations`: L-BFGS iterations per stage (static).
    - `temperatures`: dimensionless temperatures of the smooth stages before the exact one
      (empty: exact law only).

    **Returns:**

    A :class:`CZMFit` (its `loss_history` holds every iteration of every stage).
    """
    free = tuple(free)
    for n in free:
        if n not in _FREE:
            raise ValueError(f"free parameter {n!r} is not a CZMParams field; choose from {_FREE}")
        check_positive(f"params_init.{n}", getattr(params_init, n), "(initial free parameter)")
    if traction_n is None and traction_t is None and damage is None:
        raise ValueError("give at least one target: traction_n, traction_t or damage")
    if iterations < 1:
        raise ValueError(f"iterations = {iterations} must be >= 1")
    for t in temperatures:
        check_positive("temperatures", t, "(dimensionless)")
    gaps_n = jnp.asarray(gaps_n, dtype=jnp.float64)
    gaps_t = jnp.asarray(gaps_t, dtype=jnp.float64)
    targets = {
        k: jnp.asarray(v, dtype=jnp.float64)
        for k, v in (("pn", traction_n), ("pt", traction_t), ("D", damage))
        if v is not None
    }
    for k, v in targets.items():
        if v.shape != gaps_n.shape:
            raise ValueError(f"target {k} has shape {v.shape}, the gap history {gaps_n.shape}")
    scale0 = jnp.stack([jnp.asarray(getattr(params_init, n), dtype=jnp.float64) for n in free])
    problem = (params_init, free, scale0, gaps_n, gaps_t, targets)
    x = jnp.zeros(len(free))
    hists = []
    for rel in (*(Smooth(t) for t in temperatures), EXACT):
        # one compilation per kind of relaxation and problem shape, not per temperature
        x, h = _stage(x, rel, problem, iterations)
        hists.append(h)
    final = _loss_jit(x, EXACT, problem)
    final = eqx.error_if(final, ~jnp.isfinite(final), "fit_czm: the loss became NaN or infinite")
    return CZMFit(
        params=_with(params_init, free, scale0 * jnp.exp(x)),
        loss=final,
        loss_history=jnp.concatenate(hists),
    )

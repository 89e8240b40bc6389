"""Calibration of CZM-fatigue parameters (optax L-BFGS through the law, ``jaxwear.least_squares``).

The measured (or synthetic) response of one bond along a prescribed gap history -- a
traction-separation curve, a fatigue damage curve, or both -- is compared with the law driven
along the same history (:func:`jaxwear.drive_contact`). The residuals go to the project's
generic optax least-squares fit (:func:`jaxwear.least_squares`: L-BFGS with zoom line search,
positive parameters in log space, convergence on the gradient norm, standard errors). Optional
first stages use the smooth relaxation (:class:`SmoothRelaxation`) at decreasing temperatures, a
continuation that gives a gradient where the exact law has none (a fatigue threshold above every
pressure of the data leaves the exact loss flat); the last stage, its convergence check and its
statistics are always the exact law's.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..._numerics.least_squares import LeastSquaresResult, least_squares
from ..._numerics.results import RESULTS
from ..._validation import check_positive
from .base import EXACT, SmoothRelaxation, drive_contact
from .czm import CZMParams, czm_fatigue, czm_initial_state

__all__ = ["CZMFit", "fit_czm"]

_FREE = ("k0", "p_lim", "delta_res", "p_res", "p_f", "dD_f_n", "dD_f_t", "nt_ratio")


class CZMFit(eqx.Module):
    """Result of :func:`fit_czm`.

    **Arguments:**

    - `params`: the fitted :class:`CZMParams`.
    - `result`: the exact-law :class:`jaxwear.LeastSquaresResult` (free parameters, standard
      errors, residuals, convergence).
    - `stage_rss`: residual sum of squares (dimensionless, scaled residuals) at the end of each
      stage: the smooth ones, then the exact one.
    """

    params: CZMParams
    result: LeastSquaresResult
    stage_rss: Float[Array, " stages"]

    @property
    def code(self) -> RESULTS:
        """The :class:`~jaxwear.RESULTS` code of the exact-law fit (``result.result``; the
        field name `result` already holds the least-squares result)."""
        return self.result.result

    @property
    def converged(self):
        """Whether the exact-law fit converged (``code == RESULTS.successful``)."""
        return self.result.result == RESULTS.successful


def _residuals(free: dict[str, Array], data) -> Array:
    """Scaled misfits of the driven law: ``(model - target) / (max|target| sqrt(T))``."""
    params_init, gaps_n, gaps_t, targets, rel = data
    params = eqx.tree_at(
        lambda p: [getattr(p, n) for n in free], params_init, [free[n] for n in free]
    )
    pn, pt, st = drive_contact(czm_fatigue, params, czm_initial_state(), gaps_n, gaps_t, rel)
    model = {"pn": pn, "pt": pt, "D": st.damage}
    n = gaps_n.shape[0]
    return jnp.concatenate(
        [
            (model[k] - v) / (jnp.maximum(jnp.max(jnp.abs(v)), 1e-300) * jnp.sqrt(n))
            for k, v in sorted(targets.items())
        ]
    )


def fit_czm(
    params_init: CZMParams,
    gaps_n: Float[ArrayLike, " T"],
    gaps_t: Float[ArrayLike, " T"],
    *,
    traction_n: Float[ArrayLike, " T"] | None = None,
    traction_t: Float[ArrayLike, " T"] | None = None,
    damage: Float[ArrayLike, " T"] | None = None,
    free: Sequence[str] = ("p_lim", "delta_res", "p_res"),
    temperatures: Sequence[float] = (),
    gtol: float = 1e-11,
    max_steps: int = 500,
) -> CZMFit:
    """Fit CZM-fatigue parameters to the response of one bond along a gap history.

    The residuals are ``(model - target) / (max|target| sqrt(T))`` for each target given
    (tractions and/or damage), so each target weighs the same whatever its unit. The free
    parameters are fitted in log space (they stay > 0).

    **Arguments:**

    - `params_init`: starting :class:`CZMParams` (scalar leaves); the fixed parameters keep
      their values. Free parameters must start > 0.
    - `gaps_n`, `gaps_t`: the gap history, shape ``(T,)``, m.
    - `traction_n`, `traction_t`: target tractions after each step, shape ``(T,)``, Pa.
    - `damage`: target damage after each step, shape ``(T,)``, dimensionless.
    - `free`: names of the fitted fields of :class:`CZMParams`.
    - `temperatures`: dimensionless temperatures of smooth stages run before the exact one
      (decreasing; empty: exact law only). Smooth stages need not converge.
    - `gtol`, `max_steps`: convergence tolerance and iteration cap of each L-BFGS stage (see
      :func:`jaxwear.least_squares`); the exact stage raises ``RuntimeError`` if it does not
      converge.

    **Returns:**

    A :class:`CZMFit`.
    """
    free = tuple(free)
    if not free:
        raise ValueError("free must name at least one CZMParams field")
    for n in free:
        if n not in _FREE:
            raise ValueError(f"free parameter {n!r} is not a CZMParams field; choose from {_FREE}")
        check_positive(f"params_init.{n}", getattr(params_init, n), "(initial free parameter)")
    if traction_n is None and traction_t is None and damage is None:
        raise ValueError("give at least one target: traction_n, traction_t or damage")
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
        if v.shape != gaps_n.shape or gaps_n.ndim != 1:
            raise ValueError(f"target {k} has shape {v.shape}, the gap history {gaps_n.shape}")
    p = {n: float(getattr(params_init, n)) for n in free}
    rss = []
    for rel in (*(SmoothRelaxation(t) for t in temperatures), EXACT):
        exact = rel is EXACT
        res = least_squares(
            _residuals, p, (params_init, gaps_n, gaps_t, targets, rel),
            gtol=gtol, max_steps=max_steps, throw=exact,
        )
        p = {n: float(res.params[n]) for n in free}
        rss.append(res.rss)
    params = eqx.tree_at(
        lambda q: [getattr(q, n) for n in free],
        params_init,
        [jnp.asarray(res.params[n], dtype=jnp.float64) for n in free],
    )
    return CZMFit(params=params, result=res, stage_rss=jnp.stack(rss))

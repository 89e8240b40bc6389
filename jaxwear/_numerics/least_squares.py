"""Generic nonlinear least squares with optax: positive parameters in log space, L-BFGS, statistics.

Two entry points:

- :func:`least_squares` minimises ``0.5 * sum(r(p)^2)`` for any residual function
  ``r(params: dict, data) -> Array[N]`` (used by the rheology, scratch and cohesive-zone
  calibrations);
- :func:`curve_fit` wraps it for a model ``y = f(params, x)`` with linear residuals
  ``f - y`` or log residuals ``log f - log y``, and adds R² and AIC.

The optimiser is ``optax.lbfgs`` (zoom line search) run in a ``lax.while_loop`` until the
gradient norm of the scaled objective falls below ``gtol``. Parameters named in ``positive`` are
optimised as ``log p``. The whole fit is one ``jit``-compiled function per (residual function,
parameter names, options, data shape): new data values or starting points do not recompile;
:func:`curve_fit` pads the data to a power-of-two length (masked residuals) and selects the
residual kind at run time, so one compiled fit serves every data set of similar size.

Statistics at the optimum, in natural parameters: ``J = dr/dp``, ``s^2 = RSS / (N - P)``,
covariance ``s^2 (J^T J)^-1`` and standard errors its square-rooted diagonal (the same
definition as ``scipy.optimize.curve_fit`` with ``absolute_sigma=False``); R² is
``1 - RSS_lin / SS_tot`` on the data scale; AIC is the least-squares form
``N ln(RSS / N) + 2 P`` (Gaussian errors of unknown variance, additive constants dropped), RSS
being that of the residual used for the fit, so AICs compare models fitted to the same data with
the same residual.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optax.tree_utils as otu
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float

from .results import RESULTS, first_failure

__all__ = ["LeastSquaresResult", "least_squares", "curve_fit"]


class LeastSquaresResult(eqx.Module):
    """Outcome of a least-squares fit (natural, SI parameters).

    Fields: ``params`` / ``stderr`` (dicts name -> scalar array), ``covariance`` (P x P, in
    the order of ``names``), ``names``, ``residuals`` (N), ``rss``, ``n_data``, ``n_params``,
    ``r2`` (NaN when not defined, e.g. from :func:`least_squares`), ``aic``, ``steps``,
    ``grad_norm`` (of the scaled objective at the end), ``result``
    (:class:`~jaxwear._numerics.results.RESULTS`: ``successful``, ``nonfinite`` or
    ``max_steps_reached``). Property ``converged`` (``result == RESULTS.successful``).
    """

    params: dict[str, Array]
    stderr: dict[str, Array]
    covariance: Float[Array, "P P"]
    names: tuple[str, ...] = eqx.field(static=True)
    residuals: Float[Array, " N"]
    rss: Float[Array, ""]
    n_data: int = eqx.field(static=True)
    n_params: int = eqx.field(static=True)
    r2: Float[Array, ""]
    aic: Float[Array, ""]
    steps: Array
    grad_norm: Float[Array, ""]
    result: RESULTS

    @property
    def converged(self) -> Bool[Array, ""]:
        """Whether the gradient norm fell below ``gtol`` (``result == RESULTS.successful``)."""
        return self.result == RESULTS.successful


class _FitState(eqx.Module):
    """Loop state of the L-BFGS iteration."""

    theta: Array  # optimised variables (log p for the positive parameters)
    opt_state: Any  # optax's L-BFGS state (history, line search, step count, gradient)


def _to_theta(p: Array, positive: tuple[bool, ...]) -> Array:
    mask = jnp.asarray(positive)
    return jnp.where(mask, jnp.log(jnp.where(mask, p, 1.0)), p)


def _from_theta(theta: Array, positive: tuple[bool, ...]) -> Array:
    mask = jnp.asarray(positive)
    return jnp.where(mask, jnp.exp(theta), theta)


def _covariance(jac, s2):
    """``s2 (J^T J)^-1`` via the column-scaled normal matrix; unidentifiable parameters
    (a zero Jacobian column, or a component on a numerically null direction) get ``inf``."""
    d = jnp.sqrt(jnp.sum(jac**2, axis=0))
    dead = d == 0
    ds = jnp.where(dead, 1.0, d)
    js = jac / ds
    lam, vec = jnp.linalg.eigh(js.T @ js)
    null = lam <= 1e-13 * jnp.max(lam)
    inv_lam = jnp.where(null, 0.0, 1.0 / jnp.where(null, 1.0, lam))
    cov = (vec * inv_lam) @ vec.T * s2 / jnp.outer(ds, ds)
    in_null = jnp.any(null[None, :] & (jnp.abs(vec) > 1e-8), axis=1) | dead
    bad = in_null[:, None] | in_null[None, :]
    return jnp.where(bad, jnp.inf, cov)


# The fits are tiny: XLA's backend optimisations cost ~40 % of the compile time and buy
# nothing at run time (measured), so they are switched off for this function.
@functools.partial(
    jax.jit,
    static_argnames=("residual_fn", "names", "positive", "max_steps", "memory_size"),
    compiler_options={"xla_backend_optimization_level": 0},
)
def _solve(residual_fn, names, positive, p0, data, gtol, n_eff, max_steps, memory_size):
    def unpack(theta):
        p = _from_theta(theta, positive)
        return {k: p[i] for i, k in enumerate(names)}

    r0 = residual_fn({k: p0[i] for i, k in enumerate(names)}, data)
    if r0.ndim != 1:
        raise ValueError(f"residual_fn must return a 1-D vector, got shape {r0.shape}")
    scale = jnp.sqrt(jnp.sum(r0**2) / n_eff)
    scale = jnp.where(jnp.isfinite(scale) & (scale > 0), scale, 1.0)

    def objective(theta):
        r = residual_fn(unpack(theta), data) / scale
        return 0.5 * jnp.sum(r**2) / n_eff

    opt = optax.lbfgs(
        memory_size=memory_size,
        linesearch=optax.scale_by_zoom_linesearch(max_linesearch_steps=40),
    )
    value_and_grad = optax.value_and_grad_from_state(objective)
    theta0 = _to_theta(p0, positive)

    def step(carry: _FitState):
        theta, state = carry.theta, carry.opt_state
        value, grad = value_and_grad(theta, state=state)
        updates, state = opt.update(grad, state, theta, value=value, grad=grad, value_fn=objective)
        return _FitState(theta=optax.apply_updates(theta, updates), opt_state=state)

    def gnorm(state):
        return otu.tree_norm(otu.tree_get(state, "grad"))

    def cond(carry: _FitState):
        k = otu.tree_get(carry.opt_state, "count")
        return (k == 0) | ((k < max_steps) & (gnorm(carry.opt_state) >= gtol))

    final = lax.while_loop(cond, step, _FitState(theta=theta0, opt_state=opt.init(theta0)))
    theta, state = final.theta, final.opt_state
    g = jax.grad(objective)(theta)
    gn = jnp.linalg.norm(g)
    value = objective(theta)
    finite = jnp.isfinite(value) & jnp.all(jnp.isfinite(theta))
    converged = finite & (gn < gtol)

    p = _from_theta(theta, positive)
    r = residual_fn(unpack(theta), data)
    jac = jax.jacfwd(lambda q: residual_fn({k: q[i] for i, k in enumerate(names)}, data))(p)
    rss = jnp.sum(r**2)
    dof = jnp.maximum(n_eff - p.shape[0], 1.0)
    cov = _covariance(jac, rss / dof)
    se = jnp.sqrt(jnp.clip(jnp.diag(cov), 0.0))
    aic = n_eff * jnp.log(rss / n_eff) + 2 * p.shape[0]
    return p, se, r, rss, cov, aic, otu.tree_get(state, "count"), gn, converged


def least_squares(
    residual_fn: Callable[[dict[str, Array], Any], Float[Array, " N"]],
    p0: Mapping[str, float],
    data: Any,
    *,
    positive: bool | tuple[str, ...] = True,
    gtol: float = 1e-11,
    max_steps: int = 2000,
    memory_size: int = 10,
    throw: bool = True,
    n_data: int | None = None,
) -> LeastSquaresResult:
    """Minimise ``0.5 sum(residual_fn(params, data)^2)`` over ``params``.

    **Arguments:**

    - ``residual_fn``: ``(params: dict[str, Array], data) -> Array[N]``, pure and jit-able; a
      module-level function (it is a static argument of the compiled fit).
    - ``p0``: starting values, name -> float, in SI units of the model.
    - ``data``: any pytree of arrays passed to ``residual_fn`` (its values never recompile).
    - ``positive``: True (all), False (none) or the names optimised in log space (> 0).
    - ``gtol``: tolerance on the gradient norm of the scaled objective
      ``0.5 mean((r / rms(r0))^2)`` in the optimised (log) variables.
    - ``max_steps``: L-BFGS iteration cap; ``memory_size``: L-BFGS history.
    - ``throw``: raise ``RuntimeError`` when the fit did not converge (default); otherwise the
      result carries ``converged = False``.
    - ``n_data``: number of genuine residuals when ``residual_fn`` pads its output with zeros
      (to share one compiled fit between data sets of different sizes); default: all.

    **Returns:** :class:`LeastSquaresResult` (``r2`` is NaN here; see :func:`curve_fit`).
    """
    names = tuple(p0)
    if not names:
        raise ValueError("p0 must name at least one parameter")
    if positive is True:
        pos = tuple(True for _ in names)
    elif positive is False:
        pos = tuple(False for _ in names)
    else:
        unknown = set(positive) - set(names)
        if unknown:
            raise ValueError(f"positive names {sorted(unknown)} are not parameters {names}")
        pos = tuple(k in positive for k in names)
    p0_arr = np.asarray([float(p0[k]) for k in names], dtype=float)
    for k, v, is_pos in zip(names, p0_arr, pos, strict=False):
        if not np.isfinite(v) or (is_pos and v <= 0):
            raise ValueError(
                f"starting value {k} = {v:.6g} must be finite{' and > 0' if is_pos else ''}"
            )
    if n_data is None:
        shape = jax.eval_shape(residual_fn, {k: jnp.zeros((), float) for k in names}, data).shape
        n_eff = shape[0] if len(shape) == 1 else 0
    else:
        n_eff = int(n_data)
    if n_eff < len(names):
        raise ValueError(
            f"{n_eff} residuals: need a 1-D vector with at least as many entries as the "
            f"{len(names)} parameters {names}"
        )
    out = _solve(
        residual_fn,
        names,
        pos,
        p0_arr,
        data,
        np.float64(gtol),
        np.float64(n_eff),
        max_steps,
        memory_size,
    )
    p, se, r, rss, cov, aic, steps, gn, conv = jax.device_get(out)
    k = len(names)
    finite = bool(np.isfinite(gn) and np.all(np.isfinite(p)))
    result = first_failure(
        (bool(conv), RESULTS.successful),
        (not finite, RESULTS.nonfinite),
        (True, RESULTS.max_steps_reached),
    )
    if throw and not bool(conv):
        raise RuntimeError(
            f"least-squares fit did not converge: gradient norm {float(gn):.3g} >= gtol {gtol:.3g} "
            f"after {int(steps)} L-BFGS steps (parameters {dict(zip(names, p, strict=False))}; "
            f"{'nonfinite' if not finite else 'max_steps_reached'})"
        )
    return LeastSquaresResult(
        params={kk: p[i] for i, kk in enumerate(names)},
        stderr={kk: se[i] for i, kk in enumerate(names)},
        covariance=cov,
        names=names,
        residuals=r,
        rss=rss,
        n_data=n_eff,
        n_params=k,
        r2=np.float64(np.nan),
        aic=aic,
        steps=steps,
        grad_norm=gn,
        result=result,
    )


class _Bound(eqx.Module):
    """Binds a model function into a residual's data pytree as a static field."""

    fn: Callable = eqx.field(static=True)

    def __call__(self, params, x):
        return self.fn(params, x)


def _curve_residual(params, data):
    """Linear ``f - y`` or log ``log f - log y`` residual (switch is data), zero on padding."""
    model, x, y, mask, use_log = data
    f = model(params, x)
    ok = f > 0
    log_r = jnp.where(ok, jnp.log(jnp.where(ok, f, 1.0)), -745.0) - jnp.log(
        jnp.where(y > 0, y, 1.0)
    )
    return jnp.where(mask, jnp.where(use_log, log_r, f - y), 0.0)


def _bucket(n: int) -> int:
    """Padded length: the next power of two, at least 16 (few compiled sizes)."""
    return max(16, 1 << (n - 1).bit_length())


def curve_fit(
    model_fn: Callable[[dict[str, Array], Array], Array],
    x: Float[ArrayLike, " N"],
    y: Float[ArrayLike, " N"],
    p0: Mapping[str, float],
    *,
    residual: str = "linear",
    positive: bool | tuple[str, ...] = True,
    gtol: float = 1e-11,
    max_steps: int = 2000,
    throw: bool = True,
) -> LeastSquaresResult:
    """Fit ``y ~ model_fn(params, x)`` by least squares (optax L-BFGS, see module doc).

    **Arguments:** ``model_fn``: ``(params, x) -> prediction`` (module-level, pure);
    ``x``, ``y``: data arrays of equal length N (units of the model); ``p0``: starting values;
    ``residual``: ``"linear"`` (``f - y``) or ``"log"`` (``log f - log y``, needs ``y > 0``);
    other arguments as :func:`least_squares`.

    **Returns:** :class:`LeastSquaresResult` with ``r2 = 1 - sum((y - f)^2) / sum((y - mean y)^2)``
    on the data scale and ``aic`` from the residual used.
    """
    if residual not in ("linear", "log"):
        raise ValueError(f"residual = {residual!r}: choose 'linear' or 'log'")
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"x and y must be 1-D of equal length, got shapes {x.shape}, {y.shape}")
    if residual == "log" and not np.all(y > 0):
        raise ValueError("log residuals need every y > 0")
    n = x.shape[0]
    pad = _bucket(n) - n
    mask = np.arange(n + pad) < n
    xp = np.concatenate([x, np.full(pad, x[0])])
    yp = np.concatenate([y, np.full(pad, y[0])])
    bound = _Bound(model_fn)
    res = least_squares(
        _curve_residual,
        p0,
        (bound, xp, yp, mask, np.asarray(residual == "log")),
        positive=positive,
        gtol=gtol,
        max_steps=max_steps,
        throw=throw,
        n_data=n,
    )
    r = res.residuals[:n]
    if residual == "linear":
        sse = float(np.sum(r**2))
    else:  # data-scale R² needs the model values: f = y exp(r_log)
        sse = float(np.sum((y * np.expm1(r)) ** 2))
    r2 = 1.0 - sse / float(np.sum((y - np.mean(y)) ** 2))
    return dataclasses.replace(res, residuals=r, r2=np.float64(r2))

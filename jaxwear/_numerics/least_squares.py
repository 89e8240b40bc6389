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
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optax.tree_utils as otu
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float

from .levenberg_marquardt import gradient_floor, levenberg_marquardt, residual_and_jacobian
from .results import RESULTS, first_failure

__all__ = [
    "AbstractLeastSquaresSolver",
    "LBFGS",
    "LevenbergMarquardt",
    "LeastSquaresResult",
    "least_squares",
    "curve_fit",
]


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


class AbstractLeastSquaresSolver(eqx.Module):
    """A least-squares strategy (passed as ``solver=`` to :func:`least_squares` and
    :func:`curve_fit`); its fields are static (changing them recompiles, data values do not)."""


class LevenbergMarquardt(AbstractLeastSquaresSolver):
    """Damped Gauss–Newton (:mod:`jaxwear._numerics.levenberg_marquardt`): a ``P x P`` solve per
    step with a forward-mode Jacobian; a few steps on small problems (the default of
    :func:`curve_fit`).

    **Arguments:** ``tau``: initial damping relative to ``max diag(J^T J)`` (default 1e-6: the
    closed-form starts of the flow-curve fits are close enough for nearly undamped Gauss–Newton
    steps; measured over 60 fits of the real and reconstructed curves, 10 steps on average
    against 17 with 1e-3, none failing; the damping still grows on every rejected step).
    """

    tau: float = eqx.field(static=True, default=1e-6)
    label: ClassVar[str] = "Levenberg-Marquardt"

    def __check_init__(self):
        if not (0.0 < float(self.tau) < float("inf")):
            raise ValueError(f"LevenbergMarquardt tau = {self.tau!r}: must be finite and > 0")


class LBFGS(AbstractLeastSquaresSolver):
    """optax L-BFGS with a zoom line search on the scaled objective (gradients by reverse mode:
    one pass whatever the number of parameters; the default of :func:`least_squares`).

    **Arguments:** ``memory_size``: L-BFGS history (default 10); ``max_linesearch_steps``:
    zoom line-search cap per step (default 40).
    """

    memory_size: int = eqx.field(static=True, default=10)
    max_linesearch_steps: int = eqx.field(static=True, default=40)
    label: ClassVar[str] = "L-BFGS"

    def __check_init__(self):
        for name in ("memory_size", "max_linesearch_steps"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"LBFGS {name} = {v!r}: must be an integer >= 1")


def _lbfgs(objective, theta0, gtol, max_steps, solver: LBFGS):
    opt = optax.lbfgs(
        memory_size=solver.memory_size,
        linesearch=optax.scale_by_zoom_linesearch(max_linesearch_steps=solver.max_linesearch_steps),
    )
    value_and_grad = optax.value_and_grad_from_state(objective)

    def step(carry: _FitState):
        theta, state = carry.theta, carry.opt_state
        value, grad = value_and_grad(theta, state=state)
        updates, state = opt.update(grad, state, theta, value=value, grad=grad, value_fn=objective)
        return _FitState(theta=optax.apply_updates(theta, updates), opt_state=state)

    def cond(carry: _FitState):
        k = otu.tree_get(carry.opt_state, "count")
        gn = otu.tree_norm(otu.tree_get(carry.opt_state, "grad"))
        return (k == 0) | ((k < max_steps) & (gn >= gtol))

    final = lax.while_loop(cond, step, _FitState(theta=theta0, opt_state=opt.init(theta0)))
    return final.theta, otu.tree_get(final.opt_state, "count")


class _FitOutcome(eqx.Module):
    """What the traced fit returns, in natural parameters (in the order of the names), before
    the host builds a :class:`LeastSquaresResult` from it: ``params``, ``stderr`` (P,),
    ``residuals`` (N), ``rss``, ``covariance`` (P, P), ``aic``, ``steps``, ``grad_norm``,
    ``converged`` (bool), ``result`` (:class:`~jaxwear._numerics.results.RESULTS`) and ``r2``
    (NaN unless filled in by a curve fit)."""

    params: Float[Array, " P"]
    stderr: Float[Array, " P"]
    residuals: Float[Array, " N"]
    rss: Float[Array, ""]
    covariance: Float[Array, "P P"]
    aic: Float[Array, ""]
    steps: Array
    grad_norm: Float[Array, ""]
    converged: Bool[Array, ""]
    result: RESULTS
    r2: Float[Array, ""]


def _fit_core(residual_fn, names, positive, solver, p0, data, gtol, n_eff, max_steps):
    """The fit and its statistics as one traced function (jit- and vmap-able).

    **Returns:** :class:`_FitOutcome` (``r2`` NaN: it needs the data scale, see
    :func:`_curve_core`).
    """
    solver = _as_solver(solver)

    def unpack(theta):
        p = _from_theta(theta, positive)
        return {k: p[i] for i, k in enumerate(names)}

    p0 = jnp.asarray(p0, dtype=float)
    r0 = residual_fn({k: p0[i] for i, k in enumerate(names)}, data)
    if r0.ndim != 1:
        raise ValueError(f"residual_fn must return a 1-D vector, got shape {r0.shape}")
    scale = jnp.sqrt(jnp.sum(r0**2) / n_eff)
    scale = jnp.where(jnp.isfinite(scale) & (scale > 0), scale, 1.0)

    def scaled(theta):
        return residual_fn(unpack(theta), data) / scale

    def objective(theta):
        return 0.5 * jnp.sum(scaled(theta) ** 2) / n_eff

    theta0 = _to_theta(p0, positive)
    if isinstance(solver, LBFGS):
        theta, steps = _lbfgs(objective, theta0, gtol, max_steps, solver)
        r_s, j_s = residual_and_jacobian(scaled)(theta)
        stalled = jnp.asarray(False)
    elif isinstance(solver, LevenbergMarquardt):
        theta, r_s, j_s, steps, stalled = levenberg_marquardt(
            scaled, theta0, n_eff=n_eff, gtol=gtol, max_steps=max_steps, tau=solver.tau
        )
    else:
        raise ValueError(
            f"solver = {solver!r}: choose jaxwear.LevenbergMarquardt() or jaxwear.LBFGS()"
        )
    # gradient of the scaled objective in theta, J^T r / n (what both solvers drive to gtol)
    gn = jnp.linalg.norm(j_s.T @ r_s) / n_eff
    finite = jnp.all(jnp.isfinite(r_s)) & jnp.all(jnp.isfinite(theta))
    converged = finite & (gn < jnp.maximum(gtol, gradient_floor(theta, j_s, n_eff)))

    # natural parameters: r = scale r_s, dr/dp = scale dr_s/dtheta / (dp/dtheta), dp/dtheta = p
    # for a log-optimised parameter
    p = _from_theta(theta, positive)
    mask = jnp.asarray(positive)
    dp = jnp.where(mask, p, 1.0)
    dp = jnp.where(dp != 0, dp, 1.0)
    r = r_s * scale
    jac = j_s * (scale / dp)
    rss = jnp.sum(r**2)
    dof = jnp.maximum(n_eff - p.shape[0], 1.0)
    cov = _covariance(jac, rss / dof)
    se = jnp.sqrt(jnp.clip(jnp.diag(cov), 0.0))
    aic = n_eff * jnp.log(rss / n_eff) + 2 * p.shape[0]
    result = first_failure(
        (converged, RESULTS.successful),
        (~finite, RESULTS.nonfinite),
        (stalled, RESULTS.stalled),
        (True, RESULTS.max_steps_reached),
    )
    return _FitOutcome(
        params=p,
        stderr=se,
        residuals=r,
        rss=rss,
        covariance=cov,
        aic=aic,
        steps=steps,
        grad_norm=gn,
        converged=converged,
        result=result,
        r2=jnp.asarray(jnp.nan),
    )


# For the L-BFGS fits of least_squares XLA's backend optimisations cost ~40 % of the compile
# time and buy nothing at run time (measured), so they are switched off here. The
# Levenberg–Marquardt curve fits below keep them: there they halve the run time (measured,
# 197 -> 107 us for a warm HB fit), for ~0.5 s more compile time.
_solve = functools.partial(
    jax.jit,
    static_argnames=("residual_fn", "names", "positive", "solver", "max_steps"),
    compiler_options={"xla_backend_optimization_level": 0},
)(_fit_core)


def _solver_key(solver: AbstractLeastSquaresSolver) -> tuple:
    """A plain-tuple static key for ``solver``: ``jit`` hashes and compares its static arguments
    on every call, which costs ~10 us for an equinox module and ~0.3 us for a tuple."""
    fields = tuple((f.name, getattr(solver, f.name)) for f in dataclasses.fields(solver))
    return (type(solver), fields)


def _as_solver(solver) -> AbstractLeastSquaresSolver:
    """The solver behind a :func:`_solver_key` (or the solver itself)."""
    if isinstance(solver, tuple):
        cls, fields = solver
        return cls(**dict(fields))
    return solver


def _check_solver(solver):
    if not isinstance(solver, AbstractLeastSquaresSolver):
        raise ValueError(
            f"solver = {solver!r}: choose jaxwear.LevenbergMarquardt() or jaxwear.LBFGS()"
        )


def _positive_mask(positive, names):
    if positive is True:
        return tuple(True for _ in names)
    if positive is False:
        return tuple(False for _ in names)
    unknown = set(positive) - set(names)
    if unknown:
        raise ValueError(f"positive names {sorted(unknown)} are not parameters {names}")
    return tuple(k in positive for k in names)


def _start(p0, names, pos):
    p0_arr = np.asarray([float(p0[k]) for k in names], dtype=float)
    for k, v, is_pos in zip(names, p0_arr, pos, strict=False):
        if not np.isfinite(v) or (is_pos and v <= 0):
            raise ValueError(
                f"starting value {k} = {v:.6g} must be finite{' and > 0' if is_pos else ''}"
            )
    return p0_arr


def _raise_not_converged(names, p, gn, gtol, steps, result, solver):
    why = (
        (RESULTS.nonfinite, "nonfinite"),
        (RESULTS.stalled, "stalled: the step no longer changes the parameters"),
    )
    reason = "max_steps_reached"
    for item, text in why:
        if bool(result == item):
            reason = text
    raise RuntimeError(
        f"least-squares fit did not converge: gradient norm {float(gn):.3g} >= gtol {gtol:.3g} "
        f"after {int(steps)} {solver.label} steps "
        f"(parameters {dict(zip(names, p, strict=False))}; {reason})"
    )


def least_squares(
    residual_fn: Callable[[dict[str, Array], Any], Float[Array, " N"]],
    p0: Mapping[str, float],
    data: Any,
    *,
    positive: bool | tuple[str, ...] = True,
    gtol: float = 1e-11,
    max_steps: int = 2000,
    solver: AbstractLeastSquaresSolver = LBFGS(),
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
      ``0.5 mean((r / rms(r0))^2)`` in the optimised (log) variables, dimensionless.
    - ``max_steps``: iteration cap (L-BFGS steps or Levenberg–Marquardt steps).
    - ``solver``: :class:`LBFGS` (default: optax L-BFGS, reverse-mode gradients, suits long
      residual computations such as a contact-law history) or :class:`LevenbergMarquardt`
      (a few damped Gauss–Newton steps; faster for a handful of parameters).
    - ``throw``: raise ``RuntimeError`` when the fit did not converge (default); otherwise the
      result carries ``converged = False``.
    - ``n_data``: number of genuine residuals when ``residual_fn`` pads its output with zeros
      (to share one compiled fit between data sets of different sizes); default: all.

    **Returns:** :class:`LeastSquaresResult` (``r2`` is NaN here; see :func:`curve_fit`).
    """
    names = tuple(p0)
    if not names:
        raise ValueError("p0 must name at least one parameter")
    _check_solver(solver)
    pos = _positive_mask(positive, names)
    p0_arr = _start(p0, names, pos)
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
        _solver_key(solver),
        p0_arr,
        data,
        np.float64(gtol),
        np.float64(n_eff),
        max_steps,
    )
    result = out.result
    p, se, r, rss, cov, aic, steps, gn, conv = jax.device_get(
        (
            out.params,
            out.stderr,
            out.residuals,
            out.rss,
            out.covariance,
            out.aic,
            out.steps,
            out.grad_norm,
            out.converged,
        )
    )
    if throw and not conv:
        _raise_not_converged(names, p, gn, gtol, steps, result, solver)
    return LeastSquaresResult(
        params={kk: p[i] for i, kk in enumerate(names)},
        stderr={kk: se[i] for i, kk in enumerate(names)},
        covariance=cov,
        names=names,
        residuals=r,
        rss=rss,
        n_data=n_eff,
        n_params=len(names),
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


def _pad(x: np.ndarray, y: np.ndarray):
    """Data padded to :func:`_bucket` length (first point repeated) and the genuine-point mask."""
    n = x.shape[-1]
    pad = _bucket(n) - n
    mask = np.arange(n + pad) < n
    xp = np.concatenate([x, np.repeat(x[..., :1], pad, axis=-1)], axis=-1)
    yp = np.concatenate([y, np.repeat(y[..., :1], pad, axis=-1)], axis=-1)
    return xp, yp, mask


def _r2(r, y, mask, use_log, n):
    """``1 - SSE / SS_tot`` on the data scale, over the genuine points (traced)."""
    err = jnp.where(use_log, y * jnp.expm1(r), r)
    sse = jnp.sum(jnp.where(mask, err**2, 0.0))
    mean = jnp.sum(jnp.where(mask, y, 0.0)) / n
    return 1.0 - sse / jnp.sum(jnp.where(mask, (y - mean) ** 2, 0.0))


def _curve_core(model_fn, names, positive, solver, x, y, mask, use_log, p0, gtol, n, max_steps):
    """:func:`_fit_core` for ``y ~ model_fn(params, x)`` with its R² (traced; vmap-able):
    a :class:`_FitOutcome`."""
    out = _fit_core(
        _curve_residual,
        names,
        positive,
        solver,
        p0,
        (_Bound(model_fn), x, y, mask, use_log),
        gtol,
        n,
        max_steps,
    )
    return dataclasses.replace(out, r2=_r2(out.residuals, y, mask, use_log, n))


def _pack(out: _FitOutcome):
    """:func:`_curve_core`'s numbers in one float vector (one device-to-host transfer) and its
    result code: ``[p, se, rss, aic, steps, grad_norm, converged, r2, cov, residuals]``."""
    scalars = jnp.stack(
        [out.rss, out.aic, out.steps.astype(float), out.grad_norm, out.converged.astype(float),
         out.r2]
    )
    return (
        jnp.concatenate([out.params, out.stderr, scalars, out.covariance.ravel(), out.residuals]),
        out.result,
    )


@functools.lru_cache(maxsize=256)
def _result_layout(names: tuple[str, ...], n: int):
    """Tree structure of a :class:`LeastSquaresResult` for ``names`` and ``n`` residuals, and
    where each of its leaves sits in :func:`_pack`'s vector (``-1``: the result code). Built once
    per layout, so a warm fit assembles its result by ``tree_unflatten`` (no ``__init__``)."""
    k = len(names)
    tag = iter(range(10**6))
    o = 2 * k  # offset of the scalars in the packed vector
    where = {}

    def leaf(pos):
        t = float(next(tag))
        where[t] = pos
        return np.float64(t)

    template = LeastSquaresResult(
        params={kk: leaf(i) for i, kk in enumerate(names)},
        stderr={kk: leaf(k + i) for i, kk in enumerate(names)},
        covariance=leaf(slice(o + 6, o + 6 + k * k)),
        names=names,
        residuals=leaf(slice(o + 6 + k * k, o + 6 + k * k + n)),
        rss=leaf(o),
        n_data=n,
        n_params=k,
        r2=leaf(o + 5),
        aic=leaf(o + 1),
        steps=leaf(o + 2),
        grad_norm=leaf(o + 3),
        result=RESULTS.successful,
    )
    leaves, treedef = jax.tree_util.tree_flatten(template)
    order = [where.get(float(x), -1) if isinstance(x, np.float64) else -1 for x in leaves]
    return treedef, order


def _unpack(names, n, flat, result, gtol, throw, solver) -> LeastSquaresResult:
    """Host side of a fit: the numbers from :func:`_pack`, the throw, the result module."""
    k = len(names)
    v = np.asarray(flat)
    o = 2 * k
    cov = slice(o + 6, o + 6 + k * k)
    if throw and not v[o + 4]:
        _raise_not_converged(names, v[:k], v[o + 3], gtol, v[o + 2], result, solver)
    treedef, order = _result_layout(names, n)
    (code,) = jax.tree_util.tree_leaves(result)
    leaves = [code if pos == -1 else v[pos] for pos in order]
    leaves = [
        np.int64(x) if pos == o + 2 else x.reshape(k, k) if pos == cov else x
        for x, pos in zip(leaves, order, strict=True)
    ]
    return jax.tree_util.tree_unflatten(treedef, leaves)


@functools.partial(
    jax.jit,
    static_argnames=("model_fn", "names", "positive", "solver", "max_steps"),
)
def _curve_solve(model_fn, names, positive, solver, x, y, mask, use_log, p0, gtol, n, max_steps):
    """Compiled :func:`_curve_core`, packed by :func:`_pack`."""
    return _pack(
        _curve_core(model_fn, names, positive, solver, x, y, mask, use_log, p0, gtol, n, max_steps)
    )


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
    solver: AbstractLeastSquaresSolver = LevenbergMarquardt(),
    throw: bool = True,
) -> LeastSquaresResult:
    """Fit ``y ~ model_fn(params, x)`` by least squares (see module doc).

    **Arguments:** ``model_fn``: ``(params, x) -> prediction`` (module-level, pure);
    ``x``, ``y``: data arrays of equal length N (units of the model); ``p0``: starting values;
    ``residual``: ``"linear"`` (``f - y``) or ``"log"`` (``log f - log y``, needs ``y > 0``);
    ``solver``: :class:`LevenbergMarquardt` (default) or :class:`LBFGS` (optax); other
    arguments as :func:`least_squares`. The fit, its statistics and R² are one compiled call.

    **Returns:** :class:`LeastSquaresResult` with ``r2 = 1 - sum((y - f)^2) / sum((y - mean y)^2)``
    on the data scale and ``aic`` from the residual used.
    """
    if residual not in ("linear", "log"):
        raise ValueError(f"residual = {residual!r}: choose 'linear' or 'log'")
    _check_solver(solver)
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"x and y must be 1-D of equal length, got shapes {x.shape}, {y.shape}")
    if residual == "log" and not np.all(y > 0):
        raise ValueError("log residuals need every y > 0")
    names = tuple(p0)
    if not names:
        raise ValueError("p0 must name at least one parameter")
    pos = _positive_mask(positive, names)
    p0_arr = _start(p0, names, pos)
    n = x.shape[0]
    if n < len(names):
        raise ValueError(
            f"{n} residuals: need a 1-D vector with at least as many entries as the "
            f"{len(names)} parameters {names}"
        )
    xp, yp, mask = _pad(x, y)
    flat, result = _curve_solve(
        model_fn,
        names,
        pos,
        _solver_key(solver),
        xp,
        yp,
        mask,
        np.asarray(residual == "log"),
        p0_arr,
        np.float64(gtol),
        np.float64(n),
        max_steps,
    )
    return _unpack(names, n, flat, result, gtol, throw, solver)

"""Generic nonlinear least squares: positive parameters in log space, two solver strategies,
statistics.

:func:`least_squares` minimises ``0.5 * sum(r(p)^2)`` for any residual function
``r(params: dict, data) -> Array[N]`` (used by the rheology, scratch and cohesive-zone
calibrations); :func:`~jaxwear._numerics.curve_fit.curve_fit` builds on it for a model
``y = f(params, x)``.

Solvers (``solver=``): :class:`LevenbergMarquardt` (damped Gauss–Newton,
:mod:`jaxwear._numerics.levenberg_marquardt`) or :class:`LBFGS` (``optax.lbfgs`` with a zoom
line search in a ``lax.while_loop``); both stop once the gradient norm of the scaled objective
falls below ``gtol``. Parameters named in ``positive`` are optimised as ``log p``. The whole fit
is one ``jit``-compiled function per (residual function, parameter names, options, data shape):
new data values or starting points do not recompile.

Statistics at the optimum, in natural parameters: ``J = dr/dp``, ``s^2 = RSS / (N - P)``,
covariance ``s^2 (J^T J)^-1`` and standard errors its square-rooted diagonal (the same
definition as ``scipy.optimize.curve_fit`` with ``absolute_sigma=False``); AIC is the
least-squares form ``N ln(RSS / N) + 2 P`` (Gaussian errors of unknown variance, additive
constants dropped), RSS being that of the residual used for the fit, so AICs compare models
fitted to the same data with the same residual.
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
from jaxtyping import Array, Bool, Float

from .levenberg_marquardt import gradient_floor, levenberg_marquardt, residual_and_jacobian
from .results import RESULTS, first_failure

__all__ = [
    "AbstractLeastSquaresSolver",
    "LBFGS",
    "LevenbergMarquardt",
    "LeastSquaresResult",
    "least_squares",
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


class FitReport:
    """What every calibration's report reads from its :class:`LeastSquaresResult`: a mixin for
    the frozen dataclasses (flow-curve and scratch fits) that hold it as ``lsq``."""

    lsq: LeastSquaresResult

    @property
    def result(self) -> RESULTS:
        """The fit's :class:`~jaxwear.RESULTS` code (that of `lsq`)."""
        return self.lsq.result

    @property
    def converged(self) -> bool:
        """Whether the fit converged (``result == RESULTS.successful``)."""
        return bool(self.lsq.result == RESULTS.successful)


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

    **Arguments:** ``tau``: initial damping relative to ``max diag(J^T J)``, dimensionless,
    finite and > 0 (default 1e-6, nearly undamped Gauss–Newton steps from the closed-form
    starts of the flow-curve fits; the damping grows on every rejected step; the choice is
    measured in docs/rheology.md).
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
# Levenberg–Marquardt curve fits of _numerics/curve_fit.py keep them: there they halve the run
# time (measured, 197 -> 107 us for a warm HB fit), for ~0.5 s more compile time.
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

    **Returns:** :class:`LeastSquaresResult` (``r2`` is NaN here; see
    :func:`~jaxwear._numerics.curve_fit.curve_fit`).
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

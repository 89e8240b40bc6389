"""Calibration of the slurry flow curve: fit HB, power-law, Bingham or HBP laws to (g, tau) data.

Each model is fitted by :mod:`jaxwear._numerics.least_squares` (Levenberg–Marquardt by default,
optax L-BFGS on request; every parameter kept positive by optimising its logarithm), with linear
residuals ``tau_model - tau`` (the default, as for the R² that Tab. B-2 reports) or log residuals
``log tau_model - log tau`` (relative errors, better for data spanning decades of stress).
Starting values come from closed-form linear regressions, so no user guess is needed. The start,
the fit, the statistics and the fitted rheology are one compiled call; :func:`fit_flow_curves`
runs it under ``jax.vmap`` for a batch.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._numerics.curve_fit import _curve_core, _pack, _pad, _unpack, check_positive_data
from .._numerics.least_squares import (
    AbstractLeastSquaresSolver,
    FitReport,
    LeastSquaresResult,
    LevenbergMarquardt,
    _check_solver,
    _solver_key,
    _start,
)
from .._numerics.results import RESULTS
from .._rheology import AbstractRheology, Bingham, HerschelBulkley, Papanastasiou, PowerLaw

__all__ = [
    "FLOW_CURVE_MODELS",
    "FlowCurveFit",
    "FlowCurveFits",
    "fit_flow_curve",
    "fit_flow_curves",
    "compare_flow_curve_models",
]


# g^n as exp(n log g): inside the compiled fit log g is loop-invariant and computed once, where
# a pow would take a log at every step (12 % of a batch fit's time, measured); g > 0 here.
def _pow(g, n):
    return jnp.exp(n * jnp.log(g))


def _hb(p, g):
    return p["tau_y"] + p["C"] * _pow(g, p["n"])


def _power(p, g):
    return p["C"] * _pow(g, p["n"])


def _bingham(p, g):
    return p["tau_y"] + p["eta0"] * g


def _hbp(p, g):
    return p["C"] * _pow(g, p["n"]) - p["tau_y"] * jnp.expm1(-p["m"] * g)


#: model key -> (flow-curve function, parameter names, rheology class, units of the parameters)
FLOW_CURVE_MODELS = {
    "hb": (_hb, ("tau_y", "C", "n"), HerschelBulkley, ("Pa", "Pa s^n", "-")),
    "power": (_power, ("C", "n"), PowerLaw, ("Pa s^n", "-")),
    "bingham": (_bingham, ("tau_y", "eta0"), Bingham, ("Pa", "Pa s")),
    "hbp": (_hbp, ("tau_y", "C", "n", "m"), Papanastasiou, ("Pa", "Pa s^n", "-", "s")),
}


@dataclasses.dataclass(frozen=True)
class FlowCurveFit(FitReport):
    """A fitted flow curve.

    ``model`` (key of :data:`FLOW_CURVE_MODELS`), ``rheology`` (the fitted
    :class:`~jaxwear.AbstractRheology`), ``params`` / ``stderr`` (name -> float, SI),
    ``r2`` (data scale), ``aic``, ``rss`` (of the residual used), ``residual``
    (``"linear"``/``"log"``), ``n_data``, and the raw :class:`LeastSquaresResult` ``lsq``.
    """

    model: str
    rheology: AbstractRheology
    params: dict[str, float]
    stderr: dict[str, float]
    r2: float
    aic: float
    rss: float
    residual: str
    n_data: int
    lsq: LeastSquaresResult

    def predict(self, shear_rate) -> np.ndarray:
        """Shear stress (Pa) of the fitted law at ``shear_rate`` (1/s)."""
        return np.asarray(self.rheology.stress(jnp.asarray(shear_rate, dtype=float)))


def _linfit(x, y):
    A = np.stack([np.ones_like(x), x], axis=1)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return coef, float(np.sum((A @ coef - y) ** 2))


def _power_guess(g, t):
    (a, b), _ = _linfit(np.log(g), np.log(t))
    return {"C": float(np.exp(a)), "n": float(np.clip(b, 0.05, 3.0))}


def _hb_guess(g, t):
    best = None
    for frac in (0.0, 0.3, 0.6, 0.8, 0.9, 0.95):
        ty = frac * t.min()
        (a, b), rss = _linfit(np.log(g), np.log(t - ty))
        pred = ty + np.exp(a) * g ** np.clip(b, 0.05, 3.0)
        err = float(np.sum((pred - t) ** 2))
        if best is None or err < best[0]:
            best = (err, ty, a, b)
    _, ty, a, b = best
    return {
        "tau_y": max(ty, 1e-3 * t.min()),
        "C": float(np.exp(a)),
        "n": float(np.clip(b, 0.05, 3.0)),
    }


def _bingham_guess(g, t):
    (a, b), _ = _linfit(g, t)
    return {"tau_y": float(max(a, 1e-3 * t.min())), "eta0": float(max(b, 1e-6 * t.max() / g.max()))}


def _hbp_guess(g, t):
    p = _hb_guess(g, t)
    return {**p, "m": 10.0 / float(g.min())}


_GUESS = {"hb": _hb_guess, "power": _power_guess, "bingham": _bingham_guess, "hbp": _hbp_guess}


# --- the same starting values as traced functions (inside the compiled fit; vmap-able) ------
# Closed-form two-parameter regressions over the genuine points (``mask``); they reproduce the
# numpy versions above to rounding (tested), so the compiled fit starts where scipy is started.


def _jlinfit(x, y, w):
    """Least-squares line ``y ~ a + b x`` over the points with weight ``w`` (0 or 1):
    ``(a, b, rss)``."""
    n = jnp.sum(w)
    xm = jnp.sum(w * x) / n
    ym = jnp.sum(w * y) / n
    b = jnp.sum(w * (x - xm) * (y - ym)) / jnp.sum(w * (x - xm) ** 2)
    a = ym - b * xm
    return a, b


def _jmin(t, w):
    return jnp.min(jnp.where(w > 0, t, jnp.inf))


def _jpower_guess(g, t, w):
    a, b = _jlinfit(jnp.log(g), jnp.log(t), w)
    return jnp.stack([jnp.exp(a), jnp.clip(b, 0.05, 3.0)])


def _jhb_guess(g, t, w):
    tmin = _jmin(t, w)
    lg = jnp.log(g)
    fracs = jnp.asarray([0.0, 0.3, 0.6, 0.8, 0.9, 0.95])

    def one(frac):
        ty = frac * tmin
        a, b = _jlinfit(lg, jnp.log(jnp.where(w > 0, t - ty, 1.0)), w)
        pred = ty + jnp.exp(a) * g ** jnp.clip(b, 0.05, 3.0)
        return jnp.sum(w * (pred - t) ** 2), ty, a, b

    err, ty, a, b = jax.vmap(one)(fracs)
    k = jnp.argmin(err)  # first of equal minima, as the numpy loop's strict "<"
    return jnp.stack([jnp.maximum(ty[k], 1e-3 * tmin), jnp.exp(a[k]), jnp.clip(b[k], 0.05, 3.0)])


def _jbingham_guess(g, t, w):
    a, b = _jlinfit(g, t, w)
    tmin = _jmin(t, w)
    gmax = jnp.max(jnp.where(w > 0, g, -jnp.inf))
    tmax = jnp.max(jnp.where(w > 0, t, -jnp.inf))
    return jnp.stack([jnp.maximum(a, 1e-3 * tmin), jnp.maximum(b, 1e-6 * tmax / gmax)])


def _jhbp_guess(g, t, w):
    gmin = _jmin(g, w)
    return jnp.concatenate([_jhb_guess(g, t, w), jnp.stack([10.0 / gmin])])


_JGUESS = {"hb": _jhb_guess, "power": _jpower_guess, "bingham": _jbingham_guess, "hbp": _jhbp_guess}


def _flow_core(model, solver, g, t, mask, use_log, p0, use_p0, gtol, n, max_steps):
    """Start, fit, statistics and the fitted rheology of one (padded) flow curve (traced)."""
    fn, names, cls, _ = FLOW_CURVE_MODELS[model]
    start = jnp.where(use_p0, p0, _JGUESS[model](g, t, mask.astype(float)))
    out = _curve_core(
        fn, names, (True,) * len(names), solver, g, t, mask, use_log, start, gtol, n, max_steps
    )
    p = out.params
    return out, cls(**{k: p[i] for i, k in enumerate(names)}), start


@functools.partial(
    jax.jit,
    static_argnames=("model", "solver", "max_steps"),
)
def _flow_solve(model, solver, g, t, mask, use_log, p0, use_p0, gtol, n, max_steps):
    """One compiled call: start, fit, statistics, rheology (see :func:`fit_flow_curve`)."""
    out, rheology, _ = _flow_core(
        model, solver, g, t, mask, use_log, p0, use_p0, gtol, n, max_steps
    )
    flat, result = _pack(out)
    return flat, result, rheology


def _check_data(g, t, n_params):
    g, t = check_positive_data(g, t, "shear_rate", "1/s", "shear_stress", "Pa")
    if g.size < n_params:
        raise ValueError(f"{g.size} data points are fewer than the {n_params} parameters")
    return g, t


def _model_key(model) -> str:
    if isinstance(model, type):
        by_class = {v[2]: k for k, v in FLOW_CURVE_MODELS.items()}
        if model not in by_class:
            raise ValueError(
                f"model = {model.__name__}: choose one of "
                f"{[v[2].__name__ for v in FLOW_CURVE_MODELS.values()]} or their keys "
                f"{sorted(FLOW_CURVE_MODELS)}"
            )
        return by_class[model]
    if model not in FLOW_CURVE_MODELS:
        raise ValueError(f"model = {model!r}: choose one of {sorted(FLOW_CURVE_MODELS)}")
    return model


def _check_options(residual, solver):
    if residual not in ("linear", "log"):
        raise ValueError(f"residual = {residual!r}: choose 'linear' or 'log'")
    _check_solver(solver)


def fit_flow_curve(
    shear_rate: Float[ArrayLike, " N"],
    shear_stress: Float[ArrayLike, " N"],
    model: str | type[AbstractRheology] = "hb",
    *,
    residual: str = "linear",
    p0: dict[str, float] | None = None,
    gtol: float = 1e-11,
    max_steps: int = 2000,
    solver: AbstractLeastSquaresSolver = LevenbergMarquardt(),
) -> FlowCurveFit:
    """Fit one flow-curve model to rheometer data.

    **Arguments:**

    - ``shear_rate``: shear rates, 1/s, shape (N,), > 0.
    - ``shear_stress``: shear stresses, Pa, shape (N,), > 0.
    - ``model``: the rheology class, :class:`~jaxwear.HerschelBulkley` (tau_y, C, n),
      :class:`~jaxwear.PowerLaw` (C, n), :class:`~jaxwear.Bingham` (tau_y, eta0) or
      :class:`~jaxwear.Papanastasiou` (tau_y, C, n, m); or its key ``"hb"``, ``"power"``,
      ``"bingham"``, ``"hbp"``.
    - ``residual``: ``"linear"`` (Pa) or ``"log"`` (relative).
    - ``p0``: optional starting values (SI); default from closed-form regressions.
    - ``gtol``: gradient-norm tolerance of the scaled objective, dimensionless (see
      :mod:`jaxwear._numerics.least_squares`).
    - ``max_steps``: iteration cap; not converged within it raises ``RuntimeError``.
    - ``solver``: :class:`~jaxwear.LevenbergMarquardt` (default) or :class:`~jaxwear.LBFGS`
      (optax), see ``docs/rheology.md``.

    The start, the fit, its statistics and the fitted rheology are one compiled call (compiled
    once per model, solver and padded length; new data values do not recompile).

    **Returns:** :class:`FlowCurveFit`. Raises ``ValueError`` on bad data and
    ``RuntimeError`` if the optimiser does not converge.
    """
    model = _model_key(model)
    _check_options(residual, solver)
    _, names, *_ = FLOW_CURVE_MODELS[model]
    g, t = _check_data(shear_rate, shear_stress, len(names))
    if p0 is None:
        start, use_p0 = np.ones(len(names)), False
    else:
        start, use_p0 = _start(p0, names, (True,) * len(names)), True
    gp, tp, mask = _pad(g, t)
    n = int(g.size)
    flat, result, rheology = _flow_solve(
        model,
        _solver_key(solver),
        gp,
        tp,
        mask,
        np.asarray(residual == "log"),
        start,
        np.asarray(use_p0),
        np.float64(gtol),
        np.float64(n),
        max_steps,
    )
    res = _unpack(names, n, flat, result, gtol, True, solver)
    return FlowCurveFit(
        model=model,
        rheology=rheology,
        params={k: float(res.params[k]) for k in names},
        stderr={k: float(res.stderr[k]) for k in names},
        r2=float(res.r2),
        aic=float(res.aic),
        rss=float(res.rss),
        residual=residual,
        n_data=n,
        lsq=res,
    )


class FlowCurveFits(eqx.Module):
    """Flow curves fitted together (:func:`fit_flow_curves`): every array has the batch axis B
    first.

    ``model`` / ``residual`` (static), ``params`` / ``stderr`` (name -> (B,), SI), ``r2``,
    ``aic``, ``rss`` (B,), ``steps`` (B,), ``result`` (batched
    :class:`~jaxwear.RESULTS`), ``start`` (B, P) the starting values used, and ``rheology``
    (the fitted :class:`~jaxwear.AbstractRheology` with (B,) parameters, e.g.
    ``jax.vmap(lambda r: r.stress(g))(fits.rheology)``). ``converged``: (B,) booleans.
    """

    model: str = eqx.field(static=True)
    residual: str = eqx.field(static=True)
    params: dict[str, Array]
    stderr: dict[str, Array]
    r2: Float[Array, " B"]
    aic: Float[Array, " B"]
    rss: Float[Array, " B"]
    steps: Array
    result: RESULTS
    start: Float[Array, "B P"]
    rheology: AbstractRheology

    @property
    def converged(self) -> Array:
        """(B,) booleans: ``result == RESULTS.successful`` per curve."""
        return self.result == RESULTS.successful


def _batch_core(model, solver, residual, g, t, mask, gtol, n, max_steps):
    """:func:`_flow_core` of one curve in the :class:`FlowCurveFits` layout (traced)."""
    _, names, *_ = FLOW_CURVE_MODELS[model]
    use_log = jnp.asarray(residual == "log")
    out, rheology, start = _flow_core(
        model, solver, g, t, mask, use_log, jnp.ones(len(names)), False, gtol, n, max_steps
    )
    return FlowCurveFits(
        model=model,
        residual=residual,
        params={k: out.params[i] for i, k in enumerate(names)},
        stderr={k: out.stderr[i] for i, k in enumerate(names)},
        r2=out.r2,
        aic=out.aic,
        rss=out.rss,
        steps=out.steps,
        result=out.result,
        start=start,
        rheology=rheology,
    )


@functools.partial(jax.jit, static_argnames=("model", "solver", "residual", "max_steps"))
def _batch_solve(model, solver, residual, g, t, mask, gtol, n, max_steps):
    """Compiled ``vmap`` of :func:`_batch_core` over the leading axis of ``g`` and ``t``."""
    return jax.vmap(
        lambda gi, ti: _batch_core(model, solver, residual, gi, ti, mask, gtol, n, max_steps)
    )(g, t)


def fit_flow_curves(
    shear_rate: Float[ArrayLike, "B N"],
    shear_stress: Float[ArrayLike, "B N"],
    model: str | type[AbstractRheology] = "hb",
    *,
    residual: str = "linear",
    gtol: float = 1e-11,
    max_steps: int = 2000,
    solver: AbstractLeastSquaresSolver = LevenbergMarquardt(),
    throw: bool = True,
) -> FlowCurveFits:
    """Fit one model to B flow curves at once: :func:`fit_flow_curve` under ``jax.vmap``.

    Each curve gets what :func:`fit_flow_curve` would give it alone (its own closed-form start,
    fit and statistics; equal to a single fit to rounding, tested), in one compiled call. The
    arrays may be sharded along B over several devices (``jax.sharding``, see
    ``docs/scale_out.md``): the fit then runs where the data lie.

    **Arguments:**

    - ``shear_rate``: shear rates, 1/s, shape (B, N) or (N,) (the same rates for every curve),
      each > 0.
    - ``shear_stress``: shear stresses, Pa, shape (B, N), each > 0.
    - ``model``, ``residual``, ``gtol``, ``max_steps``, ``solver``: as :func:`fit_flow_curve`.
    - ``throw``: raise ``RuntimeError`` naming the curves that did not converge (default);
      else inspect ``converged`` / ``result``.

    Values are checked (finite, > 0) when the data are numpy arrays; JAX arrays (e.g. sharded
    ones) are not pulled back to the host for it: a bad value then shows in that curve's
    ``result`` (``nonfinite``) instead of a ``ValueError``.

    **Returns:** :class:`FlowCurveFits` (arrays with B first).
    """
    model = _model_key(model)
    _check_options(residual, solver)
    _, names, *_ = FLOW_CURVE_MODELS[model]
    if not isinstance(shear_stress, jax.Array):
        shear_stress = np.asarray(shear_stress, dtype=float)
    if not isinstance(shear_rate, jax.Array):
        shear_rate = np.asarray(shear_rate, dtype=float)
    if shear_stress.ndim != 2:
        raise ValueError(f"shear_stress must have shape (B, N), got {shear_stress.shape}")
    b, n = shear_stress.shape
    if shear_rate.shape == (n,):
        xp = np if isinstance(shear_rate, np.ndarray) else jnp
        shear_rate = xp.broadcast_to(shear_rate, (b, n))
    if shear_rate.shape != (b, n):
        raise ValueError(
            f"shear_rate has shape {shear_rate.shape}; it must be (N,) or shear_stress's (B, N) "
            f"= {(b, n)}, in 1/s"
        )
    if n < len(names):
        raise ValueError(f"{n} data points are fewer than the {len(names)} parameters")
    if isinstance(shear_stress, np.ndarray) and isinstance(shear_rate, np.ndarray):
        for name, v, unit in (
            ("shear_rate", shear_rate, "1/s"),
            ("shear_stress", shear_stress, "Pa"),
        ):
            bad = ~(np.isfinite(v) & (v > 0))
            if np.any(bad):
                k = int(np.argwhere(np.any(bad, axis=1))[0, 0])
                raise ValueError(
                    f"{name} of curve {k} has non-finite or non-positive values; every value "
                    f"must be finite and > 0 ({unit})"
                )
    mask = np.ones(n, bool)
    fits = _batch_solve(
        model,
        _solver_key(solver),
        residual,
        shear_rate,
        shear_stress,
        mask,
        np.float64(gtol),
        np.float64(n),
        max_steps,
    )
    if throw:
        bad = np.flatnonzero(~np.asarray(fits.converged))
        if bad.size:
            raise RuntimeError(
                f"{bad.size} of {b} flow-curve fits did not converge (curves {bad[:10].tolist()}"
                f"{' ...' if bad.size > 10 else ''}); pass throw=False to inspect result"
            )
    return fits


def compare_flow_curve_models(
    shear_rate,
    shear_stress,
    models: Sequence[str] = ("hb", "power", "bingham"),
    *,
    residual: str = "linear",
) -> dict[str, FlowCurveFit]:
    """Fit several models to the same data and residual; returned best AIC first.

    **Arguments:** as :func:`fit_flow_curve`; ``models``: keys of :data:`FLOW_CURVE_MODELS`.

    **Returns:** dict model key -> :class:`FlowCurveFit`, ordered by increasing AIC.
    """
    fits = {m: fit_flow_curve(shear_rate, shear_stress, m, residual=residual) for m in models}
    return dict(sorted(fits.items(), key=lambda kv: kv[1].aic))

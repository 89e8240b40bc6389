"""Calibration of the slurry flow curve: fit HB, power-law, Bingham or HBP laws to (g, tau) data.

Each model is fitted with :func:`jaxwear._numerics.least_squares.curve_fit` (optax L-BFGS, every
parameter kept positive by optimising its logarithm), with linear residuals ``tau_model - tau`` (the
default, as for the R² that Tab. B-2 reports) or log residuals ``log tau_model - log tau`` (relative
errors, better for data spanning decades of stress). Starting values come from closed-form
linear regressions, so no user guess is needed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .._numerics.least_squares import LeastSquaresResult, curve_fit
from .._numerics.results import RESULTS
from .rheology import AbstractRheology, Bingham, HerschelBulkley, Papanastasiou, PowerLaw

__all__ = ["FLOW_CURVE_MODELS", "FlowCurveFit", "fit_flow_curve", "compare_flow_curve_models"]


def _hb(p, g):
    return p["tau_y"] + p["C"] * g ** p["n"]


def _power(p, g):
    return p["C"] * g ** p["n"]


def _bingham(p, g):
    return p["tau_y"] + p["eta0"] * g


def _hbp(p, g):
    return p["C"] * g ** p["n"] - p["tau_y"] * jnp.expm1(-p["m"] * g)


#: model key -> (flow-curve function, parameter names, rheology class, units of the parameters)
FLOW_CURVE_MODELS = {
    "hb": (_hb, ("tau_y", "C", "n"), HerschelBulkley, ("Pa", "Pa s^n", "-")),
    "power": (_power, ("C", "n"), PowerLaw, ("Pa s^n", "-")),
    "bingham": (_bingham, ("tau_y", "eta0"), Bingham, ("Pa", "Pa s")),
    "hbp": (_hbp, ("tau_y", "C", "n", "m"), Papanastasiou, ("Pa", "Pa s^n", "-", "s")),
}


@dataclasses.dataclass(frozen=True)
class FlowCurveFit:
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

    @property
    def result(self) -> RESULTS:
        """The fit's :class:`~jaxwear.RESULTS` code (that of `lsq`)."""
        return self.lsq.result

    @property
    def converged(self) -> bool:
        """Whether the fit converged (``result == RESULTS.successful``)."""
        return bool(self.lsq.result == RESULTS.successful)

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


def _check_data(g, t, n_params):
    g = np.asarray(g, dtype=float)
    t = np.asarray(t, dtype=float)
    if g.ndim != 1 or g.shape != t.shape:
        raise ValueError(
            f"shear_rate and shear_stress must be 1-D of equal length, got {g.shape}, {t.shape}"
        )
    for name, v, unit in (("shear_rate", g, "1/s"), ("shear_stress", t, "Pa")):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} has {np.sum(~np.isfinite(v))} non-finite values ({unit})")
        if np.any(v <= 0):
            raise ValueError(
                f"{name} has non-positive values (min {v.min():.6g} {unit}); must be > 0"
            )
    if g.size < n_params:
        raise ValueError(f"{g.size} data points are fewer than the {n_params} parameters")
    return g, t


def fit_flow_curve(
    shear_rate: Float[ArrayLike, " N"],
    shear_stress: Float[ArrayLike, " N"],
    model: str | type[AbstractRheology] = "hb",
    *,
    residual: str = "linear",
    p0: dict[str, float] | None = None,
    gtol: float = 1e-11,
    max_steps: int = 2000,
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
    - ``gtol``: gradient-norm tolerance of the scaled objective (see
      :mod:`jaxwear._numerics.least_squares`).
    - ``max_steps``: L-BFGS iteration cap; not converged within it raises ``RuntimeError``.

    **Returns:** :class:`FlowCurveFit`. Raises ``ValueError`` on bad data and
    ``RuntimeError`` if the optimiser does not converge.
    """
    if isinstance(model, type):
        by_class = {v[2]: k for k, v in FLOW_CURVE_MODELS.items()}
        if model not in by_class:
            raise ValueError(
                f"model = {model.__name__}: choose one of "
                f"{[v[2].__name__ for v in FLOW_CURVE_MODELS.values()]} or their keys "
                f"{sorted(FLOW_CURVE_MODELS)}"
            )
        model = by_class[model]
    if model not in FLOW_CURVE_MODELS:
        raise ValueError(f"model = {model!r}: choose one of {sorted(FLOW_CURVE_MODELS)}")
    fn, names, cls, _ = FLOW_CURVE_MODELS[model]
    g, t = _check_data(shear_rate, shear_stress, len(names))
    start = _GUESS[model](g, t) if p0 is None else {k: float(p0[k]) for k in names}
    res = curve_fit(
        fn, g, t, start, residual=residual, positive=True, gtol=gtol, max_steps=max_steps
    )
    params = {k: float(res.params[k]) for k in names}
    return FlowCurveFit(
        model=model,
        rheology=cls(**params),
        params=params,
        stderr={k: float(res.stderr[k]) for k in names},
        r2=float(res.r2),
        aic=float(res.aic),
        rss=float(res.rss),
        residual=residual,
        n_data=int(g.size),
        lsq=res,
    )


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

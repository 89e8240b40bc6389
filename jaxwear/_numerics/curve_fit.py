"""Curve fits ``y ~ model(params, x)`` on the traced fit of :mod:`jaxwear._numerics.least_squares`:
linear residuals ``f - y`` or log residuals ``log f - log y`` (chosen at run time), R² on the
data scale (``1 - RSS_lin / SS_tot``), the data padded to a power-of-two length with masked
residuals so that one compiled fit serves every data set of similar size, and the fit's numbers
packed into one float vector (one device-to-host transfer) from which the
:class:`~jaxwear._numerics.least_squares.LeastSquaresResult` is assembled on the host.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .least_squares import (
    AbstractLeastSquaresSolver,
    LeastSquaresResult,
    LevenbergMarquardt,
    _check_solver,
    _fit_core,
    _FitOutcome,
    _positive_mask,
    _raise_not_converged,
    _solver_key,
    _start,
)
from .results import RESULTS

__all__ = ["curve_fit", "check_positive_data"]


def check_positive_data(x, y, x_name: str, x_unit: str, y_name: str, y_unit: str):
    """The data of a fit as float arrays, checked: 1-D, of equal length, finite and > 0.

    **Arguments:** ``x``, ``y``: the data; ``x_name``, ``y_name``: their names and ``x_unit``,
    ``y_unit`` their units, for the messages.

    **Returns:** ``(x, y)`` as float64 numpy arrays. Raises ``ValueError`` naming the array, its
    unit and what is wrong.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.ndim != 1 or x.shape != y.shape:
        raise ValueError(
            f"{x_name} and {y_name} must be 1-D of equal length, got {x.shape}, {y.shape}"
        )
    for name, v, unit in ((x_name, x, x_unit), (y_name, y, y_unit)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} has {np.sum(~np.isfinite(v))} non-finite values ({unit})")
        if np.any(v <= 0):
            raise ValueError(
                f"{name} has non-positive values (min {v.min():.6g} {unit}); must be > 0"
            )
    return x, y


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

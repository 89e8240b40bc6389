"""The crater in front of the diamond: its depth read as a smooth maximum of the worn field.

The thesis measures the protrusion "close to the diamond in the upstream direction" under a
microscope (B.4.1, B.45): the matrix's lowest point in front of the diamond, the bottom of the
crater the slurry digs there. On the core-drill case the crater has two lobes, one on either
side of the centre line, along the upstream faces of the pyramid (its deepest point at about
(-0.9 b, +-0.2 b) from the tip with the consistent B.38, docs/wear.md): the centre line
through the tip (:func:`~jaxwear._macro.wear.measures.protrusion_height`) crosses the crater's
flank, not its bottom, and meets the exposed pyramid's vertex there, where the capped worn field
has a kink that moves with the exposed border (a cell value on that border: the reading grows
in steps and converges slowly with the grid).

:func:`crater_height` reads the crater instead:

- the field is the capped worn depth ``min(w, cap)`` (m), the matrix's recession where it is
  exposed and the pyramid's depth where the diamond is: its maximum is the crater bottom, never
  a point of the diamond (which lies above the matrix next to it);
- over the **upstream region next to the diamond**: cell centres upstream of the tip (``-x`` for
  ``u1 + u2 > 0``, as :mod:`~jaxwear._macro.wear.measures`) within `reach` of it along both axes
  (default one diamond length ``L_D``: the crater, not the far field);
- the maximum is **quadratic-interpolated**: a full quadratic in ``(x, y)`` is fitted by least
  squares to the 3 x 3 cells around the deepest cell and its vertex value is taken (when the fit
  is concave and its vertex lies inside the 3 x 3 cells; else the deepest cell's value). The
  reading is continuous where the deepest cell changes to a neighbour (up to the fit's own
  error), differentiable with respect to the worn field (the deepest cell's index carries no
  gradient), and reads the bottom between cell centres, where the cell maximum is low by up to
  a quarter of the curvature times the cell size squared.

``h_p = h_c0 + w_crater - delta_D``, as the centre-line protrusion, and
:func:`crater_pwr` is its wear rate between 0 and ``t_m``. :func:`crater_location` gives the
interpolated position of the bottom (m).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array

from .measures import wear_rate_per_distance

__all__ = ["crater_height", "crater_location", "crater_pwr", "crater_heights"]


def _tip(gap):
    if not getattr(gap, "diamonds", ()):
        raise ValueError("the crater is measured from a diamond tip: the gap has no diamond "
                         "(give Gap(h_c0, PyramidDiamond(...)))")
    return gap.diamonds[0]


def _cap(grid, gap):
    X, Y = grid.meshgrid()
    diamond = gap(X, Y, jnp.ones_like(X))  # the matrix pushed 1 m away: diamonds only
    return jnp.maximum(diamond - gap.matrix(X, Y), 0.0)


def _peak(grid, gap, f, u1, u2, reach):
    """(w at the quadratic-interpolated maximum, x, y) of one field ``(ny, nx)`` (m)."""
    d = _tip(gap)
    xc, yc = grid.x_centres, grid.y_centres
    X, Y = grid.meshgrid()
    up = jnp.where(jnp.asarray(u1) + jnp.asarray(u2) >= 0.0, -1.0, 1.0)
    region = ((up * (X - d.x0) > 0.0) & (jnp.abs(X - d.x0) <= reach)
              & (jnp.abs(Y - d.y0) <= reach))
    w = jnp.minimum(f, _cap(grid, gap))
    masked = jnp.where(region, w, -jnp.inf)
    flat = jax.lax.stop_gradient(jnp.argmax(masked))
    j0, i0 = flat // grid.nx, flat % grid.nx
    # the 3 x 3 stencil around the deepest cell, kept inside the grid
    i = jnp.clip(i0, 1, grid.nx - 2)
    j = jnp.clip(j0, 1, grid.ny - 2)
    sub = jax.lax.dynamic_slice(w, (j - 1, i - 1), (3, 3))
    xs = jax.lax.dynamic_slice(xc, (i - 1,), (3,))
    ys = jax.lax.dynamic_slice(yc, (j - 1,), (3,))
    # local coordinates scaled by the stencil's half widths (conditioning of the fit)
    sx = 0.5 * (xs[2] - xs[0])
    sy = 0.5 * (ys[2] - ys[0])
    u = (xs - xs[1]) / sx
    v = (ys - ys[1]) / sy
    U, V = jnp.meshgrid(u, v)
    U, V, F = U.ravel(), V.ravel(), sub.ravel()
    A = jnp.stack([jnp.ones_like(U), U, V, U * U, U * V, V * V], axis=1)
    c = jnp.linalg.solve(A.T @ A, A.T @ F)
    g = jnp.stack([c[1], c[2]])
    H = jnp.array([[2.0 * c[3], c[4]], [c[4], 2.0 * c[5]]])
    det = H[0, 0] * H[1, 1] - H[0, 1] * H[1, 0]
    concave = (det > 0.0) & (H[0, 0] < 0.0)
    safe = jnp.where(concave, H, -jnp.eye(2))
    xy = -jnp.linalg.solve(safe, g)
    inside = concave & jnp.all(jnp.abs(xy) <= 1.0)
    fit = c[0] + 0.5 * g @ xy
    cell = w[j0, i0]
    val = jnp.where(inside, fit, cell)
    x = jnp.where(inside, xs[1] + sx * xy[0], xc[i0])
    y = jnp.where(inside, ys[1] + sy * xy[1], yc[j0])
    return val, x, y


def _pnorm(grid, gap, f, u1, u2, reach, p):
    """Area-weighted p-norm of the capped worn depth over the crater's region (m)."""
    d = _tip(gap)
    X, Y = grid.meshgrid()
    up = jnp.where(jnp.asarray(u1) + jnp.asarray(u2) >= 0.0, -1.0, 1.0)
    region = ((up * (X - d.x0) > 0.0) & (jnp.abs(X - d.x0) <= reach)
              & (jnp.abs(Y - d.y0) <= reach))
    w = jnp.maximum(jnp.minimum(f, _cap(grid, gap)), 0.0)
    area = jnp.where(region, grid.cell_area, 0.0)
    # scaled by the largest depth (exact for any scale; keeps w^p inside float64's range)
    top = jax.lax.stop_gradient(jnp.max(jnp.where(region, w, 0.0)))
    scale = jnp.where(top > 0.0, top, 1.0)
    mean = jnp.sum(area * (w / scale) ** p) / jnp.sum(area)
    return scale * jnp.where(mean > 0.0, mean, 1.0) ** (1.0 / p) * (mean > 0.0)


def _batched(grid, gap, worn, u1, u2, reach, p=None):
    d = _tip(gap)
    r = d.L_D if reach is None else jnp.asarray(reach, jnp.float64)
    if reach is not None and not float(reach) > 0.0:
        raise ValueError(f"reach = {reach} m must be > 0 (the crater's region around the tip)")
    w = jnp.asarray(worn, jnp.float64)
    if w.ndim < 2 or w.shape[-2:] != tuple(grid.shape):
        raise ValueError(f"worn has shape {w.shape}: expected (..., {grid.ny}, {grid.nx}), the "
                         "grid's cells")
    flat = w.reshape((-1,) + w.shape[-2:])
    u1, u2 = jnp.asarray(u1, jnp.float64), jnp.asarray(u2, jnp.float64)
    if p is not None:
        if not float(p) >= 1.0:
            raise ValueError(f"p = {p} must be >= 1 (the exponent of the p-norm)")
        vals = _pnorms(grid, gap, flat, u1, u2, r, float(p))
        xs = ys = jnp.full(vals.shape, jnp.nan)
    else:
        vals, xs, ys = _peaks(grid, gap, flat, u1, u2, r)
    shape = w.shape[:-2]
    return vals.reshape(shape), xs.reshape(shape), ys.reshape(shape)


@eqx.filter_jit
def _peaks(grid, gap, flat, u1, u2, reach):
    return jax.vmap(lambda f: _peak(grid, gap, f, u1, u2, reach))(flat)


@eqx.filter_jit
def _pnorms(grid, gap, flat, u1, u2, reach, p):
    return jax.vmap(lambda f: _pnorm(grid, gap, f, u1, u2, reach, p))(flat)


def crater_height(grid, gap, worn, u1, u2, reach=None, p=None) -> Array:
    """``h_p`` (m) read at the crater's bottom: ``h_c0 + w_crater - delta_D`` (module notes).

    **Arguments:** `grid`, `gap` (a :class:`~jaxwear._macro.geometry.Gap` with a diamond; the
    first one's tip), `worn` (m, ``(..., ny, nx)``, the cells' worn depths), `u1`, `u2` (m/s,
    set the upstream side), `reach` (m, > 0: the region's half extent upstream of the tip and
    across; default the diamond's `L_D`), `p` (None: the quadratic-interpolated maximum;
    a number >= 1: the soft maximum ``(sum A w^p / sum A)^(1/p)``, the area-weighted p-norm of
    the capped depth over the region, a smooth functional of the field that reads below the
    bottom by the crater's area fraction to the power 1/p). **Returns:** array of shape
    ``worn.shape[:-2]`` (m). Differentiable with respect to `worn` and the gap's parameters.
    """
    vals, _, _ = _batched(grid, gap, worn, u1, u2, reach, p)
    d = _tip(gap)
    return gap.h_c0 + vals - d.delta_D


def crater_location(grid, gap, worn, u1, u2, reach=None) -> tuple[Array, Array]:
    """``(x, y)`` (m) of the crater's bottom (the interpolated maximum), per field of `worn`."""
    _, xs, ys = _batched(grid, gap, worn, u1, u2, reach)
    return xs, ys


def crater_heights(solution, reach=None, p=None) -> Array:
    """:func:`crater_height` at every saved time of a :class:`WearSolution` (m)."""
    pr = solution.problem
    return crater_height(pr.grid, pr.gap, solution.worn, pr.u1, pr.u2, reach, p)


def crater_pwr(solution, t_m: float = 367.0, reach=None, p=None) -> float:
    """Protrusion wear rate read at the crater, m/m, between 0 and `t_m` (s, a saved time)."""
    pr = solution.problem
    return wear_rate_per_distance(solution.ts, crater_heights(solution, reach, p), pr.u1,
                                  pr.u2, t_m)

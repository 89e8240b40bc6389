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

- the surface is ``min(w, cap)`` (m), the matrix's recession where it is exposed and the
  pyramid's depth where the diamond is: its maximum is the crater bottom, never a point of the
  diamond (which lies above the matrix next to it);
- over the **upstream region next to the diamond**: cell centres upstream of the tip (``-x`` for
  ``u1 + u2 > 0``, as :mod:`~jaxwear._macro.wear.measures`) within `reach` of it along both axes
  (default one diamond length ``L_D``: the crater, not the far field);
- **the border reading** (``method="border"``, default). The crater's bottom lies on the border
  of the exposed pyramid, where the surface has a kink (up the pyramid's face, down the
  matrix beyond): a pointwise reading of a kink from cell values errs by the slope times the
  distance to the nearest centre, a first-order error. So the kink is located instead: a
  quadratic ``Q`` is fitted by least squares to the *matrix level* around the deepest surface
  cell (3 x 3 cells of the transient's continued level, which is smooth across the border;
  from a capped field, the matrix cells of the 5 x 5 around it: a cell at its cap, to 1 pm,
  is bare diamond), the pyramid's face there is the plane ``P`` (exact), and the reading is
  the maximum of ``min(Q, P)``: ``Q``'s vertex where it lies in the matrix, else the highest
  point of the border ``Q = P``, in closed form (:func:`_border_read`). Else (no concave fit,
  a point outside the stencil or on another face) the deepest cell's value;
- ``method="quadratic"``, the former reading: the vertex of a least-squares quadratic of the
  capped field on the 3 x 3 cells around the deepest one (concave, vertex inside; else the
  cell value). Exact for a smooth peak in the matrix; below the top at a kink.

Both are continuous where the deepest cell changes to a neighbour (up to the fit's error) and
differentiable with respect to the field (the deepest cell's index carries no gradient).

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


def _upstream_region(X, Y, d, u1, u2, reach):
    """The cells upstream of the tip ``d`` (against the sliding u1 + u2) within `reach` (m) of
    it in x and y: where the crater is read."""
    up = jnp.where(jnp.asarray(u1) + jnp.asarray(u2) >= 0.0, -1.0, 1.0)
    return ((up * (X - d.x0) > 0.0) & (jnp.abs(X - d.x0) <= reach)
            & (jnp.abs(Y - d.y0) <= reach))


def _peak(grid, gap, f, u1, u2, reach):
    """(w at the quadratic-interpolated maximum, x, y) of one field ``(ny, nx)`` (m)."""
    d = _tip(gap)
    xc, yc = grid.x_centres, grid.y_centres
    X, Y = grid.meshgrid()
    region = _upstream_region(X, Y, d, u1, u2, reach)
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


def _fit(sub, wt, xs, ys):
    """Weighted least-squares quadratic ``Q(z) = c0 + g.z + z.H z / 2`` of `sub` over the
    stencil's cells, in coordinates scaled by the stencil's half widths (conditioning);
    returns (c0, g, H, scales, ok) with ok false when the weighted cells cannot fix it."""
    half = (xs.shape[0] - 1) // 2
    sx = 0.5 * (xs[-1] - xs[0])
    sy = 0.5 * (ys[-1] - ys[0])
    u = (xs - xs[half]) / sx
    v = (ys - ys[half]) / sy
    U, V = jnp.meshgrid(u, v)
    U, V, F, Wt = U.ravel(), V.ravel(), sub.ravel(), wt.ravel()
    A = jnp.stack([jnp.ones_like(U), U, V, U * U, U * V, V * V], axis=1)
    M = A.T @ (A * Wt[:, None])
    ev = jnp.linalg.eigvalsh(M)
    ok = ev[0] > 1e-6 * ev[-1]
    c = jnp.linalg.solve(jnp.where(ok, M, jnp.eye(6)), A.T @ (Wt * F))
    g = jnp.stack([c[1], c[2]])
    H = jnp.array([[2.0 * c[3], c[4]], [c[4], 2.0 * c[5]]])
    return c[0], g, H, (sx, sy), ok


def _border_read(c0, g, H, P0, n):
    """max of ``min(Q, P)`` for the quadratic ``Q`` and the plane ``P(z) = P0 + n.z``.

    (a) Q's vertex where Q is concave and below P there (the bottom lies in the matrix);
    (b) else the largest P on the border ``Q = P``: with t along n and s across it, the
    border's highest point has ``dF/ds = 0`` for ``F = Q - P`` (a line, s = alpha + beta t),
    and on that line F is a quadratic in t whose root with ``dF/dt < 0`` is the crossing from
    the exposed diamond (F > 0: the continued level above the pyramid) to the matrix. Closed
    form, smooth in the coefficients. Returns (value_a, z_a, ok_a, value_b, z_b, ok_b).
    """
    det = H[0, 0] * H[1, 1] - H[0, 1] * H[1, 0]
    concave = (det > 0.0) & (H[0, 0] < 0.0)
    za = -jnp.linalg.solve(jnp.where(concave, H, -jnp.eye(2)), g)
    qa = c0 + 0.5 * g @ za
    ok_a = concave & (qa <= P0 + n @ za)
    nn = jnp.sqrt(n @ n)
    et = n / jnp.where(nn > 0, nn, 1.0)
    es = jnp.stack([-et[1], et[0]])
    m = g - n
    f0 = c0 - P0
    ms, mt = m @ es, m @ et
    hss, hst, htt = es @ H @ es, es @ H @ et, et @ H @ et
    concave_s = hss < 0.0
    hs = jnp.where(concave_s, hss, -1.0)
    alpha, beta = -ms / hs, -hst / hs
    a2 = 0.5 * hs * beta**2 + hst * beta + 0.5 * htt
    a1 = ms * beta + mt + hs * alpha * beta + hst * alpha
    a0 = f0 + ms * alpha + 0.5 * hs * alpha**2
    disc = a1 * a1 - 4.0 * a2 * a0
    root = jnp.sqrt(jnp.where(disc > 0.0, disc, 1.0))
    den = -a1 + root
    ok_b = concave_s & (disc > 0.0) & (den > 0.0) & (nn > 0)
    t = 2.0 * a0 / jnp.where(ok_b, den, 1.0)
    zb = (alpha + beta * t) * es + t * et
    return qa, za, ok_a, P0 + n @ zb, zb, ok_b


def _border_peak(grid, gap, f, u1, u2, reach):
    """(depth at the crater's bottom, x, y) of one field ``(ny, nx)`` (m), read with the
    pyramid written out: the max of ``min(Q, cap)``, Q a quadratic fitted to the matrix level
    (module notes)."""
    d = _tip(gap)
    xc, yc = grid.x_centres, grid.y_centres
    X, Y = grid.meshgrid()
    region = _upstream_region(X, Y, d, u1, u2, reach)
    cap = _cap(grid, gap)
    surface = jnp.minimum(f, cap)
    flat = jax.lax.stop_gradient(jnp.argmax(jnp.where(region, surface, -jnp.inf)))
    j0, i0 = flat // grid.nx, flat % grid.nx
    cell = surface[j0, i0]
    # the face of the pyramid the deepest cell lies against: the cap is the plane P there
    xl, yl = d.local_coordinates(xc[i0], yc[j0])
    s1 = jnp.where(xl >= 0.0, 1.0, -1.0)
    s2 = jnp.where(yl >= 0.0, 1.0, -1.0)
    cs, sn = jnp.cos(d.angle), jnp.sin(d.angle)
    grad_p = d.tan_beta * jnp.stack([s1 * cs - s2 * sn, s1 * sn + s2 * cs])
    reads = []
    for half in (1, 2):
        n_st = 2 * half + 1
        i = jnp.clip(i0, half, grid.nx - 1 - half)
        j = jnp.clip(j0, half, grid.ny - 1 - half)
        sub = jax.lax.dynamic_slice(f, (j - half, i - half), (n_st, n_st))
        subcap = jax.lax.dynamic_slice(cap, (j - half, i - half), (n_st, n_st))
        xs = jax.lax.dynamic_slice(xc, (i - half,), (n_st,))
        ys = jax.lax.dynamic_slice(yc, (j - half,), (n_st,))
        # a cell at its cap (to 1 pm: the cap is recomputed here, rounding differs) is exposed
        # diamond of a capped field: its depth is the pyramid's, not the matrix's, and is left
        # out; a continued level (above the cap) is kept
        wt = (jnp.abs(sub - subcap) > _AT_CAP).astype(jnp.float64)
        c0, g, H, (sx, sy), ok = _fit(sub, wt, xs, ys)
        xm, ym = xs[half], ys[half]
        xlm, ylm = d.local_coordinates(xm, ym)
        P0 = d.tan_beta * (s1 * xlm + s2 * ylm) + d.delta_D - gap.h_c0
        n = jnp.stack([sx * grad_p[0], sy * grad_p[1]])
        qa, za, ok_a, pb, zb, ok_b = _border_read(c0, g, H, P0, n)

        def where_on(z, xm=xm, ym=ym, sx=sx, sy=sy):
            x, y = xm + sx * z[0], ym + sy * z[1]
            xq, yq = d.local_coordinates(x, y)
            same = ((xq >= 0.0) == (s1 > 0)) & ((yq >= 0.0) == (s2 > 0))
            return x, y, same & jnp.all(jnp.abs(z) <= 1.0)

        xa, ya, in_a = where_on(za)
        xb, yb, in_b = where_on(zb)
        ok_a, ok_b = ok & ok_a & in_a, ok & ok_b & in_b
        val = jnp.where(ok_a, qa, jnp.where(ok_b, pb, cell))
        x = jnp.where(ok_a, xa, jnp.where(ok_b, xb, xc[i0]))
        y = jnp.where(ok_a, ya, jnp.where(ok_b, yb, yc[j0]))
        reads.append((val, x, y, jnp.all(wt > 0.0), ok_a | ok_b))
    (v3, x3, y3, full3, ok3), (v5, x5, y5, _, ok5) = reads
    # the 3 x 3 fit where its nine cells are all matrix level, else the 5 x 5 one over the
    # matrix cells (a capped field next to the border)
    use3 = full3 & ok3
    use5 = ~use3 & ok5
    val = jnp.where(use3, v3, jnp.where(use5, v5, cell))
    x = jnp.where(use3, x3, jnp.where(use5, x5, xc[i0]))
    y = jnp.where(use3, y3, jnp.where(use5, y5, yc[j0]))
    return val, x, y


def _pnorm(grid, gap, f, u1, u2, reach, p):
    """Area-weighted p-norm of the capped worn depth over the crater's region (m)."""
    d = _tip(gap)
    X, Y = grid.meshgrid()
    region = _upstream_region(X, Y, d, u1, u2, reach)
    w = jnp.maximum(jnp.minimum(f, _cap(grid, gap)), 0.0)
    area = jnp.where(region, grid.cell_area, 0.0)
    # scaled by the largest depth (exact for any scale; keeps w^p inside float64's range)
    top = jax.lax.stop_gradient(jnp.max(jnp.where(region, w, 0.0)))
    scale = jnp.where(top > 0.0, top, 1.0)
    mean = jnp.sum(area * (w / scale) ** p) / jnp.sum(area)
    return scale * jnp.where(mean > 0.0, mean, 1.0) ** (1.0 / p) * (mean > 0.0)


METHODS = ("border", "quadratic")
_AT_CAP = 1e-12  # m: a depth this close to its cap is the cap


def _batched(grid, gap, worn, u1, u2, reach, p=None, method="border"):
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
    elif method == "border":
        vals, xs, ys = _border_peaks(grid, gap, flat, u1, u2, r)
    elif method == "quadratic":
        vals, xs, ys = _peaks(grid, gap, flat, u1, u2, r)
    else:
        raise ValueError(f"method = {method!r} must be one of {METHODS}")
    shape = w.shape[:-2]
    return vals.reshape(shape), xs.reshape(shape), ys.reshape(shape)


@eqx.filter_jit
def _peaks(grid, gap, flat, u1, u2, reach):
    return jax.vmap(lambda f: _peak(grid, gap, f, u1, u2, reach))(flat)


@eqx.filter_jit
def _border_peaks(grid, gap, flat, u1, u2, reach):
    return jax.vmap(lambda f: _border_peak(grid, gap, f, u1, u2, reach))(flat)


@eqx.filter_jit
def _pnorms(grid, gap, flat, u1, u2, reach, p):
    return jax.vmap(lambda f: _pnorm(grid, gap, f, u1, u2, reach, p))(flat)


def crater_height(grid, gap, worn, u1, u2, reach=None, p=None, method="border") -> Array:
    """``h_p`` (m) read at the crater's bottom: ``h_c0 + w_crater - delta_D`` (module notes).

    **Arguments:** `grid`, `gap` (a :class:`~jaxwear._macro.geometry.Gap` with a diamond; the
    first one's tip), `worn` (m, ``(..., ny, nx)``: the continued matrix level of a
    transient, :attr:`WearSolution.level`, or a capped worn depth, whose cells at their cap
    count as exposed diamond), `u1`, `u2` (m/s, set the upstream side), `reach` (m, > 0: the
    region's half extent upstream of the tip and across; default the diamond's `L_D`),
    `p` (None: the maximum; a number >= 1: the soft maximum ``(sum A w^p / sum A)^(1/p)``, the
    area-weighted p-norm of the capped depth over the region, a smooth functional of the field
    that reads below the bottom by the crater's area fraction to the power 1/p), `method`
    (the maximum's reading: ``"border"``, the default, the max of ``min(Q, pyramid)`` with
    the pyramid written out; ``"quadratic"``, the former least-squares quadratic of the
    capped field). **Returns:** array of shape ``worn.shape[:-2]`` (m). Differentiable with
    respect to `worn` and the gap's parameters.
    """
    vals, _, _ = _batched(grid, gap, worn, u1, u2, reach, p, method)
    d = _tip(gap)
    return gap.h_c0 + vals - d.delta_D


def crater_location(grid, gap, worn, u1, u2, reach=None, method="border") -> tuple[Array, Array]:
    """``(x, y)`` (m) of the crater's bottom (the interpolated maximum), per field of `worn`."""
    _, xs, ys = _batched(grid, gap, worn, u1, u2, reach, None, method)
    return xs, ys


def _field(solution):
    """The field the crater is read from: the continued level where the transient has one."""
    return solution.level if solution.exposure == "continued" else solution.worn


def crater_heights(solution, reach=None, p=None, method="border") -> Array:
    """:func:`crater_height` at every saved time of a :class:`WearSolution` (m); read from
    its continued matrix level (``exposure="continued"``) or its capped depth."""
    pr = solution.problem
    f = solution.worn if p is not None else _field(solution)
    return crater_height(pr.grid, pr.gap, f, pr.u1, pr.u2, reach, p, method)


def crater_pwr(solution, t_m: float = 367.0, reach=None, p=None, method="border") -> float:
    """Protrusion wear rate read at the crater, m/m, between 0 and `t_m` (s, a saved time)."""
    pr = solution.problem
    return wear_rate_per_distance(solution.ts, crater_heights(solution, reach, p, method),
                                  pr.u1, pr.u2, t_m)

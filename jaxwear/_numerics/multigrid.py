"""Geometric multigrid for the cell-centred diffusion operator (the preconditioner of every CG
and GMRES solve; CG itself is :mod:`jaxwear._numerics.cg`).

The operator is :func:`~jaxwear._numerics.stencil.stencil_apply` with positive face
conductances ``Kx (ny, nx+1)``, ``Ky (ny+1, nx)`` (m^3/(Pa s)) and p = 0 beyond the boundary.

Hierarchy. Cells are agglomerated in pairs along each axis that has more than two cells (the
last three merge when the count is odd), down to at most 2 x 2 cells. The
conductance of a coarse face is that of the fine conductances it replaces, combined as a
resistor network: *in series* along the normal (harmonic), *in parallel* across it
(arithmetic). The path from the centre of a coarse cell to the centre of its neighbour crosses,
in each of the two fine rows, half of the fine face inside the first coarse cell, the fine face
on the coarse face, and half of the fine face inside the second coarse cell:

    1/K_row = 1/(2 K_{2I-1}) + 1/K_{2I} + 1/(2 K_{2I+1}),   K_coarse = K_row,2J + K_row,2J+1,

and on a boundary face ``1/K_row = 1/K_0 + 1/(2 K_1)``. On a uniform grid with uniform
conductivity this gives back exactly the rediscretised coarse operator, and it follows the
h^3 jumps of the film (tip 0.8 um against matrix 80 um: a factor 1e6) without averaging a
thin face with a thick one across the normal direction. Restriction sums the four fine
residuals, prolongation injects the coarse correction into the four children (R = P^T).

Smoother. Graded tensor-product grids have cells of aspect ratio up to h_max/h_min (100 and
more), where point relaxation stalls, so each level relaxes whole lines: a damped line-Jacobi
step along x (every row solved as a tridiagonal system with the other rows lagged), then one
along y; the post-smoother runs them in reverse order (y, then x), which makes the V-cycle a
symmetric positive definite preconditioner for CG. Damping omega = 0.6 (default): on the graded
grids of the thesis case it gives the fewest CG iterations (17 against 23 with omega = 0.8 at
320^2; 14 against 18 at 80^2; omega = 1 needs 70), and any omega in (0, 1] keeps every step a
contraction. Each line block is factored once per preconditioner (Thomas algorithm, vectorised
across lines in a `lax.scan`). A line step ``z + omega T^-1 (r - A z)`` is computed as
``(1 - omega) z + omega T^-1 (r - N z)`` (N: the lagged coupling across the lines), with the
right-hand side formed inside the forward scan and the damped update inside the backward one,
and the first pre-smoothing step starts from z = 0 without a residual: a line step costs two
scans and nothing else (docs/reynolds_classical.md, benchmarks/results/multigrid.md).
Line Jacobi rather than zebra line Gauss-Seidel: a few more CG
iterations but half the compiled program, so compile
time stays low. The coarsest level (at most 2 x 2 cells) is solved exactly.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from .._validation import check_range
from .cg import PCGResult, pcg  # noqa: F401  (former home of the CG solver)
from .smoother import AbstractSmoother, as_smoother
from .stencil import diffusion_diagonal, stencil_apply

__all__ = ["coarsen_conductances", "multigrid_preconditioner"]


def _n_coarse(n: int) -> int:
    """Cells after one coarsening of an axis of n cells (pairs; the last three merge when n
    is odd; an axis of 1 or 2 cells is left as it is)."""
    return n if n <= 2 else n // 2


def _restrict_axis(a, axis: int):
    """Sum of the children along `axis` (the partition of :func:`_n_coarse`)."""
    a = jnp.moveaxis(a, axis, -1)
    n = a.shape[-1]
    if n <= 2:
        out = a
    elif n % 2 == 0:
        out = a[..., 0::2] + a[..., 1::2]
    else:
        pairs = a[..., 0 : n - 3 : 2] + a[..., 1 : n - 3 : 2]
        out = jnp.concatenate([pairs, a[..., n - 3 :].sum(axis=-1, keepdims=True)], axis=-1)
    return jnp.moveaxis(out, -1, axis)


def _prolong_axis(a, n_fine: int, axis: int):
    """Injection of coarse values into their children along `axis`."""
    if n_fine <= 2:
        return a
    a = jnp.moveaxis(a, axis, -1)
    if n_fine % 2 == 0:
        out = jnp.repeat(a, 2, axis=-1)
    else:
        out = jnp.concatenate(
            [jnp.repeat(a[..., :-1], 2, axis=-1), jnp.repeat(a[..., -1:], 3, axis=-1)], axis=-1
        )
    return jnp.moveaxis(out, -1, axis)


def _series_axis(K):
    """Series (harmonic) combination along the last axis of face conductances `(..., n+1)`."""
    n = K.shape[-1] - 1
    if n <= 2:
        return K
    R = 1.0 / K
    nc = _n_coarse(n)
    if n % 2 == 0:
        left = right = 0.5 * R[..., 1:n:2]
    else:
        half = 0.5 * R[..., 1 : n - 3 : 2]
        left = jnp.concatenate([half, R[..., n - 2 : n - 1]], axis=-1)
        right = jnp.concatenate([half, R[..., n - 1 : n]], axis=-1)
    inner = right[..., :-1] + R[..., 2 : 2 * nc - 1 : 2] + left[..., 1:]
    Rc = jnp.concatenate([R[..., :1] + left[..., :1], inner, right[..., -1:] + R[..., n:]], axis=-1)
    return 1.0 / Rc


def coarsen_conductances(Kx, Ky):
    """Coarse-face conductances of one agglomeration step (series/parallel rule, module notes).

    **Arguments:** `Kx (ny, nx+1)`, `Ky (ny+1, nx)`, m^3/(Pa s).

    **Returns:** `(Kxc, Kyc)` on the coarse grid (cells paired along each axis with more than
    two cells, the last three merged when the count is odd), m^3/(Pa s).
    """
    Kxc = _restrict_axis(_series_axis(Kx), axis=0)
    Kyc = _restrict_axis(_series_axis(Ky.T).T, axis=1)
    return Kxc, Kyc


class _Level(eqx.Module):
    Kx: jax.Array
    Ky: jax.Array
    KyT: jax.Array  # Ky transposed, (nx, ny + 1): the lagged coupling of the x-line blocks
    diag: jax.Array
    xlines: tuple  # Thomas factors of the x-line blocks, scan layout (nx, ny)
    ylines: tuple  # Thomas factors of the y-line blocks, scan layout (ny, nx)


def _make_level(Kx, Ky):
    diag = diffusion_diagonal(Kx, Ky)
    xdl, xd, xdu = _line_bands(Kx, diag)  # rows are lines: (ny, nx)
    ydl, yd, ydu = _line_bands(Ky.T, diag.T)  # (nx, ny)
    return _Level(
        Kx,
        Ky,
        Ky.T,
        diag,
        _thomas_factor(xdl.T, xd.T, xdu.T),
        _thomas_factor(ydl.T, yd.T, ydu.T),
    )


def _build_levels(Kx, Ky):
    levels = [_make_level(Kx, Ky)]
    while max(levels[-1].diag.shape) > 2:
        levels.append(_make_level(*coarsen_conductances(levels[-1].Kx, levels[-1].Ky)))
    return levels


def _line_bands(Kx, diag):
    """Tridiagonal bands (dl, d, du) of the x-line blocks of the operator."""
    off = -Kx[:, 1:-1]
    return jnp.pad(off, ((0, 0), (1, 0))), diag, jnp.pad(off, ((0, 0), (0, 1)))


def _thomas_factor(dl, d, du):
    """Forward-elimination factors of tridiagonal systems along axis 0 (batched over axis 1).

    No pivoting: the line blocks are diagonally dominant M-matrices, for which the Thomas
    algorithm is stable. Returns `(dl, c', 1/denominator)`.
    """

    def step(c_prev, x):
        a, b, c = x
        inv = 1.0 / (b - a * c_prev)
        return c * inv, (c * inv, inv)

    _, (cp, inv) = lax.scan(step, jnp.zeros(d.shape[1:], d.dtype), (dl, d, du))
    return dl, cp, inv


def _thomas_solve(fac, r):
    """Solve the factored systems for right-hand sides `r` (same layout as the factors)."""
    dl, cp, inv = fac

    def fwd(y_prev, x):
        a, ri, iv = x
        y = (ri - a * y_prev) * iv
        return y, y

    _, y = lax.scan(fwd, jnp.zeros(r.shape[1:], r.dtype), (dl, r, inv))

    def bwd(x_next, x):
        yi, ci = x
        xi = yi - ci * x_next
        return xi, xi

    _, sol = lax.scan(bwd, jnp.zeros(r.shape[1:], r.dtype), (y, cp), reverse=True)
    return sol


def _relax_lines(fac, K_lag, r, z, omega):
    """One damped line-Jacobi step on lines along axis 0, in a single pair of scans.

    With T the line blocks (factored in `fac`, scan layout) and N the lagged coupling across
    the lines (conductances `K_lag (n0, n1 + 1)` along axis 1), the step
    ``z + omega T^-1 (r - A z)`` equals ``(1 - omega) z + omega T^-1 (r - N z)``. The right-hand
    side ``r - N z`` of line step i needs only row i of `z`, so it is formed inside the forward
    scan and the damped update inside the backward scan: no residual pass, no separate update
    pass. `z = None` stands for z = 0 (the first pre-smoothing step: ``omega T^-1 r``).
    """
    dl, cp, inv = fac
    zero = jnp.zeros(r.shape[1:], r.dtype)
    if z is None:

        def fwd0(y_prev, x):
            a, ri, iv = x
            y = (ri - a * y_prev) * iv
            return y, y

        def bwd0(x_next, x):
            yi, ci = x
            xi = yi - ci * x_next
            return xi, omega * xi

        _, y = lax.scan(fwd0, zero, (dl, r, inv))
        _, out = lax.scan(bwd0, zero, (y, cp), reverse=True)
        return out

    def fwd(y_prev, x):
        a, ri, zi, ki, iv = x
        zp = jnp.pad(zi, 1)
        rhs = ri + ki[:-1] * zp[:-2] + ki[1:] * zp[2:]  # r - N z on this line
        y = (rhs - a * y_prev) * iv
        return y, y

    def bwd(x_next, x):
        yi, ci, zi = x
        xi = yi - ci * x_next
        return xi, (1.0 - omega) * zi + omega * xi

    _, y = lax.scan(fwd, zero, (dl, r, z, K_lag, inv))
    _, out = lax.scan(bwd, zero, (y, cp, z), reverse=True)
    return out


def _line_relax(lev, r, z, direction, omega):
    """Damped line-Jacobi step along x (rows) or y (columns): z += omega T^-1 (r - A z)
    (z = None: from z = 0). x lines run on the transposed fields (scan over x)."""
    if direction == "x":
        return _relax_lines(lev.xlines, lev.KyT, r.T, None if z is None else z.T, omega).T
    return _relax_lines(lev.ylines, lev.Kx, r, z, omega)


def _point_relax(lev, r, z, colour):
    """Gauss-Seidel update of the cells of one colour ((i + j) % 2 == colour)."""
    zx = jnp.pad(z, ((0, 0), (1, 1)))
    zy = jnp.pad(z, ((1, 1), (0, 0)))
    nb = (
        lev.Kx[:, 1:] * zx[:, 2:]
        + lev.Kx[:, :-1] * zx[:, :-2]
        + lev.Ky[1:, :] * zy[2:, :]
        + lev.Ky[:-1, :] * zy[:-2, :]
    )
    ny, nx = z.shape
    mask = ((jnp.arange(ny)[:, None] + jnp.arange(nx)[None, :]) % 2) == colour
    return jnp.where(mask, (r + nb) / lev.diag, z)


def _sweeps(lev, r, z, order, omega):
    """The relaxation steps `order` from `z` (None: from z = 0)."""
    for step in order:
        if step in ("x", "y"):
            z = _line_relax(lev, r, z, step, omega)
        else:
            z = _point_relax(lev, r, jnp.zeros_like(r) if z is None else z, step)
    return z


def _restrict(r):
    return _restrict_axis(_restrict_axis(r, 0), 1)


def _prolong(zc, shape):
    return _prolong_axis(_prolong_axis(zc, shape[0], 0), shape[1], 1)


def _dense_operator(lev: _Level):
    ny, nx = lev.diag.shape
    n = nx * ny
    eye = jnp.eye(n).reshape(n, ny, nx)
    cols = jax.vmap(lambda e: stencil_apply(lev.Kx, lev.Ky, e).ravel())(eye)
    return cols.T


def multigrid_preconditioner(
    grid,
    Kx,
    Ky,
    *,
    n_smooth: int = 1,
    omega: float = 0.6,
    smoother: AbstractSmoother | str = "line",
):
    """A symmetric V-cycle approximating the inverse of
    :func:`~jaxwear._numerics.stencil.stencil_apply`.

    **Arguments:**

    - `grid`: the grid (only its shape is used: the coarsening rule is algebraic).
    - `Kx (ny, nx+1)`, `Ky (ny+1, nx)`: positive face conductances, m^3/(Pa s) (any positive
      values: classical h^3/(12 eta) or the tangent conductance of a non-Newtonian flux).
      Gradients are not propagated through the preconditioner (`stop_gradient`).
    - `n_smooth`: smoothing steps before and after each coarse correction.
    - `omega`: damping of the line-Jacobi steps, in (0, 1] (dimensionless; default 0.6, the
      fewest CG iterations on graded grids).
    - `smoother`: :class:`~jaxwear._numerics.smoother.LineSmoother` (``"line"``,
      alternating-direction line Jacobi, robust on stretched cells) or
      :class:`~jaxwear._numerics.smoother.PointSmoother` (``"point"``, red-black Gauss-Seidel,
      cheaper, for cells of aspect ratio near 1).

    **Returns:** a function `r (ny, nx) [m^3/s] -> z (ny, nx) [Pa]`, linear, SPD.
    """
    del grid
    check_range("omega", omega, 0.0, 1.0, lo_open=True)
    if int(n_smooth) != n_smooth or n_smooth < 1:
        raise ValueError(f"n_smooth = {n_smooth} must be a positive integer (smoothing steps)")
    smoother = as_smoother(smoother)
    pre, post = smoother.pre, smoother.post
    Kx, Ky = lax.stop_gradient(Kx), lax.stop_gradient(Ky)
    levels = _build_levels(Kx, Ky)
    coarse_inv = jnp.linalg.inv(_dense_operator(levels[-1]))  # at most 2 x 2 cells

    def coarse_solve(r):
        return (coarse_inv @ r.ravel()).reshape(r.shape)

    def vcycle(level: int, r):
        if level == len(levels) - 1:
            return coarse_solve(r)
        lev = levels[level]
        z = None  # z = 0: the first step needs no residual
        for _ in range(n_smooth):
            z = _sweeps(lev, r, z, pre, omega)
        res = r - stencil_apply(lev.Kx, lev.Ky, z)
        z = z + _prolong(vcycle(level + 1, _restrict(res)), r.shape)
        for _ in range(n_smooth):
            z = _sweeps(lev, r, z, post, omega)
        return z

    return lambda r: vcycle(0, r)

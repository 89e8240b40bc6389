"""Classical (Newtonian) Reynolds equation: finite volumes, multigrid-preconditioned CG.

Steady, incompressible, isoviscous film between the workpiece (z = 0, velocity u1 along +x) and
the segment (z = h, velocity u2 along +x) (B.13–B.14):

    div q = s,     q = -h^3/(12 eta) grad p + (u1 + u2)/2 h e_x,     p = 0 on the boundary,

with an optional source s (m/s, used by the manufactured-solution tests). On a cell the finite-
volume balance is the sum of the outward face fluxes
(:func:`~jaxwear._macro.finite_volume.divergence`):

    x-face:  Q = [-mean_f(h^3)/(12 eta) * g_n + (u1 + u2)/2 * mean_f(h)] * dy,
    y-face:  Q = -mean_f(h^3)/(12 eta) * g_n * dx,

with the face means over Gauss points of the closed-form gap (:func:`~jaxwear._macro.geometry.
face_gaps`) and g_n the two-point normal gradient. The diffusive part is the SPD operator
:func:`~jaxwear._macro.finite_volume.apply_diffusion`, so the system ``A p = b`` with
``b = integral of s - div(Couette flux)`` is solved by CG preconditioned with one symmetric
multigrid V-cycle per iteration (:mod:`jaxwear._numerics.multigrid`; red-black point smoothing on
grids of near-square cells, alternating line smoothing on stretched ones), to a relative residual
``||b - A p||_2 <= rtol ||b||_2`` (default ``rtol = 1e-10``).

Gradients are implicit (``jax.lax.custom_linear_solve``): the adjoint is one more solve of the
same symmetric system, never a derivative through the CG iterations.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from ..._numerics.cg import pcg
from ..._numerics.multigrid import multigrid_preconditioner
from ..._numerics.results import RESULTS, first_failure, raise_if_failed
from ..._numerics.smoother import AbstractSmoother
from ..._validation import check_finite, check_positive, check_range
from ..finite_volume import apply_diffusion, classical_conductances, couette_flux, couette_rhs
from ..geometry import face_gaps, gauss_points
from ..grid import Grid

__all__ = [
    "ClassicalSolution",
    "ClassicalSystem",
    "classical_system",
    "solve_classical_reynolds",
    "load",
    "peak_pressure",
]


class ClassicalSystem(eqx.Module):
    """The discrete classical Reynolds system `A p = rhs`.

    - `Kx (ny, nx+1)`, `Ky (ny+1, nx)`: face conductances, m^3/(Pa s).
    - `rhs (ny, nx)`: m^3/s.
    - `couette_x (ny, nx+1)`: Couette flux per unit width on the x-faces, m^2/s.
    """

    Kx: Float[Array, "ny nxp1"]
    Ky: Float[Array, "nyp1 nx"]
    rhs: Float[Array, "ny nx"]
    couette_x: Float[Array, "ny nxp1"]


class ClassicalSolution(eqx.Module):
    """Result of :func:`solve_classical_reynolds`.

    - `pressure (ny, nx)`: cell-centred pressure, Pa.
    - `iterations`: CG iterations (each with one V-cycle).
    - `residual`: relative residual `||b - A p||_2 / ||b||_2` of the returned pressure.
    - `result`: :class:`~jaxwear._numerics.results.RESULTS`: ``successful``, ``nonfinite``
      or ``linear_solve_failed`` (rtol not met within `max_iter`).
    Property: `converged` (``result == RESULTS.successful``).
    """

    pressure: Float[Array, "ny nx"]
    iterations: Int[Array, ""]
    residual: Float[Array, ""]
    result: RESULTS

    @property
    def converged(self) -> Bool[Array, ""]:
        """Whether the tolerance was met within `max_iter` (``result`` is successful)."""
        return self.result == RESULTS.successful


def _cell_integral(grid: Grid, f: Callable, n_quad: int):
    t, w = gauss_points(n_quad)
    xq = grid.x_faces[:-1, None] + grid.dx[:, None] * jnp.asarray(t)[None, :]  # (nx, q)
    yq = grid.y_faces[:-1, None] + grid.dy[:, None] * jnp.asarray(t)[None, :]  # (ny, q)
    X = xq[None, :, None, :]
    Y = yq[:, None, :, None]
    vals = f(X, Y)  # (ny, nx, q, q)
    wq = jnp.asarray(w)
    return jnp.einsum("jiab,a,b->ji", vals, wq, wq) * grid.cell_area


def classical_system(
    grid: Grid, gap, eta, u1, u2, *, worn=None, n_quad: int = 3, source: Callable | None = None
) -> ClassicalSystem:
    """Assemble the discrete classical Reynolds equation (module notes).

    **Arguments:** as :func:`solve_classical_reynolds`.

    **Returns:** :class:`ClassicalSystem`.
    """
    fg = face_gaps(gap, grid, worn, n_quad)
    Kx, Ky = classical_conductances(grid, fg, eta)
    couette = couette_flux(fg, u1, u2)
    rhs = couette_rhs(grid, fg, u1, u2)
    if source is not None:
        rhs = rhs + _cell_integral(grid, source, n_quad)
    return ClassicalSystem(Kx=Kx, Ky=Ky, rhs=rhs, couette_x=couette)


def choose_smoother(grid: Grid, smoother: str = "auto") -> str:
    """`"point"` when every cell has an aspect ratio <= 3 (known on the host), else `"line"`."""
    if smoother != "auto":
        return smoother
    try:
        dx, dy = np.asarray(grid.dx), np.asarray(grid.dy)
    except Exception:  # traced grid: the robust choice
        return "line"
    aspect = max(dx.max() / dy.min(), dy.max() / dx.min())
    return "point" if aspect <= 3.0 else "line"


def linear_solve(grid: Grid, Kx, Ky, rhs, *, rtol=1e-10, max_iter=100, smoother="line", x0=None):
    """Solve `apply_diffusion(grid, Kx, Ky, p) = rhs` by multigrid-preconditioned CG.

    Differentiable in `Kx`, `Ky` and `rhs` by implicit differentiation
    (`jax.lax.custom_linear_solve`, symmetric: the adjoint is the same solve).

    `x0` (Pa, `(ny, nx)`, or None): initial guess of CG. No gradient flows through it
    (`stop_gradient`); the stopping test is the same (`||b - A p|| <= rtol ||b||`), so a warm
    start changes the answer only within the tolerance. Each solve (the forward one, and the
    tangent or adjoint solves of a derivative, which reuse this solve) starts from `x0` only if
    its residual is below ``||b||``, else from 0.

    **Returns:** `(p, iterations, relative residual, converged)`.
    """

    def matvec(p):
        return apply_diffusion(grid, Kx, Ky, p)

    precond = multigrid_preconditioner(grid, Kx, Ky, smoother=smoother)
    guess = None if x0 is None else jax.lax.stop_gradient(x0)

    def solve(mv, b):
        if guess is None:
            res = pcg(mv, b, precond, rtol=rtol, max_iter=max_iter)
        else:
            better = jnp.linalg.norm(b - mv(guess)) < jnp.linalg.norm(b)
            res = pcg(
                mv, b, precond, rtol=rtol, max_iter=max_iter, x0=jnp.where(better, guess, 0.0)
            )
        return res.x, (res.iterations, res.converged)

    p, (iters, conv) = jax.lax.custom_linear_solve(matvec, rhs, solve, symmetric=True, has_aux=True)
    r = jax.lax.stop_gradient(rhs - matvec(p))
    bn = jnp.linalg.norm(jax.lax.stop_gradient(rhs))
    rel = jnp.linalg.norm(r) / jnp.where(bn > 0, bn, 1.0)
    conv = conv & jnp.isfinite(rel)
    return p, iters, rel, conv


def _classical_result(rel, conv):
    return first_failure(
        (conv, RESULTS.successful),
        (~jnp.isfinite(rel), RESULTS.nonfinite),
        (True, RESULTS.linear_solve_failed),
    )


@eqx.filter_jit
def _solve(grid, gap, eta, u1, u2, worn, rtol, max_iter, n_quad, source, throw, smoother, x0):
    sys_ = classical_system(grid, gap, eta, u1, u2, worn=worn, n_quad=n_quad, source=source)
    p, iters, rel, conv = linear_solve(
        grid, sys_.Kx, sys_.Ky, sys_.rhs, rtol=rtol, max_iter=max_iter, smoother=smoother, x0=x0
    )
    result = _classical_result(rel, conv)
    if throw:
        p = raise_if_failed(p, result, "solve_classical_reynolds")
    return ClassicalSolution(pressure=p, iterations=iters, residual=rel, result=result)


def solve_classical_reynolds(
    grid: Grid,
    gap: Callable,
    eta: Float[Array, ""] | float,
    u1: Float[Array, ""] | float,
    u2: Float[Array, ""] | float,
    *,
    worn: Float[Array, "ny nx"] | None = None,
    rtol: float = 1e-10,
    max_iter: int = 100,
    n_quad: int = 3,
    source: Callable | None = None,
    throw: bool = True,
    smoother: str | AbstractSmoother = "auto",
    initial_pressure: Float[Array, "ny nx"] | None = None,
) -> ClassicalSolution:
    """Pressure of a Newtonian film, classical Reynolds equation, p = 0 on the boundary.

    **Arguments:**

    - `grid`: the :class:`~jaxwear._macro.grid.Grid` (m).
    - `gap`: a :class:`~jaxwear._macro.geometry.Gap` (or any module `gap(x, y, worn) -> h`, m).
    - `eta`: viscosity, Pa s (> 0).
    - `u1`, `u2`: velocities along +x of the workpiece (z = 0) and the segment (z = h), m/s.
    - `worn`: worn depth of the matrix per cell, `(ny, nx)`, m, or None.
    - `rtol`: relative residual tolerance of the linear solve, in (0, 1).
    - `max_iter`: most CG iterations.
    - `n_quad`: Gauss points per face for the face means of h and h^3 (static).
    - `source`: optional `s(x, y)` in m/s (right-hand side of div q = s); None for Reynolds.
    - `throw`: raise (`equinox.error_if`) when the solve fails; else only flag it.
    - `smoother`: multigrid smoother, :class:`~jaxwear._numerics.smoother.LineSmoother`
      (`"line"`), :class:`~jaxwear._numerics.smoother.PointSmoother` (`"point"`) or `"auto"`
      (point red-black Gauss-Seidel when all cells have an aspect ratio <= 3, else alternating
      line Jacobi).
    - `initial_pressure`: initial guess of CG, Pa, `(ny, nx)`, e.g. the pressure of a nearby
      gap (a warm start); None starts from 0. Not differentiated (`stop_gradient`); its values
      do not recompile.

    **Returns:** :class:`ClassicalSolution` (pressure in Pa, shape `(ny, nx)`).

    Example:

        grid = Grid.graded(-1.5e-3, 1.5e-3, -1.5e-3, 1.5e-3, h_min=0.25e-6, growth=1.05)
        sol = solve_classical_reynolds(grid, thesis_gap(), 0.02, 0.0, 2.67)
        sol.pressure.max()   # Pa
    """
    check_positive("eta", eta, "Pa s")
    check_finite("u1", u1, "m/s")
    check_finite("u2", u2, "m/s")
    check_range("rtol", rtol, 0.0, 1.0, lo_open=True, hi_open=True)
    if int(max_iter) != max_iter or max_iter < 1:
        raise ValueError(f"max_iter = {max_iter} must be a positive integer (CG iterations)")
    f64 = jnp.float64
    x0 = check_initial_pressure(grid, initial_pressure)
    return _solve(
        grid,
        gap,
        jnp.asarray(eta, f64),
        jnp.asarray(u1, f64),
        jnp.asarray(u2, f64),
        worn,
        jnp.asarray(rtol, f64),
        jnp.asarray(max_iter),
        int(n_quad),
        source,
        bool(throw),
        choose_smoother(grid, smoother),
        x0,
    )


def check_initial_pressure(grid: Grid, initial_pressure):
    """`initial_pressure` as a float64 array of the grid's shape (or None); `ValueError` naming
    it for a wrong shape or (when concrete) a value that is not finite."""
    if initial_pressure is None:
        return None
    x0 = jnp.asarray(initial_pressure, jnp.float64)
    if x0.shape != tuple(grid.shape):
        raise ValueError(
            f"initial_pressure has shape {x0.shape}; it must be the grid's cell shape "
            f"(ny, nx) = {tuple(grid.shape)}, in Pa"
        )
    check_finite("initial_pressure", x0, "Pa")
    return x0


def load(grid: Grid, pressure, *, positive_only: bool = False):
    """Load carried by the film, `sum p * cell area` (N); `positive_only` integrates p+ only
    (the thesis's convention without a cavitation model)."""
    p = jnp.maximum(pressure, 0.0) if positive_only else pressure
    return jnp.sum(p * grid.cell_area)


def peak_pressure(pressure):
    """Largest cell-centred pressure, Pa."""
    return jnp.max(pressure)

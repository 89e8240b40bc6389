"""Generalised (non-Newtonian) Reynolds equation: inexact Newton-Krylov on the finite volumes.

The unknown is the cell-centred pressure ``p`` (Pa, ``p = 0`` on the boundary). On every face the
generalised flux of :mod:`jaxwear._film` is evaluated at the Gauss points of the face
(:func:`~jaxwear._geometry.face_gaps`) with the face's pressure gradient ``(gx, gy)``
(:func:`~jaxwear._fv.face_gradients`) and averaged with the same weights as the classical solver's
face means, so a Newtonian fluid gives back the classical discrete equations exactly. The cell
residual is ``r(p) = divergence(q(p))`` (m^3/s); for a Newtonian fluid ``r(p) = A p - b`` with
``A``, ``b`` the classical system.

Solve: Newton on ``r(p) = 0``. Each step solves ``J dp = -r`` with right-preconditioned GMRES, the Jacobian
applied matrix-free (``jax.linearize`` of ``r``, the film's wall stresses differentiated
implicitly), preconditioned by one multigrid V-cycle (:func:`~jaxwear._multigrid.
multigrid_preconditioner`) built on the secant film conductance ``S = F2 - F1^2/F0`` of the current
iterate (positive on every face). The linear tolerance follows the residual (Eisenstat-Walker
``min(0.1, sqrt(||r|| / ||r_0||))``, never tighter than the final tolerance needs), and the step is globalised by a backtracking line search on ``||r||_2``
(Armijo, halving). Starting point: the classical solution with the Newtonian viscosity of the
rheology at the characteristic shear rate ``|u2 - u1| / (h_c / 2)`` (B.30's ``eta_N``), ``h_c``
the largest gap. Converged when ``||r||_2 <= rtol ||b_ref||_2`` with ``b_ref`` the Couette
divergence of that start (the classical ``b``). The film wall stresses of each iterate warm-start
the next film solve.

Gradients: implicit function theorem, ``equinox.filter_custom_vjp``: the backward pass solves
``J^T lam = p_bar`` (GMRES, same preconditioner) and pulls ``-lam`` back through ``r`` with
respect to the gap, the rheology and the velocities; the Newton iterations are never
differentiated. A solve that does not converge raises (``throw=True``, default) or is flagged.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array

from ._film import FilmQuadrature, film_state
from ._fv import conductances, divergence, face_gradients
from ._geometry import FaceGaps
from ._grid import Grid
from ._multigrid import multigrid_preconditioner
from ._reynolds import linear_solve

__all__ = ["GeneralisedSolution", "NewtonSettings", "generalised_residual", "solve_generalised"]


class NewtonSettings(eqx.Module):
    """Settings of the Newton-Krylov solve (all static).

    - `rtol`: relative residual tolerance ``||r|| <= rtol ||b_ref||`` (default 1e-10).
    - `max_newton`: most Newton steps (default 40).
    - `max_linear`: most GMRES steps per Newton step (default 200), `restart` (default 40).
    - `max_backtracks`: most step halvings of the line search (default 30).
    - `smoother`: multigrid smoother of the preconditioner, ``"line"`` or ``"point"``.
    """

    rtol: float = eqx.field(static=True, default=1e-10)
    max_newton: int = eqx.field(static=True, default=40)
    max_linear: int = eqx.field(static=True, default=200)
    restart: int = eqx.field(static=True, default=40)
    max_backtracks: int = eqx.field(static=True, default=30)
    smoother: str = eqx.field(static=True, default="line")


class GeneralisedSolution(eqx.Module):
    """Result of :func:`solve_generalised`.

    - `pressure (ny, nx)`: Pa.
    - `newton_steps`, `linear_steps` (total GMRES steps), `residual` (``||r||/||b_ref||``),
      `converged` (bool), `film_converged` (every face film solve converged).
    - `stress_x`, `stress_y`: film wall stresses ``(tau_x0, tau_y0)`` (Pa) on the x-faces
      ``(q, ny, nx+1)`` and the y-faces ``(q, ny+1, nx)`` (two tuples).
    """

    pressure: Array
    newton_steps: Array
    linear_steps: Array
    residual: Array
    converged: Array
    film_converged: Array
    stress_x: tuple[Array, Array]
    stress_y: tuple[Array, Array]


def _face_films(grid, fg: FaceGaps, rheology, u1, u2, p, quad, guess):
    grads = face_gradients(grid, p)
    q = fg.hx.shape[0]
    bx = lambda a: jnp.broadcast_to(a, (q,) + a.shape)  # noqa: E731
    gx_guess, gy_guess = (None, None) if guess is None else guess
    fx = film_state(rheology, fg.hx, bx(grads.xface_gx), bx(grads.xface_gy), u1, u2, quad,
                    gx_guess)
    fy = film_state(rheology, fg.hy, bx(grads.yface_gx), bx(grads.yface_gy), u1, u2, quad,
                    gy_guess)
    return fx, fy


def generalised_residual(grid: Grid, fg: FaceGaps, rheology, u1, u2, p, quad=FilmQuadrature(),
                         guess=None):
    """Cell residual ``divergence(q(p))`` (m^3/s, ``(ny, nx)``) of the generalised equation.

    **Returns:** ``(r, (film_x, film_y))`` with the face `FilmState`s.
    """
    fx, fy = _face_films(grid, fg, rheology, u1, u2, p, quad, guess)
    qx = fg.mean_x(fx.qx)
    qy = fg.mean_y(fy.qy)
    return divergence(grid, qx, qy), (fx, fy)


def _stresses(films):
    fx, fy = films
    return ((fx.tau_x0, fx.tau_y0), (fy.tau_x0, fy.tau_y0))


def _preconditioner(grid, fg, films, smoother):
    fx, fy = films
    Kx, Ky = conductances(grid, fg.mean_x(fx.S), fg.mean_y(fy.S))
    return multigrid_preconditioner(grid, Kx, Ky, smoother=smoother)


def _gmres(matvec, b, precond, rtol, settings, shape):
    """Right-preconditioned restarted GMRES on ``matvec x = b`` from ``x = 0``.

    Stops as soon as ``||b - A x||_2 <= rtol ||b||_2`` (checked after every Arnoldi step through
    the Givens-rotated least-squares residual, and confirmed with a true residual at the end of
    each restart cycle), or after ``settings.max_linear`` Arnoldi steps. Returns ``(x, steps)``
    with `steps` the number of Arnoldi steps (operator applications, besides one per cycle).

    (lineax's GMRES checks convergence only once per restart cycle, always runs the full
    `restart` Arnoldi steps, and tests the preconditioned residual elementwise against
    ``rtol |b|``, which with ``atol = 0`` is rarely met: it ran ~40 matvecs per counted step and
    ~1500 matvecs per Newton step where 3 to 20 suffice.)
    """
    n = b.size
    m = min(settings.restart, n)
    max_steps = settings.max_linear
    bf = b.reshape(-1)
    dtype = bf.dtype
    A = lambda v: matvec(v.reshape(shape)).reshape(-1)  # noqa: E731
    M = lambda v: precond(v.reshape(shape)).reshape(-1)  # noqa: E731
    bnorm = jnp.linalg.norm(bf)
    tol = rtol * bnorm

    def cycle(x, r, beta, total):
        V = jnp.zeros((m + 1, n), dtype).at[0].set(r / jnp.where(beta > 0, beta, 1.0))
        H = jnp.zeros((m + 1, m), dtype)
        cs = jnp.zeros((m,), dtype)
        sn = jnp.zeros((m,), dtype)
        g = jnp.zeros((m + 1,), dtype).at[0].set(beta)

        def cond(st):
            j, _, _, _, _, g, tot = st
            return (j < m) & (jnp.abs(g[j]) > tol) & (tot < max_steps)

        def body(st):
            j, V, H, cs, sn, g, tot = st
            w = A(M(V[j]))
            mask = (jnp.arange(m + 1) <= j).astype(dtype)
            h = (V @ w) * mask  # classical Gram-Schmidt, applied twice
            w = w - h @ V
            h2 = (V @ w) * mask
            w = w - h2 @ V
            h = h + h2
            hn = jnp.linalg.norm(w)
            V = V.at[j + 1].set(w / jnp.where(hn > 0, hn, 1.0))
            col = h.at[j + 1].set(hn)

            def rot(i, c):
                a, bb = c[i], c[i + 1]
                rotated = c.at[i].set(cs[i] * a + sn[i] * bb).at[i + 1].set(-sn[i] * a + cs[i] * bb)
                return jnp.where(i < j, rotated, c)

            col = jax.lax.fori_loop(0, m, rot, col)
            a, bb = col[j], col[j + 1]
            den = jnp.sqrt(a * a + bb * bb)
            safe = jnp.where(den > 0, den, 1.0)
            c_j = jnp.where(den > 0, a / safe, 1.0)
            s_j = jnp.where(den > 0, bb / safe, 0.0)
            col = col.at[j].set(den).at[j + 1].set(0.0)
            cs = cs.at[j].set(c_j)
            sn = sn.at[j].set(s_j)
            gj = g[j]
            g = g.at[j].set(c_j * gj).at[j + 1].set(-s_j * gj)
            H = H.at[:, j].set(col)
            return j + 1, V, H, cs, sn, g, tot + 1

        j, V, H, _, _, g, total = jax.lax.while_loop(cond, body, (0, V, H, cs, sn, g, total))
        act = jnp.arange(m) < j
        R = jnp.where(act[:, None] & act[None, :], H[:m, :m], jnp.eye(m, dtype=dtype))
        y = jax.scipy.linalg.solve_triangular(R, jnp.where(act, g[:m], 0.0), lower=False)
        x = x + M(y @ V[:m])
        r = bf - A(x)
        return x, r, total

    def outer_cond(st):
        _, _, beta, total, k = st
        return (beta > tol) & (total < max_steps) & (k < max_steps)

    def outer_body(st):
        x, r, beta, total, k = st
        x, r, total = cycle(x, r, beta, total)
        return x, r, jnp.linalg.norm(r), total, k + 1

    init = (jnp.zeros_like(bf), bf, bnorm, jnp.asarray(0), jnp.asarray(0))
    x, _, _, total, _ = jax.lax.while_loop(outer_cond, outer_body, init)
    return x.reshape(shape), total


def _newtonian_start(grid, fg, rheology, u1, u2, smoother):
    """Classical solution with eta_N = tau(g*)/g*, g* = |u2 - u1| / (h_c / 2)."""
    h_c = jnp.max(fg.h)
    rate = jnp.maximum(jnp.abs(u2 - u1) / (0.5 * h_c), 1e-3)
    eta = rheology.stress(rate) / rate
    kx = fg.mean_x(fg.hx**3) / (12.0 * eta)
    ky = fg.mean_y(fg.hy**3) / (12.0 * eta)
    Kx, Ky = conductances(grid, kx, ky)
    couette = 0.5 * (u1 + u2) * fg.mean_x(fg.hx)
    b = -divergence(grid, couette, jnp.zeros_like(ky))
    p, _, _, _ = linear_solve(grid, Kx, Ky, b, rtol=1e-8, max_iter=100, smoother=smoother)
    return jax.lax.stop_gradient(p), jax.lax.stop_gradient(b)


def _newton(grid, fg, rheology, u1, u2, quad, settings: NewtonSettings):
    shape = grid.shape
    p0, b = _newtonian_start(grid, fg, rheology, u1, u2, settings.smoother)
    bnorm = jnp.linalg.norm(b)
    bnorm = jnp.where(bnorm > 0, bnorm, 1.0)

    def res(p, guess):
        r, films = generalised_residual(grid, fg, rheology, u1, u2, p, quad, guess)
        return r, films

    r0, films0 = res(p0, None)
    n0 = jnp.linalg.norm(r0)

    def cond(st):
        k, _, _, nr, _, _, ok = st
        return (k < settings.max_newton) & (nr > settings.rtol * bnorm) & ok

    def body(st):
        k, p, r, nr, guess, nlin, _ = st
        def r_fun(q):
            r_q, films_q = res(q, guess)
            return r_q, (_stresses(films_q), films_q[0].S, films_q[1].S)

        _, jvp, (guess, Sx, Sy) = jax.linearize(r_fun, p, has_aux=True)
        Kx, Ky = conductances(grid, fg.mean_x(Sx), fg.mean_y(Sy))
        precond = multigrid_preconditioner(grid, Kx, Ky, smoother=settings.smoother)
        # Forcing term: loose while far (superlinear Newton), never tighter than needed to
        # reach the final tolerance from here.
        eta_k = jnp.clip(jnp.sqrt(nr / n0), 0.5 * settings.rtol * bnorm / nr, 0.1)
        eta_k = jnp.clip(eta_k, 1e-12, 0.1)
        dp, steps = _gmres(jvp, -r, precond, eta_k, settings, shape)
        dp = jnp.where(jnp.isfinite(dp), dp, 0.0)

        def ls_cond(ls):
            j, t, _, _, _, ok = ls
            return (j < settings.max_backtracks) & ~ok

        def ls_body(ls):
            j, t, _, _, _, _ = ls
            p_try = p + t * dp
            r_try, films_try = res(p_try, guess)
            n_try = jnp.linalg.norm(r_try)
            ok = jnp.isfinite(n_try) & (n_try <= (1.0 - 1e-4 * t) * nr)
            return j + 1, jnp.where(ok, t, 0.5 * t), p_try, r_try, n_try, ok

        _, _, p_new, r_new, n_new, ok = jax.lax.while_loop(
            ls_cond, ls_body, (0, jnp.asarray(1.0), p, r, nr, jnp.asarray(False))
        )
        return k + 1, p_new, r_new, n_new, guess, nlin + steps, ok

    init = (jnp.asarray(0), p0, r0, n0, _stresses(films0), jnp.asarray(0), jnp.isfinite(n0))
    k, p, r, nr, guess, nlin, ok = jax.lax.while_loop(cond, body, init)
    _, films = res(p, guess)
    rel = nr / bnorm
    converged = jnp.isfinite(rel) & (rel <= settings.rtol)
    film_ok = jnp.all(films[0].converged) & jnp.all(films[1].converged)
    return p, k, nlin, rel, converged, film_ok, _stresses(films)


@eqx.filter_jit
def _solve_jit(diff, grid, quad, settings):
    return _solve(diff, grid, quad, settings)


@eqx.filter_custom_vjp
def _solve(diff, grid, quad, settings):
    fg, rheology, u1, u2 = diff
    return _newton(grid, fg, rheology, u1, u2, quad, settings)


@_solve.def_fwd
def _solve_fwd(perturbed, diff, grid, quad, settings):
    del perturbed
    out = _solve(diff, grid, quad, settings)
    return out, (out[0], out[6])


@_solve.def_bwd
def _solve_bwd(residuals, grad_obj, perturbed, diff, grid, quad, settings):
    del perturbed
    p, stresses = residuals
    p_bar = grad_obj[0]
    if p_bar is None:
        return jax.tree_util.tree_map(lambda _: None, diff)
    fg, rheology, u1, u2 = diff

    def r_of(d, q):
        fg_, rh_, u1_, u2_ = d
        return generalised_residual(grid, fg_, rh_, u1_, u2_, q, quad, stresses)[0]

    _, vjp_p = jax.vjp(lambda q: r_of(diff, q), p)
    films = _face_films(grid, fg, rheology, u1, u2, p, quad, stresses)
    precond = _preconditioner(grid, fg, films, settings.smoother)
    lam, _ = _gmres(lambda v: vjp_p(v)[0], p_bar, precond, 1e-10, settings, grid.shape)
    diff_arrays, diff_static = eqx.partition(diff, eqx.is_inexact_array)
    _, vjp_d = jax.vjp(lambda da: r_of(eqx.combine(da, diff_static), p), diff_arrays)
    (g,) = vjp_d(-lam)
    return g


def solve_generalised(
    grid: Grid,
    fg: FaceGaps,
    rheology: Any,
    u1,
    u2,
    *,
    quadrature: FilmQuadrature = FilmQuadrature(),
    settings: NewtonSettings = NewtonSettings(),
    throw: bool = True,
) -> GeneralisedSolution:
    """Solve the generalised Reynolds equation on `grid` with face gaps `fg` (see module notes).

    **Arguments:** `grid`; `fg` (:class:`~jaxwear._geometry.FaceGaps`, m); `rheology`;
    `u1`, `u2` (m/s); `quadrature` across the film; `settings`; `throw` (raise on failure).

    **Returns:** :class:`GeneralisedSolution`.
    """
    u1 = jnp.asarray(u1, jnp.float64)
    u2 = jnp.asarray(u2, jnp.float64)
    p, k, nlin, rel, conv, film_ok, stresses = _solve_jit((fg, rheology, u1, u2), grid,
                                                          quadrature, settings)
    ok = conv & film_ok
    if throw:
        p = eqx.error_if(
            p, ~ok,
            "generalised Reynolds solve did not converge (Newton residual above rtol, a film "
            "stress solve failed, or NaN); pass throw=False to inspect the flags",
        )
    return GeneralisedSolution(p, k, nlin, rel, conv, film_ok, stresses[0], stresses[1])

"""Generalised (non-Newtonian) Reynolds equation: inexact Newton-Krylov on the finite volumes.

The unknown is the cell-centred pressure ``p`` (Pa, ``p = 0`` on the boundary). On every face the
generalised flux of :mod:`jaxwear._macro.film` is evaluated at the Gauss points of the face
(:func:`~jaxwear._macro.geometry.face_gaps`) with the face's pressure gradient ``(gx, gy)``
(:func:`~jaxwear._macro.finite_volume.face_gradients`) and averaged with the same weights as the classical solver's
face means, so a Newtonian fluid gives back the classical discrete equations exactly. The cell
residual is ``r(p) = divergence(q(p))`` (m^3/s); for a Newtonian fluid ``r(p) = A p - b`` with
``A``, ``b`` the classical system.

Solve: Newton on ``r(p) = 0``. Each step solves ``J dp = -r`` with right-preconditioned GMRES. The
flux of a face depends on ``p`` only through that face's gradient ``(gx, gy)``, a linear function
of ``p``, so the Jacobian is a stencil: the face means of ``dq_n/dgx``, ``dq_n/dgy`` (forward
derivatives through the film's wall-stress solve, implicit) applied to the face gradients of the
direction (:func:`_face_tangents`, :func:`_jacobian`). The face films are evaluated in chunks of
~65 000 face points (``lax.map`` over ``jax.checkpoint``), so memory does not grow with a record of
the film solves. GMRES is preconditioned by one multigrid V-cycle
(:func:`~jaxwear._numerics.multigrid.multigrid_preconditioner`) built on the normal part of that stencil,
the tangent conductances ``-dq_x/dg_x`` and ``-dq_y/dg_y`` of the current iterate
(:func:`_tangent_preconditioner`). The linear tolerance follows the residual (Eisenstat-Walker
``min(0.1, sqrt(||r|| / ||r_0||))``, never tighter than the final tolerance needs), and the step is
globalised by a backtracking line search on ``||r||_2`` (Armijo, halving). Starting point
(`NewtonSettings.start`): by default one Newton step from ``p = 0``, i.e. the classical solve with
the conductances of the film linearised about pure Couette flow at every face point (tangent
viscosity along the sliding direction, secant across it; :func:`_couette_start`); ``"b30"`` gives
the former start, the classical solution with the single viscosity of the rheology at ``|u2 - u1| /
(h_c / 2)`` (B.30's ``eta_N``), ``h_c`` the largest gap, which starts a shear-thinning yield-stress
film far above its solution. Converged when ``||r||_2 <= rtol ||b_ref||_2`` with ``b_ref`` the
Couette divergence (the classical ``b``, the same for both starts). The film wall stresses of the
accepted line-search trial warm-start the next film solve. Newton stops, flagged, after `max_stall`
consecutive steps that do not halve the residual, or when a line search fails.

Gradients: implicit function theorem, ``equinox.filter_custom_vjp``: the backward pass solves ``J^T
lam = p_bar`` (GMRES on the transposed stencil, same preconditioner) and pulls ``-lam`` back
through ``r`` with respect to the gap, the rheology and the velocities; the Newton iterations are
never differentiated. A solve that does not converge raises (``throw=True``, default) or is
flagged.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array

from ..film import FilmQuadrature, film_state
from ..finite_volume import conductances, divergence, face_gradients
from ..geometry import FaceGaps
from ..grid import Grid
from ..._numerics.multigrid import multigrid_preconditioner
from .classical import check_initial_pressure, linear_solve

__all__ = ["GeneralisedSolution", "NewtonSettings", "generalised_residual", "solve_generalised"]


class NewtonSettings(eqx.Module):
    """Settings of the Newton-Krylov solve (all static).

    - `rtol`: relative residual tolerance ``||r|| <= rtol ||b_ref||`` (default 1e-10).
    - `max_newton`: most Newton steps (default 40).
    - `max_linear`: most GMRES steps per Newton step (default 200), `restart` (default 40).
    - `max_backtracks`: most step halvings of the line search (default 30).
    - `smoother`: multigrid smoother of the preconditioner, ``"line"`` or ``"point"``.
    - `start`: starting pressure, ``"couette"`` (default: one Newton step from ``p = 0``, the
      film linearised about pure Couette flow at every face point, see :func:`_couette_start`)
      or ``"b30"`` (the classical solution with B.30's single viscosity ``eta_N``,
      :func:`_newtonian_start`).
    - `max_stall`: stop (not converged, flagged) once this many consecutive Newton steps have
      failed to halve the residual (default 8): a solve that creeps is reported quickly instead
      of running out its `max_newton` steps of line searches.
    """

    rtol: float = eqx.field(static=True, default=1e-10)
    max_newton: int = eqx.field(static=True, default=40)
    max_linear: int = eqx.field(static=True, default=200)
    restart: int = eqx.field(static=True, default=40)
    max_backtracks: int = eqx.field(static=True, default=30)
    smoother: str = eqx.field(static=True, default="line")
    start: str = eqx.field(static=True, default="couette")
    max_stall: int = eqx.field(static=True, default=8)

    def __check_init__(self):
        if self.start not in ("couette", "b30"):
            raise ValueError(f"NewtonSettings.start = {self.start!r}; valid: 'couette', 'b30'")
        if not 0.0 < self.rtol < 1.0:
            raise ValueError(f"NewtonSettings.rtol = {self.rtol} must lie in (0, 1)")
        for name in ("max_newton", "max_linear", "restart", "max_stall"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ValueError(f"NewtonSettings.{name} = {v} must be a positive integer")
        if int(self.max_backtracks) != self.max_backtracks or self.max_backtracks < 0:
            raise ValueError(
                f"NewtonSettings.max_backtracks = {self.max_backtracks} must be an integer >= 0")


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


# Face films are evaluated in chunks of about this many face points (rows of x-faces, columns of
# y-faces; `lax.map` over `jax.checkpoint`), so that neither the Newton iteration nor the
# backward pass holds the film's quadrature-node arrays of a whole large grid at once.
_CHUNK_POINTS = 1 << 16


def _map_faces(fn, arrays, axis):
    """``fn(*arrays)`` for a pointwise `fn` of face arrays ``(q, a, b)``, evaluated chunk by
    chunk along `axis` (1 or 2) when the arrays hold more than ``_CHUNK_POINTS`` points."""
    shape = arrays[0].shape
    n = shape[axis]
    total = 1
    for d in shape:
        total *= d
    chunks = min(n, -(-total // _CHUNK_POINTS))
    if chunks <= 1:
        return fn(*arrays)
    rows = -(-n // chunks)
    chunks = -(-n // rows)
    pad = rows * chunks - n

    def split(a):
        a = jnp.moveaxis(a, axis, 0)
        if pad:  # repeat the last row: valid inputs, dropped after the map
            a = jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)], axis=0)
        return a.reshape((chunks, rows) + a.shape[1:])

    def merge(o):
        o = o.reshape((chunks * rows,) + o.shape[2:])[:n]
        return jnp.moveaxis(o, 0, axis)

    out = jax.lax.map(jax.checkpoint(lambda xs: fn(*xs)), [split(a) for a in arrays])
    return jax.tree_util.tree_map(merge, out)


def _face_inputs(grid, fg: FaceGaps, p, guess):
    grads = face_gradients(grid, p)
    q = fg.hx.shape[0]
    bx = lambda a: jnp.broadcast_to(a, (q,) + a.shape)  # noqa: E731
    gx_guess, gy_guess = ((), ()) if guess is None else (tuple(guess[0]), tuple(guess[1]))
    x_in = (fg.hx, bx(grads.xface_gx), bx(grads.xface_gy)) + gx_guess
    y_in = (fg.hy, bx(grads.yface_gx), bx(grads.yface_gy)) + gy_guess
    return x_in, y_in


def _face_films(grid, fg: FaceGaps, rheology, u1, u2, p, quad, guess):
    def film(h, gx, gy, *g):
        return film_state(rheology, h, gx, gy, u1, u2, quad, g if g else None)

    x_in, y_in = _face_inputs(grid, fg, p, guess)
    return _map_faces(film, x_in, 1), _map_faces(film, y_in, 2)


def _face_tangents(grid, fg: FaceGaps, rheology, u1, u2, p, quad, guess):
    """Face films at `p` and the face means of the derivatives of the normal flux with respect
    to the face's pressure gradient: ``((dqx/dgx, dqx/dgy) on x-faces, (dqy/dgx, dqy/dgy) on
    y-faces)``, m^3/(Pa s). The flux of a face depends on ``p`` only through that face's
    ``(gx, gy)``, a linear function of ``p``, so these coefficients are the exact Jacobian
    (:func:`_jacobian`): a stencil, with no `jax.linearize` record of the film solves."""

    def tangents(normal):
        def fn(h, gx, gy, *g):
            one = jnp.ones_like(gx)
            st, d_gx = jax.jvp(lambda a: film_state(rheology, h, a, gy, u1, u2, quad,
                                                    g if g else None), (gx,), (one,))
            warm = (st.tau_x0, st.tau_y0)
            _, d_gy = jax.jvp(lambda b: film_state(rheology, h, gx, b, u1, u2, quad, warm),
                              (gy,), (one,))
            return st, getattr(d_gx, normal), getattr(d_gy, normal)

        return fn

    x_in, y_in = _face_inputs(grid, fg, p, guess)
    fx, axx, axy = _map_faces(tangents("qx"), x_in, 1)
    fy, ayx, ayy = _map_faces(tangents("qy"), y_in, 2)
    return (fx, fy), (fg.mean_x(axx), fg.mean_x(axy)), (fg.mean_y(ayx), fg.mean_y(ayy))


def _jacobian(grid, tx, ty):
    """``J v`` of the generalised residual from the face tangents of :func:`_face_tangents`."""

    def apply(v):
        g = face_gradients(grid, v)
        return divergence(grid, tx[0] * g.xface_gx + tx[1] * g.xface_gy,
                          ty[0] * g.yface_gx + ty[1] * g.yface_gy)

    return apply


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


def _films_ok(films):
    return jnp.all(films[0].converged) & jnp.all(films[1].converged)


def _tangent_conductances(grid, tx, ty):
    """Face conductances (m^3/(Pa s)) of the normal part of the Jacobian stencil:
    conductivities ``-dq_x/dg_x`` on the x-faces and ``-dq_y/dg_y`` on the y-faces (positive for
    a monotone flow curve; floored at 1e-30 m^3/(Pa s))."""
    return conductances(grid, jnp.maximum(-tx[0], 1e-30), jnp.maximum(-ty[1], 1e-30))


def _tangent_preconditioner(grid, tx, ty, smoother):
    """Multigrid V-cycle on :func:`_tangent_conductances`. Measured against the former secant
    conductance ``S``: 13-15 instead of 19-22 GMRES steps on the slurry's 32^2-64^2 solves, 72
    instead of 1173 on the yield-stress corner of the stress sweep (tau_y = 500 Pa, n = 0.2,
    graded 64^2)."""
    Kx, Ky = _tangent_conductances(grid, tx, ty)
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


def _couette_start(grid, fg, rheology, u1, u2, smoother):
    """One Newton step from ``p = 0``: the film linearised about pure Couette flow.

    At ``p = 0`` every film is in simple shear at ``g_c = |u2 - u1| / h`` and carries the Couette
    flux ``h (u1 + u2) / 2`` whatever the fluid. A small pressure gradient along the sliding
    direction changes the shear rate to first order and meets the tangent viscosity
    ``eta_t = dtau/dg (g_c)``; one across it only turns the stress and meets the secant viscosity
    ``eta_s = tau(g_c) / g_c``. So the exact Jacobian of the flux at ``p = 0`` is
    ``dq_x/dg_x = -h^3 / (12 eta_t)``, ``dq_y/dg_y = -h^3 / (12 eta_s)`` point by point, and the
    start is the classical solve with those conductances (for a Newtonian fluid: the classical
    solution). B.30's single secant ``eta_N`` overestimates the pressure of a shear-thinning,
    yield-stress film by ``eta_s / eta_t`` (~55x for n = 0.2, tau_y = 500 Pa), and Newton then
    creeps down the ``q ~ g^(1/n)`` flux law from far above.
    """
    du = jnp.abs(u2 - u1)

    def rate(h):
        return jnp.maximum(du / h, 1e-3)

    def tangent(h):
        g = rate(h)
        return jax.jvp(rheology.stress, (g,), (jnp.ones_like(g),))[1]

    def secant(h):
        g = rate(h)
        return rheology.stress(g) / g

    kx = fg.mean_x(fg.hx**3 / (12.0 * tangent(fg.hx)))
    ky = fg.mean_y(fg.hy**3 / (12.0 * secant(fg.hy)))
    Kx, Ky = conductances(grid, kx, ky)
    couette = 0.5 * (u1 + u2) * fg.mean_x(fg.hx)
    b = -divergence(grid, couette, jnp.zeros_like(ky))
    p, _, _, _ = linear_solve(grid, Kx, Ky, b, rtol=1e-8, max_iter=100, smoother=smoother)
    return jax.lax.stop_gradient(p), jax.lax.stop_gradient(b)


def _couette_rhs(grid, fg, u1, u2):
    """Couette divergence ``b_ref`` (m^3/s): minus the divergence of ``(u1 + u2)/2 mean_f(h)``."""
    couette = 0.5 * (u1 + u2) * fg.mean_x(fg.hx)
    return -divergence(grid, couette, jnp.zeros(fg.hy.shape[1:], couette.dtype))


def _newton(grid, fg, rheology, u1, u2, quad, settings: NewtonSettings, p_init=None):
    shape = grid.shape
    if p_init is None:
        start = _couette_start if settings.start == "couette" else _newtonian_start
        p0, b = start(grid, fg, rheology, u1, u2, settings.smoother)
    else:  # warm start: Newton from the given pressure, same reference norm
        p0 = jax.lax.stop_gradient(p_init)
        b = jax.lax.stop_gradient(_couette_rhs(grid, fg, u1, u2))
    bnorm = jnp.linalg.norm(b)
    bnorm = jnp.where(bnorm > 0, bnorm, 1.0)

    def res(p, guess):
        r, films = generalised_residual(grid, fg, rheology, u1, u2, p, quad, guess)
        return r, films

    r0, films0 = res(p0, None)
    n0 = jnp.linalg.norm(r0)

    def cond(st):
        k, _, _, nr, _, _, ok, _, stall, _ = st
        return ((k < settings.max_newton) & (nr > settings.rtol * bnorm) & ok
                & (stall < settings.max_stall))

    def body(st):
        k, p, r, nr, guess, nlin, _, n_mark, stall, film_ok = st

        films_p, tx, ty = _face_tangents(grid, fg, rheology, u1, u2, p, quad, guess)
        guess = _stresses(films_p)
        jvp = _jacobian(grid, tx, ty)
        precond = _tangent_preconditioner(grid, tx, ty, settings.smoother)
        # Forcing term: loose while far (superlinear Newton), never tighter than needed to
        # reach the final tolerance from here.
        # From a warm start the residual is already small against ||b_ref||, and the forcing
        # follows the relative residual itself (quadratic Newton: a small change of the gap
        # converges in one or two steps instead of creeping at sqrt(||r|| / ||r_0||) = 1).
        loose = jnp.sqrt(nr / n0) if p_init is None else nr / bnorm
        eta_k = jnp.clip(loose, 0.5 * settings.rtol * bnorm / nr, 0.1)
        eta_k = jnp.clip(eta_k, 1e-12, 0.1)
        dp, steps = _gmres(jvp, -r, precond, eta_k, settings, shape)
        dp = jnp.where(jnp.isfinite(dp), dp, 0.0)

        # Backtracking line search; the accepted trial's film wall stresses are carried out
        # and warm-start the next step's film solve (already converged there: no film steps).
        def ls_cond(ls):
            j, t, _, _, _, _, _, ok = ls
            return (j <= settings.max_backtracks) & ~ok

        def ls_body(ls):
            j, t, _, _, _, _, _, _ = ls
            p_try = p + t * dp
            r_try, films_try = res(p_try, guess)
            n_try = jnp.linalg.norm(r_try)
            ok = jnp.isfinite(n_try) & (n_try <= (1.0 - 1e-4 * t) * nr)
            return (j + 1, jnp.where(ok, t, 0.5 * t), p_try, r_try, n_try, _stresses(films_try),
                    _films_ok(films_try), ok)

        _, _, p_new, r_new, n_new, guess_new, fok_new, ok = jax.lax.while_loop(
            ls_cond, ls_body, (0, jnp.asarray(1.0), p, r, nr, guess, film_ok, jnp.asarray(False))
        )
        # A failed line search keeps the last iterate (its residual is what is reported).
        p_new = jnp.where(ok, p_new, p)
        r_new = jnp.where(ok, r_new, r)
        n_new = jnp.where(ok, n_new, nr)
        guess_new = jax.tree_util.tree_map(lambda a, b_: jnp.where(ok, a, b_), guess_new, guess)
        fok_new = jnp.where(ok, fok_new, film_ok)
        halved = n_new <= 0.5 * n_mark
        n_mark = jnp.where(halved, n_new, n_mark)
        stall = jnp.where(halved, 0, stall + 1)
        return k + 1, p_new, r_new, n_new, guess_new, nlin + steps, ok, n_mark, stall, fok_new

    # The loop carries the accepted iterate's film wall stresses and film flags, so the final
    # iterate needs no further film solve.
    init = (jnp.asarray(0), p0, r0, n0, _stresses(films0), jnp.asarray(0), jnp.isfinite(n0), n0,
            jnp.asarray(0), _films_ok(films0))
    k, p, r, nr, stresses, nlin, ok, _, _, film_ok = jax.lax.while_loop(cond, body, init)
    rel = nr / bnorm
    converged = jnp.isfinite(rel) & (rel <= settings.rtol)
    return p, k, nlin, rel, converged, film_ok, stresses


@eqx.filter_jit
def _solve_jit(diff, grid, quad, settings, p_init):
    return _solve(diff, grid, quad, settings, p_init)


@eqx.filter_custom_vjp
def _solve(diff, grid, quad, settings, p_init):
    fg, rheology, u1, u2 = diff
    return _newton(grid, fg, rheology, u1, u2, quad, settings, p_init)


@_solve.def_fwd
def _solve_fwd(perturbed, diff, grid, quad, settings, p_init):
    del perturbed
    out = _solve(diff, grid, quad, settings, p_init)
    return out, (out[0], out[6])


@_solve.def_bwd
def _solve_bwd(residuals, grad_obj, perturbed, diff, grid, quad, settings, p_init):
    del perturbed, p_init
    p, stresses = residuals
    p_bar = grad_obj[0]
    if p_bar is None:
        return jax.tree_util.tree_map(lambda _: None, diff)
    fg, rheology, u1, u2 = diff

    def r_of(d, q):
        fg_, rh_, u1_, u2_ = d
        return generalised_residual(grid, fg_, rh_, u1_, u2_, q, quad, stresses)[0]

    films, tx, ty = _face_tangents(grid, fg, rheology, u1, u2, p, quad, stresses)
    del films
    jac_t = jax.linear_transpose(_jacobian(grid, tx, ty), p)
    precond = _tangent_preconditioner(grid, tx, ty, settings.smoother)
    lam, _ = _gmres(lambda v: jac_t(v)[0], p_bar, precond, 1e-10, settings, grid.shape)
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
    initial_pressure=None,
) -> GeneralisedSolution:
    """Solve the generalised Reynolds equation on `grid` with face gaps `fg` (see module notes).

    **Arguments:** `grid`; `fg` (:class:`~jaxwear._macro.geometry.FaceGaps`, m); `rheology`;
    `u1`, `u2` (m/s); `quadrature` across the film; `settings`; `throw` (raise on failure);
    `initial_pressure` (Pa, ``(ny, nx)``, or None): Newton starts from it instead of
    ``settings.start`` (a warm start, e.g. the pressure of a slightly different gap); not
    differentiated (``stop_gradient``), and changing its values does not recompile.

    **Returns:** :class:`GeneralisedSolution`.
    """
    u1 = jnp.asarray(u1, jnp.float64)
    u2 = jnp.asarray(u2, jnp.float64)
    p_init = check_initial_pressure(grid, initial_pressure)
    if p_init is not None:
        p_init = jax.lax.stop_gradient(p_init)
    p, k, nlin, rel, conv, film_ok, stresses = _solve_jit((fg, rheology, u1, u2), grid,
                                                          quadrature, settings, p_init)
    ok = conv & film_ok
    if throw:
        p = eqx.error_if(
            p, ~ok,
            "generalised Reynolds solve did not converge (Newton residual above rtol, a film "
            "stress solve failed, or NaN); pass throw=False to inspect the flags",
        )
    return GeneralisedSolution(p, k, nlin, rel, conv, film_ok, stresses[0], stresses[1])

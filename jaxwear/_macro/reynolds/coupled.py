"""The generalised Reynolds Newton iteration with the film's closed-form blocks, in one loop.

Two film couplings of :class:`~jaxwear._macro.reynolds.generalised.NewtonSettings` (``films``),
besides the default ``"nested"`` of :mod:`~jaxwear._macro.reynolds.generalised`:

- ``"closed"``: as ``"nested"``, the face films are solved to their tolerance at every trial
  pressure (pointwise Newton from the stresses predicted to first order along the step), but the
  flux tangents of the Jacobian stencil come in closed form from the solved film's nodes
  (:func:`~jaxwear._macro.film.film_blocks`, :func:`~jaxwear._macro.film.condense`:
  ``T = dq/dg - dq/da (dr/da)^-1 dr/dg``) with the accepted trial, instead of a
  ``jax.linearize`` of a further film solve at the start of every step.
- ``"joint"``: the face wall stresses ``a`` are unknowns of the outer Newton iteration beside the
  pressure (no film solve at all). At every face point the no-slip residual ``R(a, g)`` and the
  flux ``q(a, g)`` are linearised in closed form; the 2x2 blocks eliminate ``da = -A^-1 (R + B
  dg)`` point by point, so the pressure step solves the same stencil ``J dp = -(r + div e)``
  (``e = -C A^-1 R`` the flux change that converges the films at fixed gradient), and the trial
  is ``(p + t dp, a + t da)``. Line search: Armijo on the joint merit ``M = (||r||^2 + ||b_ref||^2
  mean(|R| / scale)^2)^(1/2)`` (the Newton direction of the joint system descends any weighted
  sum of squares of its residuals). Converged when ``||r|| <= rtol ||b_ref||`` and every face
  point's relative no-slip residual is at most ``min(rtol, max(1e3 film_rtol, 1e-9))``. One film
  evaluation (fluidity and its derivative at the nodes) per trial.

Both run one ``while`` loop whose every pass evaluates the films once at a trial: the start is
the first trial (step 0), a rejected trial halves the step, an accepted one computes the next
direction (GMRES on the stencil under ``lax.cond``, skipped on rejected trials and at
convergence). The compiled program holds one film program and one Krylov solve (the nested path:
three film programs, the start residual, the tangents, the line search). The pressure is the
same solution of the same discrete equations within the tolerances; the gradients are those of
the nested path (implicit, through `film_state`, :func:`~jaxwear._macro.reynolds.generalised.
_solve_bwd`).
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from ..._numerics.newton import ARMIJO, stall_update
from ..._numerics.results import RESULTS, first_failure
from ..film import _initial_guess, condense, film_blocks
from ..film_inverse import film_rheology
from ..finite_volume import couette_rhs, divergence, face_gradients
from .flux import _face_inputs, _map_faces, jacobian_stencil, tangent_preconditioner

__all__ = ["coupled_newton"]


class _State(eqx.Module):
    evals: Int[Array, ""]  # film evaluations (trials) so far
    k: Int[Array, ""]  # Newton steps taken (accepted trials after the start)
    p: Float[Array, "ny nx"]  # accepted iterate, Pa
    a: Any  # its face wall stresses ((x-faces), (y-faces)), Pa
    r: Float[Array, "ny nx"]  # its mass residual, m^3/s
    nr: Float[Array, ""]  # ||r||
    merit: Float[Array, ""]  # joint merit, m^3/s
    merit0: Float[Array, ""]  # merit of the start
    film_max: Float[Array, ""]  # largest relative no-slip residual of its face points
    dp: Float[Array, "ny nx"]  # direction
    da: Any
    t: Float[Array, ""]  # next trial step
    trials: Int[Array, ""]  # trials of the current line search
    linear_steps: Int[Array, ""]
    done: Bool[Array, ""]
    failed: Bool[Array, ""]  # a line search ran out of trials (or the start was not finite)
    mark: Float[Array, ""]
    stall: Int[Array, ""]


def _broadcast(a, q):
    return jnp.broadcast_to(a, (q,) + a.shape)


def coupled_newton(grid, fg, rheology, u1, u2, quad, settings, start):
    """Newton iteration of the ``"closed"`` and ``"joint"`` film couplings (module notes).

    **Returns:** ``(pressure, newton_steps, linear_steps, residual, result, stress_x,
    stress_y, film_evaluations)``."""
    joint = settings.films == "joint"
    nq = fg.hx.shape[0]
    film_tol = min(settings.rtol, max(1e3 * quad.rtol, 1e-9))
    p0 = jax.lax.stop_gradient(start.pressure(grid, fg, rheology, u1, u2, settings.smoother))
    b = jax.lax.stop_gradient(couette_rhs(grid, fg, u1, u2))
    bnorm = jnp.linalg.norm(b)
    bnorm = jnp.where(bnorm > 0, bnorm, 1.0)
    krylov = settings.krylov
    du = u2 - u1

    # The rheology as the films evaluate it (the tabulated inverse of a Papanastasiou law),
    # built once here: inside the loop XLA rebuilds it at every trial (~1/8 of a film
    # evaluation on 48^2).
    table = film_rheology(rheology, quad.table_points)
    # Start of the wall stresses: the superposition guess at the start's face gradients.
    g0 = face_gradients(grid, p0)
    a0 = (
        _initial_guess(table, fg.hx, _broadcast(g0.xface_gx, nq), _broadcast(g0.xface_gy, nq), du),
        _initial_guess(table, fg.hy, _broadcast(g0.yface_gx, nq), _broadcast(g0.yface_gy, nq), du),
    )

    def point(h, gx, gy, ax, ay):
        a, bl = film_blocks(table, h, gx, gy, u1, u2, (ax, ay), quad, solve=not joint,
                            compact=settings.compact_films)
        T, e, s, AB = condense(bl)
        rel = bl.relative_residual
        return a, rel, bl.q, T, e, s, AB

    def films(p, a):
        x_in, y_in = _face_inputs(grid, fg, p, a)
        ox, oy = _map_faces(point, x_in, y_in)
        a_new = (ox[0], oy[0])
        rel2 = jnp.concatenate([ox[1].reshape(-1), oy[1].reshape(-1)])
        r = divergence(grid, fg.mean_x(ox[2][0]), fg.mean_y(oy[2][1]))
        tx = (fg.mean_x(ox[3][0][0]), fg.mean_x(ox[3][0][1]))
        ty = (fg.mean_y(oy[3][1][0]), fg.mean_y(oy[3][1][1]))
        corr = divergence(grid, fg.mean_x(ox[4][0]), fg.mean_y(oy[4][1]))
        cond_x = (ox[5], ox[6])
        cond_y = (oy[5], oy[6])
        return a_new, rel2, r, tx, ty, corr, cond_x, cond_y

    def stress_step(cond_, gx, gy):
        (s, AB) = cond_
        gx, gy = _broadcast(gx, nq), _broadcast(gy, nq)
        return (
            -(s[0] + AB[0][0] * gx + AB[0][1] * gy),
            -(s[1] + AB[1][0] * gx + AB[1][1] * gy),
        )

    def cond(st: _State):
        return (
            ~st.done
            & ~st.failed
            & (st.k < settings.max_newton)
            & (st.stall < settings.max_stall)
        )

    def body(st: _State):
        first = st.evals == 0
        p_t = st.p + st.t * st.dp
        a_t = jax.tree_util.tree_map(lambda a, d: a + st.t * d, st.a, st.da)
        a_new, rel, r, tx, ty, corr, cond_x, cond_y = films(p_t, a_t)
        nr = jnp.linalg.norm(r)
        film_rms2 = jnp.mean(rel**2)
        merit = jnp.sqrt(nr**2 + bnorm**2 * film_rms2) if joint else nr
        film_max = jnp.max(rel)
        finite = jnp.isfinite(merit)
        good = finite & (first | (merit <= (1.0 - ARMIJO * st.t) * st.merit))
        conv = good & (nr <= settings.rtol * bnorm) & (film_max <= film_tol)
        merit0 = jnp.where(first, merit, st.merit0)

        def direction(_):
            eta = jnp.clip(
                start.forcing(merit, merit0, bnorm), 0.5 * settings.rtol * bnorm / merit, 0.1
            )
            eta = jnp.clip(eta, 1e-12, 0.1)
            jvp = jacobian_stencil(grid, tx, ty)
            precond = tangent_preconditioner(grid, tx, ty, settings.smoother)
            rhs = -(r + corr) if joint else -r
            lin = krylov.solve(jvp, rhs, precond, eta)
            dp = jnp.where(jnp.isfinite(lin.x), lin.x, 0.0)
            g = face_gradients(grid, dp)
            da = (
                stress_step(cond_x, g.xface_gx, g.xface_gy),
                stress_step(cond_y, g.yface_gx, g.yface_gy),
            )
            if not joint:  # solved films: only the first-order motion along the step
                da = jax.tree_util.tree_map(lambda d, c: d + c, da, (cond_x[0], cond_y[0]))
            return dp, da, lin.steps

        def none(_):
            zero_a = jax.tree_util.tree_map(jnp.zeros_like, st.da)
            return jnp.zeros_like(st.dp), zero_a, jnp.asarray(0, st.linear_steps.dtype)

        dp, da, nlin = jax.lax.cond(good & ~conv, direction, none, None)
        mark, stall = stall_update(merit, st.mark, st.stall)
        mark = jnp.where(first, merit, mark)
        stall = jnp.where(first, 0, stall)
        keep = lambda new, old: jax.tree_util.tree_map(  # noqa: E731
            lambda x, y: jnp.where(good, x, y), new, old
        )
        trials = jnp.where(good, 0, st.trials + 1)
        return _State(
            evals=st.evals + 1,
            k=st.k + jnp.where(good & ~first, 1, 0),
            p=keep(p_t, st.p),
            a=keep(a_new, st.a),
            r=keep(r, st.r),
            nr=keep(nr, st.nr),
            merit=keep(merit, st.merit),
            merit0=merit0,
            film_max=keep(film_max, st.film_max),
            dp=keep(dp, st.dp),
            da=keep(da, st.da),
            t=jnp.where(good, 1.0, 0.5 * st.t),
            trials=trials,
            linear_steps=st.linear_steps + nlin,
            done=conv,
            failed=(first & ~finite) | (trials > settings.max_backtracks),
            mark=keep(mark, st.mark),
            stall=keep(stall, st.stall),
        )

    zero_a = jax.tree_util.tree_map(jnp.zeros_like, a0)
    inf = jnp.asarray(jnp.inf, p0.dtype)
    init = _State(
        evals=jnp.asarray(0),
        k=jnp.asarray(0),
        p=p0,
        a=a0,
        r=jnp.zeros_like(p0),
        nr=inf,
        merit=inf,
        merit0=inf,
        film_max=inf,
        dp=jnp.zeros_like(p0),
        da=zero_a,
        t=jnp.asarray(0.0, p0.dtype),
        trials=jnp.asarray(0),
        linear_steps=jnp.asarray(0),
        done=jnp.asarray(False),
        failed=jnp.asarray(False),
        mark=inf,
        stall=jnp.asarray(0),
    )
    st = jax.lax.while_loop(cond, body, init)
    rel = st.nr / bnorm
    finite = jnp.isfinite(rel) & jnp.all(jnp.isfinite(st.p))
    film_ok = st.film_max <= max(1e3 * quad.rtol, 1e-9)
    converged = finite & (rel <= settings.rtol) & film_ok
    result = first_failure(
        (converged, RESULTS.successful),
        (~finite, RESULTS.nonfinite),
        (~film_ok, RESULTS.film_failed),
        (st.failed, RESULTS.line_search_failed),
        (st.stall >= settings.max_stall, RESULTS.stalled),
        (True, RESULTS.max_steps_reached),
    )
    return st.p, st.k, st.linear_steps, rel, result, st.a[0], st.a[1], st.evals

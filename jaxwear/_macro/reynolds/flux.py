"""Face fluxes of the generalised (non-Newtonian) film on the finite volumes, shared by the
generalised solve (:mod:`~jaxwear._macro.reynolds.generalised`) and the JFO solve
(:mod:`~jaxwear._macro.reynolds.jfo`).

On every face the film of :mod:`jaxwear._macro.film` is evaluated at the Gauss points of the face
(:func:`~jaxwear._macro.geometry.face_gaps`) with the face's pressure gradient ``(gx, gy)``
(:func:`~jaxwear._macro.finite_volume.face_gradients`) and averaged with the weights of the
classical face means; the cell residual is ``divergence(q(p))`` (:func:`generalised_residual`).
The flux of a face depends on ``p`` only through that face's gradient, a linear function of
``p``, so the Jacobian is a stencil of face tangents (:func:`face_tangents`,
:func:`jacobian_stencil`), preconditioned by a multigrid V-cycle on its normal part
(:func:`tangent_preconditioner`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..._numerics.multigrid import multigrid_preconditioner
from ..film import FilmQuadrature, film_state
from ..finite_volume import conductances, divergence, face_gradients
from ..geometry import FaceGaps
from ..grid import Grid

__all__ = [
    "face_tangents",
    "film_stresses",
    "films_converged",
    "generalised_residual",
    "jacobian_stencil",
    "predicted_stresses",
    "tangent_conductances",
    "tangent_preconditioner",
]


# The films of the x-faces and of the y-faces are evaluated together, as one flat array of face
# points (one film solve in the compiled program instead of two: the film solve dominates the
# compile time), in chunks of about this many face points (`lax.map` over `jax.checkpoint`), so
# that neither the Newton iteration nor the backward pass holds the film's quadrature-node arrays
# of a whole large grid at once.
_CHUNK_POINTS = 1 << 16


def _map_faces(fn, x_in, y_in):
    """``(fn(*x_in), fn(*y_in))`` for a pointwise `fn` of face arrays (x-face arrays
    ``(q, ny, nx+1)``, y-face arrays ``(q, ny+1, nx)``), evaluated as one flat array of face
    points, chunk by chunk when it holds more than ``_CHUNK_POINTS`` points."""
    sx, sy = x_in[0].shape, y_in[0].shape
    nx, ny = x_in[0].size, y_in[0].size
    n = nx + ny
    flat = [
        jnp.concatenate([a.reshape(-1), b.reshape(-1)]) for a, b in zip(x_in, y_in, strict=True)
    ]
    chunks = -(-n // _CHUNK_POINTS)
    if chunks <= 1:
        out = fn(*flat)
    else:
        rows = -(-n // chunks)
        pad = rows * chunks - n

        def split(a):
            if pad:  # repeat the last point: valid inputs, dropped after the map
                a = jnp.concatenate([a, jnp.repeat(a[-1:], pad)])
            return a.reshape(chunks, rows)

        out = jax.lax.map(jax.checkpoint(lambda xs: fn(*xs)), [split(a) for a in flat])
        out = jax.tree_util.tree_map(lambda o: o.reshape(-1)[:n], out)
    ox = jax.tree_util.tree_map(lambda o: o[:nx].reshape(sx), out)
    oy = jax.tree_util.tree_map(lambda o: o[nx:].reshape(sy), out)
    return ox, oy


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
    return _map_faces(film, x_in, y_in)


def face_tangents(grid, fg: FaceGaps, rheology, u1, u2, p, quad, guess, stresses=False):
    """Face films at `p` and the face means of the derivatives of the normal flux with respect
    to the face's pressure gradient: ``((dqx/dgx, dqx/dgy) on x-faces, (dqy/dgx, dqy/dgy) on
    y-faces)``, m^3/(Pa s). The flux of a face depends on ``p`` only through that face's
    ``(gx, gy)``, a linear function of ``p``, so these coefficients are the exact Jacobian
    (:func:`jacobian_stencil`): a stencil, with no `jax.linearize` record of the film solves.

    With `stresses`, also the derivatives of the face films' wall stresses with respect to their
    pressure gradient at every face point (m): ``((d tau_x0, d tau_y0) / d gx, (d tau_x0,
    d tau_y0) / d gy)`` on the x-faces and on the y-faces, the first-order prediction of the
    films at a nearby pressure (:func:`predicted_stresses`)."""

    def fn(h, gx, gy, *g):
        one = jnp.ones_like(gx)
        zero = jnp.zeros_like(gx)
        if quad.tangents == "per_direction":  # the former path: one film solve per tangent
            st, d_gx = jax.jvp(
                lambda a: film_state(rheology, h, a, gy, u1, u2, quad, g if g else None),
                (gx,),
                (one,),
            )
            warm = (st.tau_x0, st.tau_y0)
            _, d_gy = jax.jvp(
                lambda b: film_state(rheology, h, gx, b, u1, u2, quad, warm), (gy,), (one,)
            )
        else:  # one film solve, linearised once, its tangent map applied to both directions
            st, lin = jax.linearize(
                lambda a, b: film_state(rheology, h, a, b, u1, u2, quad, g if g else None),
                gx,
                gy,
            )
            d_gx, d_gy = lin(one, zero), lin(zero, one)
        out = (st, (d_gx.qx, d_gx.qy), (d_gy.qx, d_gy.qy))
        if stresses:
            out += ((d_gx.tau_x0, d_gx.tau_y0), (d_gy.tau_x0, d_gy.tau_y0))
        return out

    x_in, y_in = _face_inputs(grid, fg, p, guess)
    ox, oy = _map_faces(fn, x_in, y_in)
    out = (
        (ox[0], oy[0]),
        (fg.mean_x(ox[1][0]), fg.mean_x(ox[2][0])),
        (fg.mean_y(oy[1][1]), fg.mean_y(oy[2][1])),
    )
    if stresses:
        out += ((ox[3], ox[4]), (oy[3], oy[4]))
    return out


def predicted_stresses(grid, stresses, ds_x, ds_y, dp):
    """Film wall stresses (Pa) predicted to first order at ``p + dp`` (`dp`, Pa, ``(ny, nx)``)
    from those at ``p`` (`stresses`, as :func:`film_stresses`) and their derivatives `ds_x`,
    `ds_y` with respect to the face pressure gradients (:func:`face_tangents` with
    ``stresses=True``): the warm start of a film solve at a Newton trial."""
    g = face_gradients(grid, dp)

    def side(st, ds, gx, gy):
        (dxx, dyx), (dxy, dyy) = ds
        return (st[0] + dxx * gx + dxy * gy, st[1] + dyx * gx + dyy * gy)

    return (
        side(stresses[0], ds_x, g.xface_gx, g.xface_gy),
        side(stresses[1], ds_y, g.yface_gx, g.yface_gy),
    )


def jacobian_stencil(grid, tx, ty):
    """``J v`` of the generalised residual from the face tangents of :func:`face_tangents`."""

    def apply(v):
        g = face_gradients(grid, v)
        return divergence(
            grid, tx[0] * g.xface_gx + tx[1] * g.xface_gy, ty[0] * g.yface_gx + ty[1] * g.yface_gy
        )

    return apply


def generalised_residual(
    grid: Grid, fg: FaceGaps, rheology, u1, u2, p, quad=FilmQuadrature(), guess=None
):
    """Cell residual ``divergence(q(p))`` (m^3/s, ``(ny, nx)``) of the generalised equation.

    **Returns:** ``(r, (film_x, film_y))`` with the face `FilmState`s.
    """
    fx, fy = _face_films(grid, fg, rheology, u1, u2, p, quad, guess)
    qx = fg.mean_x(fx.qx)
    qy = fg.mean_y(fy.qy)
    return divergence(grid, qx, qy), (fx, fy)


def film_stresses(films):
    """The wall stresses ``((tau_x0, tau_y0) on x-faces, (tau_x0, tau_y0) on y-faces)`` (Pa) of
    the face films, the warm start of the next film solve."""
    fx, fy = films
    return ((fx.tau_x0, fx.tau_y0), (fy.tau_x0, fy.tau_y0))


def films_converged(films):
    """Whether every face film stress solve converged (boolean scalar)."""
    return jnp.all(films[0].converged) & jnp.all(films[1].converged)


def tangent_conductances(grid, tx, ty):
    """Face conductances (m^3/(Pa s)) of the normal part of the Jacobian stencil:
    conductivities ``-dq_x/dg_x`` on the x-faces and ``-dq_y/dg_y`` on the y-faces (positive for
    a monotone flow curve; floored at 1e-30 m^3/(Pa s))."""
    return conductances(grid, jnp.maximum(-tx[0], 1e-30), jnp.maximum(-ty[1], 1e-30))


def tangent_preconditioner(grid, tx, ty, smoother):
    """Multigrid V-cycle (:func:`~jaxwear._numerics.multigrid.multigrid_preconditioner`) on
    :func:`tangent_conductances`: the preconditioner of the Newton steps (and of the adjoint)
    of the generalised and JFO solves (docs/reynolds_generalised.md compares it with the
    secant conductance)."""
    Kx, Ky = tangent_conductances(grid, tx, ty)
    return multigrid_preconditioner(grid, Kx, Ky, smoother=smoother)

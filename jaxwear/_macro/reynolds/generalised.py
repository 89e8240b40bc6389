"""Generalised (non-Newtonian) Reynolds equation: inexact Newton-Krylov on the finite volumes.

The unknown is the cell-centred pressure ``p`` (Pa, ``p = 0`` on the boundary). On every face the
generalised flux of :mod:`jaxwear._macro.film` is evaluated at the Gauss points of the face
(:func:`~jaxwear._macro.geometry.face_gaps`) with the face's pressure gradient ``(gx, gy)``
(:func:`~jaxwear._macro.finite_volume.face_gradients`) and averaged with the same weights as the
classical solver's face means, so a Newtonian fluid gives back the classical discrete equations
exactly. The cell residual is ``r(p) = divergence(q(p))`` (m^3/s); for a Newtonian fluid
``r(p) = A p - b`` with ``A``, ``b`` the classical system.

Solve: Newton on ``r(p) = 0``. Each step solves ``J dp = -r`` with right-preconditioned GMRES. The
flux of a face depends on ``p`` only through that face's gradient ``(gx, gy)``, a linear function
of ``p``, so the Jacobian is a stencil: the face means of ``dq_n/dgx``, ``dq_n/dgy`` (forward
derivatives through the film's wall-stress solve, implicit) applied to the face gradients of the
direction (:func:`~jaxwear._macro.reynolds.flux.face_tangents`,
:func:`~jaxwear._macro.reynolds.flux.jacobian_stencil`). The face films are evaluated in chunks of
~65 000 face points (``lax.map`` over ``jax.checkpoint``), so memory does not grow with a record of
the film solves. GMRES is preconditioned by one multigrid V-cycle
(:func:`~jaxwear._numerics.multigrid.multigrid_preconditioner`) built on the normal part of that
stencil, the tangent conductances ``-dq_x/dg_x`` and ``-dq_y/dg_y`` of the current iterate
(:func:`~jaxwear._macro.reynolds.flux.tangent_preconditioner`). The linear tolerance follows the
residual (Eisenstat-Walker ``min(0.1, sqrt(||r|| / ||r_0||))``, never tighter than the final
tolerance needs), and the step is globalised by a backtracking line search on ``||r||_2`` (Armijo,
halving; :func:`~jaxwear._numerics.newton.backtracking`). Starting point (`NewtonSettings.start`, a
strategy of :mod:`~jaxwear._macro.reynolds.start`): by default one Newton step from ``p = 0``, i.e.
the classical solve with
the conductances of the film linearised about pure Couette flow at every face point (tangent
viscosity along the sliding direction, secant across it; :class:`~jaxwear._macro.reynolds.start.
CouetteStart`); :class:`~jaxwear._macro.reynolds.start.B30Start` (``"b30"``) gives
the former start, the classical solution with the single viscosity of the rheology at ``|u2 - u1| /
(h_c / 2)`` (B.30's ``eta_N``), ``h_c`` the largest gap, which starts a shear-thinning yield-stress
film far above its solution. Converged when ``||r||_2 <= rtol ||b_ref||_2`` with ``b_ref`` the
Couette divergence (the classical ``b``, the same for both starts). The film wall stresses of the
accepted line-search trial warm-start the next film solve. Newton stops, flagged, after `max_stall`
consecutive steps that do not halve the residual (:func:`~jaxwear._numerics.newton.stall_update`),
or when a line search fails; the solution's `result` (:class:`~jaxwear._numerics.results.RESULTS`)
says which. A warm start (``initial_pressure``, :class:`~jaxwear._macro.reynolds.start.WarmStart`)
starts Newton from a given pressure.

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
from jaxtyping import Array, Bool, Float, Int

from ..._numerics.linear_solver import GMRES, AbstractLinearSolver
from ..._numerics.newton import backtracking, stall_update
from ..._numerics.results import RESULTS, first_failure, raise_if_failed
from ..._numerics.smoother import AbstractSmoother, as_smoother
from ..film import FilmQuadrature
from ..finite_volume import couette_rhs
from ..geometry import FaceGaps
from ..grid import Grid
from .classical import check_initial_pressure
from .coupled import coupled_newton
from .flux import (
    face_tangents,
    film_stresses,
    films_converged,
    generalised_residual,
    jacobian_stencil,
    predicted_stresses,
    tangent_preconditioner,
)
from .start import AbstractStart, WarmStart, as_start

FILM_COUPLINGS = ("nested", "closed", "joint")

__all__ = ["GeneralisedSolution", "NewtonSettings", "generalised_residual", "solve_generalised"]


class NewtonSettings(eqx.Module):
    """Settings of the Newton-Krylov solve (all static).

    - `rtol`: relative residual tolerance ``||r|| <= rtol ||b_ref||`` (default 1e-10).
    - `max_newton`: most Newton steps (default 40).
    - `max_linear`: most GMRES steps per Newton step (default 200), `restart` (default 40):
      the default linear solver ``GMRES(restart, max_linear)``.
    - `max_backtracks`: most step halvings of the line search (default 30).
    - `smoother`: multigrid smoother of the preconditioner,
      :class:`~jaxwear._numerics.smoother.LineSmoother` (default; or ``"line"``) or
      :class:`~jaxwear._numerics.smoother.PointSmoother` (``"point"``).
    - `start`: the starting pressure, :class:`~jaxwear._macro.reynolds.start.CouetteStart`
      (default; or ``"couette"``: one Newton step from ``p = 0``, the film linearised about
      pure Couette flow at every face point) or
      :class:`~jaxwear._macro.reynolds.start.B30Start` (``"b30"``: the classical solution
      with B.30's single viscosity ``eta_N``). A given pressure is passed to the solve as
      ``initial_pressure``.
    - `max_stall`: stop (not converged, ``RESULTS.stalled``) once this many consecutive Newton
      steps have failed to halve the residual (default 8): a solve that creeps is reported
      quickly instead of running out its `max_newton` steps of line searches.
    - `linear_solver`: the Krylov solver of a Newton step
      (:class:`~jaxwear._numerics.linear_solver.AbstractLinearSolver`); default None:
      ``GMRES(restart, max_linear)``.
    - `predict_stresses`: warm-start the film solves of a line-search trial ``p + t dp`` from
      the wall stresses of ``p`` moved to first order along ``t dp`` (their derivatives with
      respect to the face pressure gradients come with the Jacobian; default True), instead of
      the wall stresses of ``p`` themselves (False, the former start).
    - `films`: how the face films enter the iteration (static): ``"nested"`` (default: every
      trial's films solved to their tolerance, the flux tangents by a ``jax.linearize`` of a
      further film solve at each step), ``"joint"`` (the face wall stresses are unknowns of
      the Newton iteration beside the pressure, their 2x2 blocks condensed into the pressure
      stencil: one film evaluation per trial and no film solve; what the report and the wear
      calibration use) or ``"closed"`` (films solved at every trial, the tangents in closed
      form from the solved film's nodes); :mod:`~jaxwear._macro.reynolds.coupled`. Same
      equations and tolerances, so the same answer within them (48^2 thesis case: peak and
      load agree to 1e-11); the gradients are implicit in all three. Measured on a quiet
      2-core CPU (benchmarks/results/reynolds_generalised.md, 48^2): joint 0.186 s cold, 25x
      the classical solve, 21 s to compile, against nested 1.20 s (153x), 30 s. ``"nested"``
      stays the default because the joint path does not yet report its failures as the
      nested one does (a film that cannot be solved, the step cap, a stall:
      tests/test_results.py pins the nested path's codes). The mass-conserving (JFO) solve
      always takes the nested path.
    - `compact_films`: with ``films="closed"`` or ``"joint"``, evaluate the part of a face
      film above its cut height only where the cut lies inside the film (default True;
      elsewhere that part is empty and contributes zero: the same sums at ~60 % of the
      cost, :func:`~jaxwear._macro.film.film_blocks`); False evaluates every node.
    """

    rtol: float = eqx.field(static=True, default=1e-10)
    max_newton: int = eqx.field(static=True, default=40)
    max_linear: int = eqx.field(static=True, default=200)
    restart: int = eqx.field(static=True, default=40)
    max_backtracks: int = eqx.field(static=True, default=30)
    smoother: AbstractSmoother = eqx.field(static=True, default="line", converter=as_smoother)
    start: AbstractStart = eqx.field(static=True, default="couette", converter=as_start)
    max_stall: int = eqx.field(static=True, default=8)
    linear_solver: AbstractLinearSolver | None = eqx.field(static=True, default=None)
    predict_stresses: bool = eqx.field(static=True, default=True)
    films: str = eqx.field(static=True, default="nested")
    compact_films: bool = eqx.field(static=True, default=True)

    def __check_init__(self):
        if self.films not in FILM_COUPLINGS:
            raise ValueError(
                f"NewtonSettings.films = {self.films!r}; valid: "
                + ", ".join(repr(f) for f in FILM_COUPLINGS)
            )
        if isinstance(self.start, WarmStart):
            raise ValueError(
                "NewtonSettings.start = WarmStart(...): settings are static (compiled in); pass "
                "the pressure as solve_reynolds(..., initial_pressure=p) instead"
            )
        if not 0.0 < self.rtol < 1.0:
            raise ValueError(f"NewtonSettings.rtol = {self.rtol} must lie in (0, 1)")
        for name in ("max_newton", "max_linear", "restart", "max_stall"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ValueError(f"NewtonSettings.{name} = {v} must be a positive integer")
        if int(self.max_backtracks) != self.max_backtracks or self.max_backtracks < 0:
            raise ValueError(
                f"NewtonSettings.max_backtracks = {self.max_backtracks} must be an integer >= 0"
            )
        if self.linear_solver is not None and not isinstance(
            self.linear_solver, AbstractLinearSolver
        ):
            raise ValueError(
                f"NewtonSettings.linear_solver = {self.linear_solver!r} must be an "
                "AbstractLinearSolver (e.g. GMRES(restart=40, max_steps=200)) or None"
            )

    @property
    def krylov(self) -> AbstractLinearSolver:
        """The linear solver of a Newton step (`linear_solver`, or ``GMRES(restart,
        max_linear)``)."""
        if self.linear_solver is not None:
            return self.linear_solver
        return GMRES(restart=self.restart, max_steps=self.max_linear)


class GeneralisedSolution(eqx.Module):
    """Result of :func:`solve_generalised`.

    - `pressure (ny, nx)`: Pa.
    - `newton_steps`, `linear_steps` (total GMRES steps), `residual` (``||r||/||b_ref||``).
    - `result`: :class:`~jaxwear._numerics.results.RESULTS` (``successful``, or why not, the
      first that holds: ``nonfinite``, ``film_failed`` (a face film stress solve of the final
      iterate did not converge), ``line_search_failed``, ``stalled``, ``max_steps_reached``).
    - `stress_x`, `stress_y`: film wall stresses ``(tau_x0, tau_y0)`` (Pa) on the x-faces
      ``(q, ny, nx+1)`` and the y-faces ``(q, ny+1, nx)`` (two tuples).
    Properties: `converged` (``result == RESULTS.successful``), `film_converged` (``result !=
    RESULTS.film_failed``).
    - `film_evaluations`: with ``NewtonSettings(films="closed" | "joint")``, the trials
      evaluated (each one film evaluation of every face point, with a film solve for
      ``"closed"``), the start included; None for ``"nested"``.
    """

    pressure: Float[Array, "ny nx"]
    newton_steps: Int[Array, ""]
    linear_steps: Int[Array, ""]
    residual: Float[Array, ""]
    result: RESULTS
    stress_x: tuple[Array, Array]
    stress_y: tuple[Array, Array]
    film_evaluations: Int[Array, ""] | None = None

    @property
    def converged(self) -> Bool[Array, ""]:
        """Whether the solve succeeded (``result == RESULTS.successful``: the Newton residual
        met ``rtol`` and every film stress solve converged)."""
        return self.result == RESULTS.successful

    @property
    def film_converged(self) -> Bool[Array, ""]:
        """Whether no film stress solve failure was reported (``result != film_failed``)."""
        return self.result != RESULTS.film_failed


class _NewtonState(eqx.Module):
    """Loop state of the generalised Newton iteration."""

    k: Int[Array, ""]  # Newton steps taken
    p: Float[Array, "ny nx"]  # iterate, Pa
    r: Float[Array, "ny nx"]  # its residual, m^3/s
    nr: Float[Array, ""]  # ||r||
    guess: Any  # film wall stresses of the iterate (warm start of the next film solves)
    linear_steps: Int[Array, ""]
    ok: Bool[Array, ""]  # last line search accepted a step (and the start was finite)
    mark: Float[Array, ""]  # ||r|| at the last halving (stall stop)
    stall: Int[Array, ""]  # steps since the last halving
    film_ok: Bool[Array, ""]  # the iterate's film solves converged


class _Trial(eqx.Module):
    p: Float[Array, "ny nx"]
    r: Float[Array, "ny nx"]
    nr: Float[Array, ""]
    guess: Any
    film_ok: Bool[Array, ""]


def _newton(grid, fg, rheology, u1, u2, quad, settings: NewtonSettings, start: AbstractStart):
    p0 = jax.lax.stop_gradient(start.pressure(grid, fg, rheology, u1, u2, settings.smoother))
    b = jax.lax.stop_gradient(couette_rhs(grid, fg, u1, u2))
    bnorm = jnp.linalg.norm(b)
    bnorm = jnp.where(bnorm > 0, bnorm, 1.0)
    krylov = settings.krylov

    def res(p, guess):
        r, films = generalised_residual(grid, fg, rheology, u1, u2, p, quad, guess)
        return r, films

    r0, films0 = res(p0, None)
    n0 = jnp.linalg.norm(r0)

    def cond(st: _NewtonState):
        return (
            (st.k < settings.max_newton)
            & (st.nr > settings.rtol * bnorm)
            & st.ok
            & (st.stall < settings.max_stall)
        )

    def body(st: _NewtonState):
        p, r, nr = st.p, st.r, st.nr
        films_p, tx, ty, ds_x, ds_y = face_tangents(
            grid, fg, rheology, u1, u2, p, quad, st.guess, stresses=True
        )
        guess = film_stresses(films_p)
        jvp = jacobian_stencil(grid, tx, ty)
        precond = tangent_preconditioner(grid, tx, ty, settings.smoother)
        # Forcing term: loose while far (superlinear Newton), never tighter than needed to
        # reach the final tolerance from here. From a warm start the residual is already small
        # against ||b_ref||, and the forcing follows the relative residual itself (quadratic
        # Newton: a small change of the gap converges in one or two steps).
        eta_k = jnp.clip(start.forcing(nr, n0, bnorm), 0.5 * settings.rtol * bnorm / nr, 0.1)
        eta_k = jnp.clip(eta_k, 1e-12, 0.1)
        lin = krylov.solve(jvp, -r, precond, eta_k)
        dp = jnp.where(jnp.isfinite(lin.x), lin.x, 0.0)

        # Backtracking line search; the accepted trial's film wall stresses are carried out
        # and warm-start the next step's film solve (already converged there: no film steps).
        def evaluate(t):
            p_try = p + t * dp
            if settings.predict_stresses:  # the films at p + t dp to first order
                warm = predicted_stresses(grid, guess, ds_x, ds_y, t * dp)
            else:
                warm = guess
            r_try, films_try = res(p_try, warm)
            n_try = jnp.linalg.norm(r_try)
            return n_try, _Trial(
                p_try, r_try, n_try, film_stresses(films_try), films_converged(films_try)
            )

        ls = backtracking(
            evaluate,
            nr,
            _Trial(p, r, nr, guess, st.film_ok),
            max_trials=settings.max_backtracks + 1,
        )
        ok = ls.accepted
        # A failed line search keeps the last iterate (its residual is what is reported).
        new = jax.tree_util.tree_map(
            lambda a, b_: jnp.where(ok, a, b_), ls.out, _Trial(p, r, nr, guess, st.film_ok)
        )
        mark, stall = stall_update(new.nr, st.mark, st.stall)
        return _NewtonState(
            k=st.k + 1,
            p=new.p,
            r=new.r,
            nr=new.nr,
            guess=new.guess,
            linear_steps=st.linear_steps + lin.steps,
            ok=ok,
            mark=mark,
            stall=stall,
            film_ok=new.film_ok,
        )

    # The loop carries the accepted iterate's film wall stresses and film flags, so the final
    # iterate needs no further film solve.
    init = _NewtonState(
        k=jnp.asarray(0),
        p=p0,
        r=r0,
        nr=n0,
        guess=film_stresses(films0),
        linear_steps=jnp.asarray(0),
        ok=jnp.isfinite(n0),
        mark=n0,
        stall=jnp.asarray(0),
        film_ok=films_converged(films0),
    )
    st = jax.lax.while_loop(cond, body, init)
    rel = st.nr / bnorm
    finite = jnp.isfinite(rel) & jnp.all(jnp.isfinite(st.p))
    converged = finite & (rel <= settings.rtol)
    result = first_failure(
        (converged & st.film_ok, RESULTS.successful),
        (~finite, RESULTS.nonfinite),
        (~st.film_ok, RESULTS.film_failed),
        (~st.ok, RESULTS.line_search_failed),
        (st.stall >= settings.max_stall, RESULTS.stalled),
        (True, RESULTS.max_steps_reached),
    )
    return GeneralisedSolution(st.p, st.k, st.linear_steps, rel, result, st.guess[0], st.guess[1])


@eqx.filter_jit
def _solve_jit(diff, grid, quad, settings, start):
    return _solve(diff, grid, quad, settings, start)


@eqx.filter_custom_vjp
def _solve(diff, grid, quad, settings, start):
    fg, rheology, u1, u2 = diff
    if settings.films != "nested":
        out = coupled_newton(grid, fg, rheology, u1, u2, quad, settings, start)
        return GeneralisedSolution(*out)
    return _newton(grid, fg, rheology, u1, u2, quad, settings, start)


@_solve.def_fwd
def _solve_fwd(perturbed, diff, grid, quad, settings, start):
    del perturbed
    out = _solve(diff, grid, quad, settings, start)
    return out, (out.pressure, (out.stress_x, out.stress_y))


@_solve.def_bwd
def _solve_bwd(residuals, grad_obj, perturbed, diff, grid, quad, settings, start):
    del perturbed, start
    p, stresses = residuals
    p_bar = grad_obj.pressure
    if p_bar is None:
        return jax.tree_util.tree_map(lambda _: None, diff)
    fg, rheology, u1, u2 = diff

    def r_of(d, q):
        fg_, rh_, u1_, u2_ = d
        return generalised_residual(grid, fg_, rh_, u1_, u2_, q, quad, stresses)[0]

    _, tx, ty = face_tangents(grid, fg, rheology, u1, u2, p, quad, stresses)
    jac_t = jax.linear_transpose(jacobian_stencil(grid, tx, ty), p)
    precond = tangent_preconditioner(grid, tx, ty, settings.smoother)
    lam = settings.krylov.solve(lambda v: jac_t(v)[0], p_bar, precond, 1e-10).x
    diff_arrays, diff_static = eqx.partition(diff, eqx.is_inexact_array)
    _, vjp_d = jax.vjp(lambda da: r_of(eqx.combine(da, diff_static), p), diff_arrays)
    (g,) = vjp_d(-lam)
    return g


def solve_generalised(
    grid: Grid,
    fg: FaceGaps,
    rheology: Any,
    u1: Float[Array, ""] | float,
    u2: Float[Array, ""] | float,
    *,
    quadrature: FilmQuadrature = FilmQuadrature(),
    settings: NewtonSettings = NewtonSettings(),
    throw: bool = True,
    initial_pressure: Float[Array, "ny nx"] | None = None,
) -> GeneralisedSolution:
    """Solve the generalised Reynolds equation on `grid` with face gaps `fg` (see module notes).

    **Arguments:**

    - `grid`: the :class:`~jaxwear._macro.grid.Grid` (m).
    - `fg`: the :class:`~jaxwear._macro.geometry.FaceGaps` (m).
    - `rheology`: an :class:`~jaxwear._rheology.AbstractRheology`.
    - `u1`, `u2`: velocities along +x of the workpiece (z = 0) and the segment (z = h), m/s.
    - `quadrature`: the :class:`~jaxwear._macro.film.FilmQuadrature` across the film.
    - `settings`: :class:`NewtonSettings`.
    - `throw`: raise (with the message of the solution's `result`) when the solve fails;
      else only report it in `result`.
    - `initial_pressure`: Pa, ``(ny, nx)``, or None: Newton starts from it instead of
      ``settings.start`` (a warm start, e.g. the pressure of a slightly different gap); not
      differentiated (``stop_gradient``), and changing its values does not recompile.

    **Returns:** :class:`GeneralisedSolution`.
    """
    u1 = jnp.asarray(u1, jnp.float64)
    u2 = jnp.asarray(u2, jnp.float64)
    p_init = check_initial_pressure(grid, initial_pressure)
    start = settings.start if p_init is None else WarmStart(p_init)
    sol = _solve_jit((fg, rheology, u1, u2), grid, quadrature, settings, start)
    if throw:
        p = raise_if_failed(sol.pressure, sol.result, "generalised Reynolds solve")
        sol = eqx.tree_at(lambda s: s.pressure, sol, p)
    return sol

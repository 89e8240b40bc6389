"""Mass-conserving cavitation (Jakobsson-Floberg-Olsson / Elrod-Adams) as a complementarity problem.

Unknowns per cell: the pressure ``p`` (Pa, gauge, ``p = 0`` on the boundary and in a cavity) and
the void fraction ``s = 1 - theta`` (-), ``theta`` the fraction of the gap filled with liquid.
Mass balance on the finite volumes of the flooded solvers (:mod:`jaxwear._macro.finite_volume`):

    r(p, s) = divergence(q(p) - s_up U_m mean_f(h) e_x) = 0,        U_m = (u1 + u2) / 2,

``q(p)`` the flooded film flux (classical ``-h^3/(12 eta) grad p + U_m h e_x`` for a Newtonian
fluid, the generalised flux of :mod:`jaxwear._macro.film` otherwise) and ``s_up`` the upwind cell
value of ``s`` on each x-face (``s = 0`` beyond the inlet face: the film is flooded where the liquid
enters). In a cavity ``grad p = 0``, so the flux there is ``theta h U_m``, the liquid carried by
the Couette flow, for any rheology (zero pressure gradient makes the stress uniform across the
film and the velocity profile linear). The JFO conditions

    p - p_c >= 0,   s >= 0,   (p - p_c) s = 0

(``p_c <= 0`` the gauge pressure in a cavity, default 0: the ambient pressure of the boundary,
the counterpart of the thesis's ``p+``) are written per cell as ``phi((p - p_c) / P, s) = 0``
with the Fischer-Burmeister function
``phi(a, b) = a + b - sqrt(a^2 + b^2)`` (zero exactly on the complementarity set), ``P`` a
pressure scale (the peak of the flooded start; any positive value gives the same solution).
:func:`fischer_burmeister` is NaN-safe: at ``a = b = 0`` its value is 0 and its derivative is
``(1, 1)``, an element of its Clarke Jacobian, instead of ``0/0``.

Solve: semismooth Newton on ``(r, phi) = 0`` from the flooded classical solution (for a
non-Newtonian fluid the generalised solver's start, ``NewtonSettings.start``): ``max(p, p_c)``,
and ``s = 0.1`` where that pressure is below ``p_c``. The Fischer-Burmeister rows are diagonal,
so each step eliminates one unknown per cell: in a *pressure cell* (``dphi/ds >= dphi/da``, the
full film) ``ds`` is expressed by ``dp``, in a *void cell* (the cavity) ``dp`` by ``ds``; the
reduced system in one unknown per cell is solved by the Krylov solver of the settings
(restarted GMRES, :mod:`jaxwear._numerics.gmres`), the Jacobian applied matrix-free (the flooded
solver's stencil), preconditioned block-wise: a multigrid V-cycle of the (tangent) film conductance
on the pressure cells, an exact upwind sweep along x (a ``lax.scan``) of the void transport on the
void cells. Globalisation: backtracking (:func:`~jaxwear._numerics.newton.backtracking`) on the
merit ``sqrt((||r|| / ||b||)^2 + ||phi||^2 / N)``, ``b`` the Couette divergence of the flooded
problem; stopped, flagged ``RESULTS.stalled``, after ``NewtonSettings.max_stall`` consecutive
steps that do not halve the merit.

From a warm start the steps linearise ``phi = min(a, b)`` instead (the same complementarity
set; ``|min| <= |phi_FB| <= 3.5 |min|``), and the merit is taken with it: the primal-dual
active-set step, which fixes ``p = p_c`` on the cavity and ``s = 0`` on the full film and leaves
one clean unknown per cell (Fischer-Burmeister's own derivative mixes the two on the cells of
the cavity's border, where a warm start sits at its kink). A min step whose line search finds
no decrease is not taken, and the solve goes on with Fischer-Burmeister steps to the end. A cold
solve takes Fischer-Burmeister steps throughout (why, with the measurements: docs/cavitation.md,
"Decisions").

Each Krylov solve reaches ``max(eta_k min(merit ||b||, ||rhs||), rtol ||b|| / 2)``: the inexact
Newton condition on the nonlinear residual, whose mass part is ``merit ||b||`` at most, not on
``||rhs||``, which near the solution is dominated by the eliminated complementarity rows (``P phi
/ dphi_a`` on void cells, 10-60x the merit). ``eta_k <= 1e-3`` is the forcing of the start.
Converged when ``||r|| <= rtol ||b||`` and ``||phi|| / sqrt(N) <= rtol`` and
``-1e-6 <= s <= 1 + 1e-6`` (a liquid fraction in [0, 1]).

Gradients: implicit function theorem (``equinox.filter_custom_vjp``). The backward pass solves the
transposed reduced system (the same elimination) for the mass-balance multiplier ``lam`` and pulls
``-lam`` back through ``r`` with respect to the gap, the rheology and the velocities; the
multiplier of the complementarity rows follows from ``lam`` cell by cell, ``mu = (s_bar - J_s^T
lam) / dphi_s`` on pressure cells and ``mu = P (p_bar - J_p^T lam) / dphi_a`` on void cells, and
gives the gradient with respect to the cavity pressure, ``sum mu dphi_a / P``. Where a cell
sits exactly on the cavity border (``p = s = 0``) the solution is not differentiable; the
gradient then uses the derivative ``(1, 1)`` of ``phi`` there (a one-sided choice).
"""

from __future__ import annotations

import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from ..._numerics.multigrid import multigrid_preconditioner
from ..._numerics.newton import backtracking, stall_update
from ..._numerics.results import RESULTS, first_failure, raise_if_failed
from ..._validation import is_concrete
from ..film import FilmQuadrature
from ..finite_volume import apply_diffusion, classical_conductances, couette_flux, divergence
from ..geometry import FaceGaps
from ..grid import Grid
from .classical import check_initial_pressure, linear_solve
from .flux import (
    face_tangents,
    film_stresses,
    films_converged,
    generalised_residual,
    jacobian_stencil,
    tangent_conductances,
)
from .generalised import NewtonSettings
from .start import AbstractStart, WarmStart

__all__ = ["JFOResult", "fischer_burmeister", "solve_jfo"]

_VOID_START = 0.1  # void fraction given to the cells where the flooded pressure is below p_c
# A converged void fraction must lie in [-_VOID_SLACK, 1 + _VOID_SLACK]: the complementarity is
# met in the mean (rms <= rtol), so single cells may sit a few rtol outside [0, 1].
_VOID_SLACK = 1e-6
# Largest Krylov forcing. The merit's descent needs a direction accurate in the eliminated
# complementarity rows too: with 0.1 (the generalised solver's cap) a cavity at p_c = -100 Pa
# on a 16^2 grid crept through 30+ line-searched steps; 1e-2 took 35 steps, 1e-3 and 1e-4 11
# (1e-4 with ~20 % more Krylov steps). The linear steps are cheap against a film evaluation.
_ETA_MAX = 1e-3
# The V-cycle of the pressure block sees conductances floored at this fraction of the largest.
# A yield-stress film at rest (p = const over a cavity: zero gradient) has tangent conductances
# of 1e-30 m^3/(Pa s) against ~1e-12 elsewhere, and the V-cycle returned NaN on every pressure
# cell: a JFO solve warm-started from its own slurry solution failed its first step. The floor
# changes the preconditioner only, not the solution.
_K_FLOOR = 1e-8


def fischer_burmeister(a, b):
    """``a + b - sqrt(a^2 + b^2)``: zero iff ``a >= 0, b >= 0, a b = 0``; NaN-safe at the origin
    (value 0, derivative ``(1, 1)``)."""
    r2 = a * a + b * b
    pos = r2 > 0
    r = jnp.sqrt(jnp.where(pos, r2, 1.0))
    return jnp.where(pos, a + b - r, a + b)


def _fb_partials(a, b):
    r2 = a * a + b * b
    pos = r2 > 0
    r = jnp.sqrt(jnp.where(pos, r2, 1.0))
    return jnp.where(pos, 1.0 - a / r, 1.0), jnp.where(pos, 1.0 - b / r, 1.0)


def _min_partials(a, b):
    """Partials of ``min(a, b)``: ``(1, 0)`` where ``a < b``, else ``(0, 1)``."""
    da = jnp.where(a < b, 1.0, 0.0)
    return da, 1.0 - da


def _ncp(a, b, local):
    """The complementarity function of a Newton step: Fischer-Burmeister, or ``min(a, b)`` once
    `local` (traced scalar)."""
    return jnp.where(local, jnp.minimum(a, b), fischer_burmeister(a, b))


def _ncp_partials(a, b, local):
    fa, fb = _fb_partials(a, b)
    ma, mb = _min_partials(a, b)
    return jnp.where(local, ma, fa), jnp.where(local, mb, fb)


def _upwind_x(s, um):
    """Upwind cell value of `s` on every x-face, ``(ny, nx + 1)``; 0 beyond the inlet face."""
    sp = jnp.pad(s, ((0, 0), (1, 1)))
    return jnp.where(um >= 0, sp[:, :-1], sp[:, 1:])


def _transport_coefficients(grid, c, um):
    """Diagonal and off-diagonal of ``d r / d s`` (m^3/s): row i couples to i - 1 when
    ``U_m >= 0`` (to i + 1 otherwise)."""
    dyc = grid.dy[:, None]
    fwd = um >= 0
    diag = jnp.where(fwd, -c[:, 1:] * dyc, c[:, :-1] * dyc)
    off = jnp.where(fwd, c[:, :-1] * dyc, -c[:, 1:] * dyc)
    return diag, off


def _sweep(v, void, diag, off, reverse):
    ny = v.shape[0]
    d = jnp.where(void & (diag != 0), diag, 1.0)

    def step(y_prev, cols):
        v_i, d_i, o_i, m_i = cols
        y = jnp.where(m_i, (v_i - o_i * y_prev) / d_i, 0.0)
        return y, y

    _, ys = jax.lax.scan(
        step, jnp.zeros((ny,), v.dtype), (v.T, d.T, off.T, void.T), reverse=reverse
    )
    return ys.T


def _transport_solve(v, void, diag, off, um, transpose):
    """Solve the upwind void transport restricted to the void cells (exact bidiagonal sweep);
    0 on the other cells. `transpose` solves the transposed system (for the adjoint)."""
    fwd = um >= 0
    if transpose:
        # transposed lower (upper) bidiagonal: row i couples to i + 1 (i - 1) with off[i +- 1]
        off_up = jnp.concatenate([off[:, 1:], jnp.zeros_like(off[:, :1])], axis=1)
        off_dn = jnp.concatenate([jnp.zeros_like(off[:, :1]), off[:, :-1]], axis=1)
        return jnp.where(
            fwd, _sweep(v, void, diag, off_up, True), _sweep(v, void, diag, off_dn, False)
        )
    return jnp.where(fwd, _sweep(v, void, diag, off, False), _sweep(v, void, diag, off, True))


class _Flooded(eqx.Module):
    """The flooded mass residual ``divergence(q(p))`` and the conductances of its preconditioner:
    linear (classical) for a Newtonian fluid, the generalised film flux otherwise."""

    grid: Grid
    fg: FaceGaps
    rheology: Any
    u1: Array
    u2: Array
    quad: FilmQuadrature
    newtonian: bool = eqx.field(static=True)

    def classical(self, eta):
        return classical_conductances(self.grid, self.fg, eta)

    def linear(self, p, guess):
        """``(guess, Kx, Ky, J)``: the flooded residual's Jacobian at `p` as a function
        ``v -> J v`` (the classical operator, or the face-tangent stencil of the generalised
        flux), the conductances of its preconditioner (classical, or the tangent ones), and
        the next film warm start."""
        if self.newtonian:
            Kx, Ky = self.classical(self.rheology.eta)
            return guess, Kx, Ky, lambda v: apply_diffusion(self.grid, Kx, Ky, v)
        films, tx, ty = face_tangents(
            self.grid, self.fg, self.rheology, self.u1, self.u2, p, self.quad, guess
        )
        Kx, Ky = tangent_conductances(self.grid, tx, ty)
        return film_stresses(films), Kx, Ky, jacobian_stencil(self.grid, tx, ty)

    def residual(self, p, guess):
        """``(r, (guess, film_ok))``: residual (m^3/s), next film warm start, whether every
        film stress solve converged."""
        fg = self.fg
        if self.newtonian:
            Kx, Ky = self.classical(self.rheology.eta)
            couette = couette_flux(fg, self.u1, self.u2)
            r = apply_diffusion(self.grid, Kx, Ky, p) + divergence(
                self.grid, couette, jnp.zeros(fg.hy.shape[1:], p.dtype)
            )
            return r, (guess, jnp.asarray(True))
        r, films = generalised_residual(
            self.grid, fg, self.rheology, self.u1, self.u2, p, self.quad, guess
        )
        return r, (film_stresses(films), films_converged(films))


class JFOResult(eqx.Module):
    """Result of :func:`solve_jfo`.

    - `pressure (ny, nx)`: Pa (>= ``p_c`` up to the tolerance); `void_fraction (ny, nx)`:
      ``1 - theta``.
    - `start_pressure (ny, nx)`: the start of the iteration, Pa: the flooded classical solution
      (for a non-Newtonian fluid the generalised solver's start, ``NewtonSettings.start``; or
      the given ``initial_pressure``).
    - `newton_steps`, `linear_steps` (GMRES steps in all, the start's CG steps included);
      `residual` (``||r|| / ||b||``), `complementarity` (``||phi|| / sqrt(N)``).
    - `result`: :class:`~jaxwear._numerics.results.RESULTS` (``successful``, or why not, the
      first that holds: ``nonfinite``, ``film_failed``, ``outside_bounds`` (a void fraction
      outside [0, 1]), ``line_search_failed``, ``max_steps_reached``).
    Properties: `converged`, `film_converged` (as :class:`~jaxwear._macro.reynolds.generalised.
    GeneralisedSolution`'s).
    """

    pressure: Float[Array, "ny nx"]
    void_fraction: Float[Array, "ny nx"]
    start_pressure: Float[Array, "ny nx"]
    newton_steps: Int[Array, ""]
    linear_steps: Int[Array, ""]
    residual: Float[Array, ""]
    complementarity: Float[Array, ""]
    result: RESULTS

    @property
    def converged(self) -> Bool[Array, ""]:
        """Whether the solve succeeded (``result == RESULTS.successful``: mass residual and
        complementarity met ``rtol`` with a void fraction in [0, 1], films converged)."""
        return self.result == RESULTS.successful

    @property
    def film_converged(self) -> Bool[Array, ""]:
        """Whether no film stress solve failure was reported (``result != film_failed``)."""
        return self.result != RESULTS.film_failed


def _system(flooded: _Flooded, P, p_cav):
    grid, fg = flooded.grid, flooded.fg
    um = 0.5 * (flooded.u1 + flooded.u2)
    c = couette_flux(fg, flooded.u1, flooded.u2)  # Couette flux per unit width, m^2/s
    zero_y = jnp.zeros(fg.hy.shape[1:], c.dtype)

    def mass(p, s, guess):
        r, aux = flooded.residual(p, guess)
        return r - divergence(grid, c * _upwind_x(s, um), zero_y), aux

    def comp(p, s, local=False):
        return _ncp((p - p_cav) / P, s, local)

    return mass, comp, c, um


def _mass_jacobian(grid, jp, c, um):
    """``(dp, ds) -> J_p dp + J_s ds`` of the mass residual: the flooded Jacobian `jp` and the
    upwind void transport (linear in s)."""
    zero_y = jnp.zeros((grid.ny + 1, grid.nx), c.dtype)

    def apply(dp, ds):
        return jp(dp) - divergence(grid, c * _upwind_x(ds, um), zero_y)

    return apply


def _elimination(p, s, phi, P, p_cav, local=False):
    """Per-cell elimination of the complementarity row (Fischer-Burmeister, or ``min`` once
    `local`): ``dp = Dp y + ep``, ``ds = Ds y + es`` with y = dp on pressure cells and y = ds
    on void cells."""
    da, db = _ncp_partials((p - p_cav) / P, s, local)
    pcell = db >= da
    da_s = jnp.where(pcell, 1.0, da)
    db_s = jnp.where(pcell, db, 1.0)
    Dp = jnp.where(pcell, 1.0, -P * db / da_s)
    ep = jnp.where(pcell, 0.0, -P * phi / da_s)
    Ds = jnp.where(pcell, -da / (P * db_s), 1.0)
    es = jnp.where(pcell, -phi / db_s, 0.0)
    return pcell, Dp, ep, Ds, es


def _block_preconditioner(grid, Kx, Ky, pcell, diag, off, um, smoother, transpose):
    kmax = jnp.maximum(jnp.max(Kx), jnp.max(Ky))
    Kx = jnp.maximum(Kx, _K_FLOOR * kmax)
    Ky = jnp.maximum(Ky, _K_FLOOR * kmax)
    mg = multigrid_preconditioner(grid, Kx, Ky, smoother=smoother)
    void = ~pcell

    def apply(v):
        zp = mg(jnp.where(pcell, v, 0.0))
        zs = _transport_solve(jnp.where(void, v, 0.0), void, diag, off, um, transpose)
        return jnp.where(pcell, zp, zs)

    return apply


def _start(flooded: _Flooded, settings: NewtonSettings, start: AbstractStart):
    """``(pressure, film guess, linear steps, warm)``: the starting pressure, Pa, and whether it
    is the given one (`warm`, traced)."""
    if start.warm:  # a given pressure: no flooded solve, unless it is identically zero
        p_w = start.pressure(
            flooded.grid, flooded.fg, flooded.rheology, flooded.u1, flooded.u2, settings.smoother
        )
        # A zero field (the first step of a warm-started transient) carries no cavity and no
        # pressure scale P; starting from it, P = 1e-30 Pa made the complementarity rows
        # meaningless and the solve failed. It starts cold instead.
        usable = jnp.any(p_w != 0)

        def cold():
            p, _, iters, _ = _start(flooded, settings, settings.start)
            return p, jnp.asarray(iters)

        p, iters = jax.lax.cond(usable, lambda: (p_w, jnp.asarray(0)), cold)
        return p, None, iters, usable
    if flooded.newtonian:
        Kx, Ky = flooded.classical(flooded.rheology.eta)
        b = -divergence(
            flooded.grid,
            couette_flux(flooded.fg, flooded.u1, flooded.u2),
            jnp.zeros(flooded.fg.hy.shape[1:], Kx.dtype),
        )
        p, iters, _, _ = linear_solve(
            flooded.grid, Kx, Ky, b, rtol=settings.rtol, max_iter=200, smoother=settings.smoother
        )
        return jax.lax.stop_gradient(p), None, iters, jnp.asarray(False)
    # A non-Newtonian fluid starts as the generalised solver does (`settings.start`): a
    # classical film with a viscosity of the rheology. One Newton iteration then resolves the
    # rheology and the cavity together (docs/cavitation.md: starting from the converged flooded
    # film instead compiled and ran longer for the same solution).
    p = start.pressure(
        flooded.grid, flooded.fg, flooded.rheology, flooded.u1, flooded.u2, settings.smoother
    )
    return p, None, jnp.asarray(0), jnp.asarray(False)


class _JFOState(eqx.Module):
    """Loop state of the semismooth Newton iteration."""

    k: Int[Array, ""]  # Newton steps taken
    p: Float[Array, "ny nx"]  # pressure, Pa
    s: Float[Array, "ny nx"]  # void fraction
    r: Float[Array, "ny nx"]  # mass residual, m^3/s
    phi: Float[Array, "ny nx"]  # Fischer-Burmeister residual
    merit: Float[Array, ""]
    guess: Any  # film wall stresses (warm start of the film solves), or None
    linear_steps: Int[Array, ""]
    film_ok: Bool[Array, ""]
    ok: Bool[Array, ""]  # last line search accepted a step (and the start was finite)
    mark: Float[Array, ""]  # merit at the last halving (stall stop)
    stall: Int[Array, ""]  # steps since the last halving
    local: Bool[Array, ""]  # the steps linearise min(a, b) (a warm start)
    fallback: Bool[Array, ""]  # a min step failed: Fischer-Burmeister to the end


class _JFOTrial(eqx.Module):
    p: Float[Array, "ny nx"]
    s: Float[Array, "ny nx"]
    r: Float[Array, "ny nx"]
    phi: Float[Array, "ny nx"]
    merit: Float[Array, ""]
    film_ok: Bool[Array, ""]


def _newton(flooded: _Flooded, settings: NewtonSettings, p_cav, start: AbstractStart):
    grid = flooded.grid
    shape = grid.shape
    n_cells = shape[0] * shape[1]
    krylov = settings.krylov
    p_fl, guess0, lin0, warm = _start(flooded, settings, start)
    P = jnp.maximum(jnp.max(jnp.abs(p_fl)), 1e-30)
    mass, comp, c, um = _system(flooded, P, p_cav)
    b = divergence(grid, c, jnp.zeros(flooded.fg.hy.shape[1:], c.dtype))
    bn = jnp.linalg.norm(b)
    bn = jnp.where(bn > 0, bn, 1.0)
    diag, off = _transport_coefficients(grid, c, um)

    def merit(r, phi):
        return jnp.sqrt((jnp.linalg.norm(r) / bn) ** 2 + jnp.sum(phi**2) / n_cells)

    p0 = jnp.maximum(p_fl, p_cav)
    # A warm start may be a JFO solution, whose cavity sits at p_c up to the tolerance: those
    # cells start void too.
    void0 = jnp.where(warm, p_fl <= p_cav + settings.rtol * P, p_fl < p_cav)
    s_void = jnp.full(shape, _VOID_START)
    if start.warm and start.void_field is not None:
        # the given void fraction (e.g. the previous solution's): a cavity whose extent and
        # liquid content are already close, instead of 0.1 everywhere in it
        s_void = jnp.where(warm, jnp.clip(start.void_field, 0.0, 1.0), s_void)
    s0 = jnp.where(void0, s_void, 0.0)
    r0, (g0, film0) = mass(p0, s0, guess0)
    phi0 = comp(p0, s0)
    m0 = merit(r0, phi0)

    def done(r, phi):
        return (jnp.linalg.norm(r) <= settings.rtol * bn) & (
            jnp.sqrt(jnp.sum(phi**2) / n_cells) <= settings.rtol
        )

    def cond(st: _JFOState):
        return (
            (st.k < settings.max_newton)
            & ~done(st.r, st.phi)
            & st.ok
            & (st.stall < settings.max_stall)
        )

    def body(st: _JFOState):
        p, s = st.p, st.s
        # From a warm start the steps linearise min(a, b) instead of Fischer-Burmeister
        # (module notes) until a min step fails its line search: the merit and the stall
        # count restart from Fischer-Burmeister's value there.
        local = st.local & ~st.fallback
        switch = local != st.local
        phi = comp(p, s, local)
        mk = merit(st.r, phi)
        mark0 = jnp.where(switch, mk, st.mark)
        stall0 = jnp.where(switch, 0, st.stall)
        guess, Kx, Ky, jp = flooded.linear(p, st.guess)
        jvp = _mass_jacobian(grid, jp, c, um)
        pcell, Dp, ep, Ds, es = _elimination(p, s, phi, P, p_cav, local)
        precond = _block_preconditioner(
            grid, Kx, Ky, pcell, diag, off, um, settings.smoother, transpose=False
        )
        rhs = -st.r - jvp(ep, es)
        # The linear residual becomes the next mass residual, so the solve must reach
        # 0.5 rtol ||b|| in absolute terms: relative to ||rhs||, not to the merit. Near the
        # solution ||rhs|| is dominated by the eliminated complementarity rows (P phi / dphi_a
        # on void cells) and can be 50x the merit; a floor of rtol / merit then let each step
        # trade mass residual for complementarity and Newton stalled at a few rtol. For the
        # same reason the forcing applies to the merit's scale, mk ||b||, not to ||rhs||.
        rn = jnp.linalg.norm(rhs)
        rn = jnp.where(rn > 0, rn, 1.0)
        floor = 0.5 * settings.rtol * bn / rn
        scale = jnp.minimum(mk * bn / rn, 1.0)
        eta_k = jnp.minimum(start.forcing(mk, m0, 1.0), _ETA_MAX) * scale
        eta_k = jnp.clip(jnp.maximum(eta_k, floor), 1e-12, _ETA_MAX)
        lin = krylov.solve(lambda v: jvp(Dp * v, Ds * v), rhs, precond, eta_k)
        y = jnp.where(jnp.isfinite(lin.x), lin.x, 0.0)
        dp, ds = Dp * y + ep, Ds * y + es

        def evaluate(t):
            p_t, s_t = p + t * dp, s + t * ds
            r_t, (_, film_t) = mass(p_t, s_t, guess)
            phi_t = comp(p_t, s_t, local)
            m_t = merit(r_t, phi_t)
            return m_t, _JFOTrial(p_t, s_t, r_t, phi_t, m_t, film_t)

        # a failed line search ends the iteration at its last trial
        ls = backtracking(
            evaluate,
            mk,
            _JFOTrial(p, s, st.r, phi, mk, st.film_ok),
            max_trials=settings.max_backtracks,
        )
        # A min step that finds no decrease is not taken: the next steps are
        # Fischer-Burmeister's from the same iterate.
        retreat = local & ~ls.accepted
        new = jax.tree.map(
            lambda a, b: jnp.where(retreat, a, b),
            _JFOTrial(p, s, st.r, phi, mk, st.film_ok),
            ls.out,
        )
        mark, stall = stall_update(new.merit, mark0, stall0)
        return _JFOState(
            k=st.k + 1,
            p=new.p,
            s=new.s,
            r=new.r,
            phi=new.phi,
            merit=new.merit,
            guess=guess,
            linear_steps=st.linear_steps + lin.steps,
            film_ok=new.film_ok,
            ok=ls.accepted | retreat,
            mark=mark,
            stall=stall,
            local=local,
            fallback=st.fallback | retreat,
        )

    init = _JFOState(
        k=jnp.asarray(0),
        p=p0,
        s=s0,
        r=r0,
        phi=phi0,
        merit=m0,
        guess=g0,
        linear_steps=jnp.asarray(lin0),
        film_ok=film0,
        ok=jnp.isfinite(m0),
        mark=m0,
        stall=jnp.asarray(0),
        local=jnp.asarray(warm),
        fallback=jnp.asarray(False),
    )
    st = jax.lax.while_loop(cond, body, init)
    p, s, r, phi = st.p, st.s, st.r, st.phi
    rel = jnp.linalg.norm(r) / bn
    crms = jnp.sqrt(jnp.sum(phi**2) / n_cells)
    physical = jnp.all((s >= -_VOID_SLACK) & (s <= 1.0 + _VOID_SLACK))
    finite = jnp.isfinite(rel) & jnp.isfinite(crms)
    met = finite & done(r, phi)
    converged = met & physical
    result = first_failure(
        (converged & st.film_ok, RESULTS.successful),
        (~finite, RESULTS.nonfinite),
        (~st.film_ok, RESULTS.film_failed),
        (met, RESULTS.outside_bounds),
        (~st.ok, RESULTS.line_search_failed),
        (st.stall >= settings.max_stall, RESULTS.stalled),
        (True, RESULTS.max_steps_reached),
    )
    out = JFOResult(p, s, p_fl, st.k, st.linear_steps, rel, crms, result)
    return out, (P, st.guess)


@eqx.filter_custom_vjp
def _solve(diff, grid, quad, settings, newtonian, start):
    fg, rheology, u1, u2, p_cav = diff
    return _newton(_Flooded(grid, fg, rheology, u1, u2, quad, newtonian), settings, p_cav, start)[0]


@_solve.def_fwd
def _solve_fwd(perturbed, diff, grid, quad, settings, newtonian, start):
    del perturbed
    fg, rheology, u1, u2, p_cav = diff
    out, (P, guess) = _newton(
        _Flooded(grid, fg, rheology, u1, u2, quad, newtonian), settings, p_cav, start
    )
    return out, (out.pressure, out.void_fraction, P, guess)


@_solve.def_bwd
def _solve_bwd(residuals, grad_obj, perturbed, diff, grid, quad, settings, newtonian, start):
    del perturbed, start
    p, s, P, guess = residuals
    p_bar = grad_obj.pressure
    s_bar = grad_obj.void_fraction
    zeros = jnp.zeros_like(p)
    p_bar = zeros if p_bar is None else p_bar
    s_bar = zeros if s_bar is None else s_bar
    fg, rheology, u1, u2, p_cav = diff

    def mass_of(d, q, v):
        fg_, rh_, u1_, u2_ = d
        mass, _, _, _ = _system(_Flooded(grid, fg_, rh_, u1_, u2_, quad, newtonian), P, p_cav)
        return mass(q, v, guess)

    um = 0.5 * (u1 + u2)
    c = couette_flux(fg, u1, u2)
    _, Kx, Ky, jp = _Flooded(grid, fg, rheology, u1, u2, quad, newtonian).linear(p, guess)
    jt = jax.linear_transpose(_mass_jacobian(grid, jp, c, um), p, s)
    phi = fischer_burmeister((p - p_cav) / P, s)
    pcell, Dp, _, Ds, _ = _elimination(p, s, phi, P, p_cav)
    diag, off = _transport_coefficients(grid, c, um)
    precond = _block_preconditioner(
        grid, Kx, Ky, pcell, diag, off, um, settings.smoother, transpose=True
    )

    def kt(v):
        gp, gs = jt(v)
        return Dp * gp + Ds * gs

    lam = settings.krylov.solve(kt, Dp * p_bar + Ds * s_bar, precond, 1e-10).x
    flow = (fg, rheology, u1, u2)
    diff_arrays, diff_static = eqx.partition(flow, eqx.is_inexact_array)
    _, vjp_d = jax.vjp(lambda da: mass_of(eqx.combine(da, diff_static), p, s)[0], diff_arrays)
    (g,) = vjp_d(-lam)
    # Complementarity multiplier (module notes) and the cavity pressure's gradient.
    gp, gs = jt(lam)
    da, db = _fb_partials((p - p_cav) / P, s)
    mu = jnp.where(
        pcell,
        (s_bar - gs) / jnp.where(pcell, db, 1.0),
        P * (p_bar - gp) / jnp.where(pcell, 1.0, da),
    )
    g_cav = jnp.sum(mu * da) / P
    return g + (g_cav if eqx.is_inexact_array(p_cav) else None,)


@eqx.filter_jit
def _solve_jit(diff, grid, quad, settings, newtonian, start):
    return _solve(diff, grid, quad, settings, newtonian, start)


def solve_jfo(
    grid: Grid,
    fg: FaceGaps,
    rheology: Any,
    u1: Float[Array, ""] | float,
    u2: Float[Array, ""] | float,
    *,
    quadrature: FilmQuadrature = FilmQuadrature(),
    settings: NewtonSettings = NewtonSettings(),
    cavitation_pressure: Float[Array, ""] | float = 0.0,
    throw: bool = True,
    initial_pressure: Float[Array, "ny nx"] | None = None,
    initial_void_fraction: Float[Array, "ny nx"] | None = None,
) -> JFOResult:
    """Solve the film with the mass-conserving JFO cavitation condition (module notes).

    **Arguments:**

    - `grid`: the :class:`~jaxwear._macro.grid.Grid` (m).
    - `fg`: the :class:`~jaxwear._macro.geometry.FaceGaps` (m).
    - `rheology`: a Newtonian one takes the linear flooded residual (no viscosity iteration).
    - `u1`, `u2`: velocities along +x, m/s, ``u1 + u2`` nonzero (the Couette flow carries the
      liquid through a cavity).
    - `quadrature`: the :class:`~jaxwear._macro.film.FilmQuadrature` across the film.
    - `settings`: :class:`~jaxwear._macro.reynolds.generalised.NewtonSettings`.
    - `cavitation_pressure`: Pa, gauge, <= 0: the pressure inside a cavity (0 = ambient, the
      counterpart of the thesis's ``p+``); differentiable, and its values do not recompile.
    - `throw`: raise (with the message of the solution's `result`) on failure.
    - `initial_pressure`: Pa, ``(ny, nx)``, or None: start of the iteration instead of the
      flooded solve (a warm start: void fraction 0.1 where it is at or below the cavity
      pressure, 0 elsewhere); not differentiated (``stop_gradient``), and changing its values
      does not recompile. An identically zero field carries no cavity and no pressure scale:
      the solve then starts cold, as with None.
    - `initial_void_fraction`: -, ``(ny, nx)``, in [0, 1], or None: with `initial_pressure`,
      the void fraction the cells at or below the cavity pressure start from instead of 0.1
      (e.g. the previous solution's `void_fraction`, with its `pressure`); not differentiated.

    **Returns:** :class:`JFOResult`.
    """
    u1 = jnp.asarray(u1, jnp.float64)
    u2 = jnp.asarray(u2, jnp.float64)
    # on the host: inside a trace, even u1 + u2 of two constants is a tracer
    if is_concrete((u1, u2)) and float(u1) + float(u2) == 0.0:
        raise ValueError(
            "mass-conserving cavitation needs a Couette flow: "
            f"u1 + u2 = {float(u1) + float(u2)} m/s "
            "must be nonzero (the liquid in a cavity is carried by (u1 + u2)/2)"
        )
    p_cav = jnp.asarray(cavitation_pressure, jnp.float64)
    check_cavitation_pressure(p_cav)
    p_init = check_initial_pressure(grid, initial_pressure)
    s_init = check_initial_void_fraction(grid, initial_void_fraction, p_init)
    start = settings.start if p_init is None else WarmStart(p_init, s_init)
    out = _solve_jit(
        (fg, rheology, u1, u2, p_cav),
        grid,
        quadrature,
        settings,
        bool(getattr(rheology, "is_newtonian", False)),
        start,
    )
    if throw:
        p = raise_if_failed(out.pressure, out.result, "mass-conserving (JFO) Reynolds solve")
        out = eqx.tree_at(lambda o: o.pressure, out, p)
    return out


def check_initial_void_fraction(grid: Grid, initial_void_fraction, initial_pressure):
    """`initial_void_fraction` as a float64 array of the grid's shape (or None); `ValueError`
    naming it for a wrong shape, values outside [0, 1] (when concrete), or no pressure."""
    if initial_void_fraction is None:
        return None
    if initial_pressure is None:
        raise ValueError(
            "initial_void_fraction is given without initial_pressure: a warm start needs both "
            "(the void fraction of the cells at or below the cavity pressure of that pressure)"
        )
    s0 = jnp.asarray(initial_void_fraction, jnp.float64)
    if s0.shape != tuple(grid.shape):
        raise ValueError(
            f"initial_void_fraction has shape {s0.shape}; it must be the grid's cell shape "
            f"(ny, nx) = {tuple(grid.shape)}"
        )
    if is_concrete(s0):
        lo, hi = float(jnp.min(s0)), float(jnp.max(s0))
        # a converged solution's void fraction lies in [0, 1] to within 1e-6 (its test)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo >= -1e-6 and hi <= 1.0 + 1e-6):
            raise ValueError(
                f"initial_void_fraction spans [{lo}, {hi}]; it must be finite and in [0, 1] "
                "(the part of the gap not filled with liquid; 1e-6 either side is accepted and "
                "clipped, as a converged solution's)"
            )
    return s0


def check_cavitation_pressure(value) -> None:
    """``ValueError`` unless the (concrete) cavity pressure is a finite scalar <= 0 Pa."""
    if jnp.ndim(value) != 0:
        raise ValueError(
            f"cavitation_pressure has shape {jnp.shape(value)}; it must be a "
            "scalar gauge pressure in Pa, <= 0"
        )
    if is_concrete(value) and not (float(value) <= 0.0 and math.isfinite(float(value))):
        raise ValueError(
            f"cavitation_pressure = {float(value)!r} Pa must be finite and <= 0 (gauge "
            "pressure in a cavity; the domain boundary is at the ambient pressure 0, which a "
            "cavity pressure above it would cavitate)"
        )

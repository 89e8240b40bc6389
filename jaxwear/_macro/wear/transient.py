"""The wear transient: worn depth per cell integrated in time with diffrax (B.3.2, Fig. B-24).

State: the worn depth ``w`` of the matrix per cell, ``(ny, nx)``, m. Vector field (quasi-steady,
B.3.2: the film adapts instantly to the surface): solve the film for the current gap
(:func:`~jaxwear._macro.reynolds.problem.solve_reynolds`), read the wearing pressure (``p+`` or
JFO's pressure) and the slip of a debris grain at ``z = h - R_d`` (B.33–B.35), and apply the wear
law on the exposed matrix (B.44b); zero on the diamond (B.44a). The diamond does not wear. How
the matrix gives way to the pyramid (`exposure`, :data:`EXPOSURES`):

- ``"continued"`` (default): the state ``w`` is the matrix level, integrated with the matrix's
  rate everywhere, also under the pyramid where it is bare; the surface is
  ``min(h_c0 + w, h_D + delta_D)`` point by point (the film's face points, the measures). In
  the continuum this is the same surface (a bared point stays bare: ``w`` only grows), and the
  level is smooth across the border of the exposed pyramid, so the border moves continuously
  within the cells (docs/wear.md: the crater's PWR converges with it);
- ``"cell"`` (the former): a cell whose centre reaches the pyramid stops wearing, ``w`` is
  capped per cell at ``cap = max(h_D + delta_D - h_c0, 0)`` (at the cell centre) and the film
  sees ``min(w, cap)``;
- ``"fraction"``: a cell's rate is weighted by its matrix fraction (:func:`matrix_fraction`,
  the exact pyramid footprint within the cell at its level), capped at its deepest corner.

:attr:`WearSolution.worn` is ``min(w, cap)`` in every case, :attr:`WearSolution.level` the state.

The vector field is a pure, jit-compiled function of ``(problem, law, w)``: gradients flow to
the rheology, the gap's parameters, the velocities and the wear law's parameters through the
film's implicit gradients, and through time by diffrax's adjoint (default
``RecursiveCheckpointAdjoint``, checkpointed reverse mode over the accepted steps).

Solver: the problem is not stiff (see :func:`wear_stiffness` and docs/wear.md: the spectral
radius of ``d rate / d w`` times the 761 s of the case is of order 1), so the default is
diffrax's explicit adaptive ``Bosh3`` (3 film solves a step, FSAL) with a PID controller on the
RMS of the worn depth. An implicit solver would need forward-mode derivatives of the film
solve, which its implicit gradient (a custom VJP) does not provide.

Warm start (``warm_start=True``, default): each step's film solves start from the film of the
previous accepted step: its pressure (the film's own, not the wearing ``p+``: the negative lobe
is kept) and, with JFO, its void fraction (``solve_reynolds(initial_pressure=...,
initial_void_fraction=...)``; from the pressure alone JFO would restart every cavity cell at a
void fraction of 0.1).
diffrax's vector field is a pure function of ``(t, y, args)``, so the film travels with the
state: ``y = (w, aux)``, ``aux`` of shape ``(2, ny, nx)`` (pressure, void fraction), and the
field returns ``(rate, (p, s))``; :class:`_WarmStarted` wraps the Runge–Kutta solver, reads
``(aux1 - aux0) / dt`` after a step (the step's weighted mean stage film), hands it to the
next step's stages through ``args``, and zeroes ``aux``'s error so that the step control sees
the worn depth only. The first step starts from ``p = 0`` (Newton's first step from there is
the Couette start; JFO starts cold). A warm JFO solve that fails is redone cold
(:func:`_warm_jfo_settings`; a safety net, measured in docs/wear.md). No gradient flows through
a start (it only changes the iterate, not the converged pressure, within the film's tolerance).

Failures are reported: a film that does not converge gives a NaN rate, which diffrax rejects
(the step shrinks); an integration that cannot proceed, or that stops because the diamond is
exposed beyond ``max_protrusion`` (default half the diamond, ``L_D / 2``: it would be pulled
out), sets ``result`` and raises with ``throw=True``.
"""

from __future__ import annotations

import dataclasses
import warnings

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ..._numerics.results import RESULTS
from ..._validation import check_finite, check_nonnegative, check_positive, is_concrete
from ..cavitation import AbstractCavitation, NoCavitation
from ..film import FilmQuadrature
from ..reynolds.generalised import NewtonSettings
from ..reynolds.problem import ReynoldsProblem, solve_reynolds
from .base import AbstractWearLaw
from .measures import clearance_height, protrusion_height, wear_rate_per_distance

__all__ = ["EXPOSURES", "WearFields", "WearSolution", "matrix_fraction", "solve_wear",
           "wear_fields", "wear_stiffness"]

#: How a cell's matrix gives way to the pyramid (module notes, docs/wear.md): "continued"
#: (default), "cell", "fraction". Held as data (an index), so all three share one program.
EXPOSURES = ("continued", "cell", "fraction")


class WearFields(eqx.Module):
    """The vector field and what it is made of, at one worn state (arrays ``(ny, nx)``).

    - `rate`: ``dw/dt``, m/s (0 on the diamond; NaN everywhere if the film failed).
    - `pressure`: the wearing pressure, Pa. `slip_speed`: ``|v_r|`` at ``z = h - R_d``, m/s.
    - `specific_wear_rate`: ``k_w``, 1/Pa. `attack_angle`: rad (NaN for laws without one).
    - `matrix`: exposed matrix (wears). `saturated`: attack angle capped at pi/2.
    - `worn`: the capped worn depth the film saw, m. `film_converged`, `newton_steps`: scalars.
    - `hardness_exceeded`: scalar, the peak wearing pressure is above the law's hardness
      (:meth:`~jaxwear._macro.wear.base.AbstractWearLaw.hardness`, ``H*``): the matrix would
      yield, so the rigid-surface film (and a wear law calibrated below ``H*``) is not valid
      there. A flag, not an error: it is computed inside the transient's compiled program.
    - `matrix_fraction`: the part of each cell's area where the matrix, at the cell's level,
      lies above the pyramid (:func:`matrix_fraction`; -). `level_rate`: the derivative of
      the transient's state, m/s: `rate` for ``"cell"`` and ``"fraction"``, the continued
      matrix's rate (also under the exposed diamond) for ``"continued"``.
    - `film_pressure`: the film's own pressure, Pa (negative where ``NoCavitation`` cuts it to
      ``p+``). `void_fraction`: JFO's ``1 - theta`` (-; 0 without a cavitation model). The two
      warm-start the next film solve of a transient.
    """

    rate: Array
    pressure: Array
    slip_speed: Array
    specific_wear_rate: Array
    attack_angle: Array
    matrix: Array
    saturated: Array
    worn: Array
    film_converged: Array
    newton_steps: Array
    film_pressure: Array
    void_fraction: Array
    hardness_exceeded: Array
    matrix_fraction: Array
    level_rate: Array

    def saturated_fraction(self, area) -> Array:
        """Fraction of the wearing area (matrix, ``p > 0``; `area` in m^2 per cell) saturated."""
        wearing = self.matrix & (self.pressure > 0.0)
        total = jnp.sum(jnp.where(wearing, area, 0.0))
        return jnp.sum(jnp.where(wearing & self.saturated, area, 0.0)) / jnp.where(
            total > 0, total, 1.0)


def worn_cap(problem: ReynoldsProblem) -> Array:
    """Per-cell cap of the worn depth, ``max(h_D + delta_D - h_c0, 0)`` at cell centres (m)."""
    X, Y = problem.grid.meshgrid()
    diamond = problem.gap(X, Y, jnp.ones_like(X))  # the matrix pushed 1 m away: diamonds only
    return jnp.maximum(diamond - problem.gap.matrix(X, Y), 0.0)


def worn_cap_max(problem_or_grid, gap=None) -> Array:
    """Per-cell largest cap over the cell (m): the pyramid's depth at the cell's corner farthest
    down the pyramid, where ``"fraction"`` exposure caps the worn depth (its matrix fraction is
    0 there). Cells the pyramid does not reach have no cap (``+inf``)."""
    grid, gap = _grid_gap(problem_or_grid, gap)
    xf, yf = grid.x_faces, grid.y_faces
    corners = []
    for xs in (xf[:-1], xf[1:]):
        for ys in (yf[:-1], yf[1:]):
            X, Y = jnp.meshgrid(xs, ys)
            corners.append(gap(X, Y, jnp.ones_like(X)) - gap.matrix(X, Y))
    top = jnp.max(jnp.stack(corners), axis=0)
    return jnp.where(top > 0.0, top, 0.0)


def _grid_gap(problem_or_grid, gap):
    if gap is None:
        return problem_or_grid.grid, problem_or_grid.gap
    return problem_or_grid, gap


def _section_area(x0, x1, y0, y1, a, b, c, xv):
    """Area (m^2) of the rectangle ``[x0, x1] x [y0, y1]`` inside the convex quadrilateral
    ``a_k x + b_k y <= c_k`` (k = 0..3; no edge with ``a_k`` or ``b_k = 0``) with vertices at
    x = `xv` (4 of them): the integral over x of the length of the y-section, piecewise linear in x
    between breakpoints (the vertices' x, the x where an edge crosses ``y0`` or ``y1``, the
    rectangle's sides), so the trapezoid rule over the sorted breakpoints is exact."""
    def length(x):
        hi = jnp.full_like(x, jnp.inf)
        lo = jnp.full_like(x, -jnp.inf)
        for k in range(4):
            bound = (c[k] - a[k] * x) / b[k]
            hi = jnp.where(b[k] > 0, jnp.minimum(hi, bound), hi)
            lo = jnp.where(b[k] < 0, jnp.maximum(lo, bound), lo)
        # outside the polygon's x-range the bounds cross (hi < lo): a zero length
        return jnp.maximum(jnp.minimum(y1, hi) - jnp.maximum(y0, lo), 0.0)

    pts = [x0, x1, *xv]
    for k in range(4):
        for yk in (y0, y1):
            pts.append((c[k] - b[k] * yk) / a[k])
    pts = [jnp.clip(jnp.broadcast_to(q, jnp.broadcast_shapes(jnp.shape(x0), jnp.shape(y0))),
                    x0, x1) for q in pts]
    xs = jnp.sort(jnp.stack(pts), axis=0)
    ls = length(xs)
    return jnp.sum(0.5 * (ls[1:] + ls[:-1]) * (xs[1:] - xs[:-1]), axis=0)


def matrix_fraction(problem_or_grid, gap=None, level=None) -> Array:
    """Part of each cell's area where the matrix at depth `level` lies above the pyramid (-).

    The matrix surface ``h_c0 + level`` (level in m, ``(ny, nx)``, constant over each cell)
    hides the pyramid of B.25 where ``(|x'| + |y'|) tan(beta) + delta_D > h_c0 + level``; the
    exposed footprint is the square ``|x'| + |y'| <= r``, ``r = (h_c0 + level - delta_D) /
    tan(beta)`` in the diamond's axes (any in-plane angle). Its area inside each cell is exact
    (module :func:`_section_area`), so the fraction moves continuously, and differentiably,
    with the level. Several diamonds: their footprints are assumed disjoint.
    **Arguments:** a problem (or a grid and a gap), `level` (m; default 0).
    """
    grid, gap = _grid_gap(problem_or_grid, gap)
    lev = jnp.zeros(grid.shape) if level is None else jnp.asarray(level, jnp.float64)
    x0, x1 = grid.x_faces[None, :-1], grid.x_faces[None, 1:]
    y0, y1 = grid.y_faces[:-1, None], grid.y_faces[1:, None]
    covered = jnp.zeros(grid.shape)
    for d in gap.diamonds:
        r = jnp.maximum((gap.h_c0 + lev - d.delta_D) / d.tan_beta, 0.0)
        # half-planes s1 x' + s2 y' <= r, in the domain's axes (x' = c dx + s dy, y' = -s dx +
        # c dy); a tiny tilt keeps every edge off b_k = 0 (an angle of pi/4 + k pi/2), exact
        # to rounding
        ang = d.angle + jnp.where(jnp.abs(jnp.cos(2 * d.angle)) < 1e-9, 1e-9, 0.0)
        cs, sn = jnp.cos(ang), jnp.sin(ang)
        a, b, c = [], [], []
        for s1, s2 in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            a.append(s1 * cs - s2 * sn)
            b.append(s1 * sn + s2 * cs)
            c.append(r + a[-1] * d.x0 + b[-1] * d.y0)
        # the square's vertices (x', y') = (+-r, 0), (0, +-r) lie at x = x0 + c x' - s y'
        xv = [d.x0 + r * cs, d.x0 - r * cs, d.x0 - r * sn, d.x0 + r * sn]
        area = _section_area(x0, x1, y0, y1, a, b, c, xv)
        covered = covered + jnp.where(r > 0.0, area, 0.0)
    return jnp.clip(1.0 - covered / grid.cell_area, 0.0, 1.0)


def _safe_hypot(a, b):
    r2 = a * a + b * b
    pos = r2 > 0.0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, r2, 1.0)), 0.0)


def wear_fields(
    problem: ReynoldsProblem,
    law: AbstractWearLaw,
    worn=None,
    *,
    cavitation: AbstractCavitation = NoCavitation(),
    quadrature: FilmQuadrature = FilmQuadrature(),
    settings: NewtonSettings = NewtonSettings(),
    initial_pressure=None,
    initial_void_fraction=None,
    exposure="continued",
) -> WearFields:
    """Film solve + wear law at worn depth `worn` (m, ``(ny, nx)``; default ``problem.worn`` or 0).

    **Arguments:** `problem` (its `gap` must be a :class:`~jaxwear._macro.geometry.Gap`),
    `law` (:class:`~jaxwear._macro.wear.base.AbstractWearLaw`), `worn`; the film's strategies
    by keyword as in :func:`~jaxwear._macro.reynolds.problem.solve_reynolds`, including its
    warm start `initial_pressure` (Pa, ``(ny, nx)``, or None) and, with JFO, its
    `initial_void_fraction` (-). `exposure`: how the matrix gives way to the pyramid, one of
    :data:`EXPOSURES` (or its index as an array, as the transient passes it): `worn` is the
    continued matrix level for ``"continued"`` (it may exceed the cap under the exposed
    diamond), the capped depth otherwise (module notes).

    **Returns:** :class:`WearFields`. Differentiable; never raises on a failed film (the rate
    is NaN and `film_converged` false). A `worn` of another shape than the grid's cells, or
    with a negative or non-finite depth, is refused (``ValueError``; checked when `worn` is
    concrete, i.e. outside ``jit``). Called outside ``jit``, a film whose peak wearing pressure
    exceeds the law's hardness also warns (``RuntimeWarning``); inside, see
    `hardness_exceeded`.
    """
    if worn is None:
        worn = problem.worn if problem.worn is not None else jnp.zeros(problem.grid.shape)
    if jnp.shape(worn) != tuple(problem.grid.shape):
        raise ValueError(f"worn has shape {jnp.shape(worn)}; it must be the grid's cell shape "
                         f"(ny, nx) = {tuple(problem.grid.shape)} (worn depth, m, each >= 0)")
    check_nonnegative("worn", worn, "m")  # skipped under tracing (the transient's own states)
    mode = _exposure_index(exposure)
    cap = worn_cap(problem)
    level = jnp.maximum(jnp.asarray(worn, jnp.float64), 0.0)
    w = jnp.minimum(level, cap)
    # what the film sees at its face points, min(h_c0 + interpolated depth, pyramid): the
    # continued level (smooth across the border), the depth capped at the cell's deepest
    # corner ("fraction") or at its centre ("cell")
    seen = jnp.where(mode == 0, level,
                     jnp.where(mode == 2, jnp.minimum(level, worn_cap_max(problem)), w))
    film = ReynoldsProblem(problem.grid, problem.gap, problem.rheology, problem.u1, problem.u2,
                           worn=seen, n_quad=problem.n_quad)
    sol = solve_reynolds(film, cavitation=cavitation, quadrature=quadrature, settings=settings,
                         throw=False, initial_pressure=initial_pressure,
                         initial_void_fraction=initial_void_fraction)
    p = sol.wear_pressure
    u, v = sol.velocity_at_depth(law.R_d)
    slip = _safe_hypot(problem.u2 - u, -v)
    matrix = w < cap  # the capped depth: where worn < cap, w = max(worn, 0) < cap as well
    ok = sol.converged & jnp.all(jnp.isfinite(p))
    frac = matrix_fraction(problem, None, level)
    local = law.rate(p, slip)
    rate = jnp.where(mode == 2, frac * local, jnp.where(matrix, local, 0.0))
    rate = jnp.where(ok, rate, jnp.nan)
    level_rate = jnp.where(mode == 0, jnp.where(ok, local, jnp.nan), rate)
    above = sol.exceeds(law.hardness())
    f = WearFields(rate, p, slip, law.specific_wear_rate(p), law.attack_angle(p), matrix,
                   law.saturated(p), w, ok, sol.newton_steps, sol.pressure, sol.void_fraction,
                   above, frac, level_rate)
    if is_concrete(above) and bool(above):
        warnings.warn(f"the film's peak wearing pressure {float(jnp.max(p)):.4g} Pa exceeds the "
                      f"wear law's hardness {float(law.hardness()):.4g} Pa: the matrix would "
                      "yield, the rigid-surface film is not valid there", RuntimeWarning,
                      stacklevel=2)
    return f


def _exposure_index(exposure):
    if isinstance(exposure, str):
        if exposure not in EXPOSURES:
            raise ValueError(f"exposure = {exposure!r} must be one of {EXPOSURES}")
        return jnp.asarray(EXPOSURES.index(exposure))
    return jnp.asarray(exposure)


_WARM_STALL = 3


def _warm_jfo_settings(settings: NewtonSettings) -> NewtonSettings:
    """The settings of a warm JFO attempt: `settings` with at most `_WARM_STALL` non-halving
    Newton steps before it gives up (and the film is solved cold)."""
    return dataclasses.replace(settings, max_stall=min(settings.max_stall, _WARM_STALL))


class _TransientArgs(eqx.Module):
    """What the wear transient's vector field reads (diffrax's `args`), by name.

    - `problem`, `law`, `cavitation`, `quadrature`, `settings`: as :func:`solve_wear`'s.
    - `limit`: the tip-to-matrix height at which the diamond counts as exposed, m.
    - `exposure`: the index of the exposure in :data:`EXPOSURES` (data: one program for all).
    - `warm`: start the film solves from the previous step's film (static).
    """

    problem: ReynoldsProblem
    law: AbstractWearLaw
    cavitation: AbstractCavitation
    quadrature: FilmQuadrature
    settings: NewtonSettings
    limit: Array
    exposure: Array
    warm: bool = eqx.field(static=True)


class _WarmArgs(eqx.Module):
    """The `args` :class:`_WarmStarted` hands its inner solver: the transient's own and the
    film the stages start from (``(2, ny, nx)``: pressure, Pa; void fraction, -)."""

    args: _TransientArgs
    start: Array


def _vector_field(t, y, args):
    if isinstance(args, _WarmArgs):  # from _WarmStarted
        args, p_start = args.args, args.start
    else:  # diffrax's own calls (term checks) with the plain args
        p_start = jnp.zeros_like(y[1])
    problem, law, cavitation = args.problem, args.law, args.cavitation
    quadrature, settings, warm = args.quadrature, args.settings, args.warm
    jfo_warm = warm and cavitation.mass_conserving
    void = p_start[1] if jfo_warm else None
    f = wear_fields(problem, law, y[0], cavitation=cavitation, quadrature=quadrature,
                    settings=_warm_jfo_settings(settings) if jfo_warm else settings,
                    initial_pressure=p_start[0] if warm else None, initial_void_fraction=void,
                    exposure=args.exposure)
    if jfo_warm:
        # A warm JFO solve that fails (a start too far from the solution: the line search
        # of its min-function steps finds no decrease) gives up after `_WARM_STALL`
        # non-halving steps and the film is solved cold. (The SF 32 % slurry's warm solves
        # used to stall here at every step, from the Fischer-Burmeister steps near the
        # cavity's border; see the JFO module notes.)
        f = jax.lax.cond(
            f.film_converged,
            lambda: f,
            lambda: wear_fields(problem, law, y[0], cavitation=cavitation,
                                quadrature=quadrature, settings=settings,
                                exposure=args.exposure),
        )
    aux = jnp.stack([f.film_pressure, f.void_fraction])
    return f.level_rate, jnp.where(jnp.isfinite(aux), aux, 0.0)


def _exposed(t, y, args, **kwargs):
    d = args.problem.gap.diamonds[0]
    # the surface, not the continued level (which runs on under the exposed diamond)
    surface = jnp.minimum(y[0], worn_cap(args.problem))
    return args.problem.gap.h_c0 + jnp.max(surface) - d.delta_D >= args.limit


def _worn_rms(scaled_error):
    """RMS of the worn depth's scaled error (the ``aux`` pressure carrier is not controlled)."""
    e = scaled_error[0]
    return jnp.sqrt(jnp.mean(e * e))


class _WarmStarted(dfx.AbstractAdaptiveSolver, dfx.AbstractWrappedSolver):
    """Carries the last step's mean stage pressure to the next step's film solves (notes)."""

    solver: dfx.AbstractSolver

    @property
    def term_structure(self):
        return self.solver.term_structure

    @property
    def interpolation_cls(self):  # pyright: ignore
        return self.solver.interpolation_cls

    @property
    def term_compatible_contr_kwargs(self):
        return self.solver.term_compatible_contr_kwargs

    def order(self, terms):
        return self.solver.order(terms)

    def error_order(self, terms):
        return self.solver.error_order(terms)

    def init(self, terms, t0, t1, y0, args):
        p0 = jnp.zeros_like(y0[1])
        return self.solver.init(terms, t0, t1, y0, _WarmArgs(args, p0)), p0

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        inner, p_start = solver_state
        y1, err, dense, inner, result = self.solver.step(terms, t0, t1, y0,
                                                         _WarmArgs(args, p_start), inner,
                                                         made_jump)
        dt = jnp.where(t1 > t0, t1 - t0, 1.0)
        p_next = jax.lax.stop_gradient((y1[1] - y0[1]) / dt)
        err = None if err is None else (err[0], jnp.zeros_like(err[1]))
        return y1, err, dense, (inner, p_next), result

    def func(self, terms, t0, y0, args):
        return self.solver.func(terms, t0, y0, _WarmArgs(args, jnp.zeros_like(y0[1])))


class WearSolution(eqx.Module):
    """Result of :func:`solve_wear`.

    - `ts (n,)`: saved times, s (inf after an early stop). `worn (n, ny, nx)`: worn depth of the
      matrix, m (capped at the diamond: ``min(w, cap)``). `level (n, ny, nx)`: the state, m: the
      matrix level continued under the exposed diamond (``exposure="continued"``; equal to
      `worn` where the matrix is exposed), else the state before the cap.
    - `exposure`: the exposure (one of :data:`EXPOSURES`).
    - `result`: a :class:`RESULTS` item. `stats`: diffrax's (``num_steps``,
      ``num_accepted_steps``, ``num_rejected_steps``).
    - `problem`, `law`, `cavitation`, `quadrature`, `settings`: what was solved.
    Methods: `protrusion_height()`, `clearance_height(distance)` (m, per saved time),
    `pwr(t_m)`, `cwr(t_m, distance)` (m of height per m of sliding), `sliding_distance` (m),
    `fields(i)` (:class:`WearFields` at saved time i, one film solve).
    """

    ts: Array
    worn: Array
    level: Array
    result: RESULTS
    stats: dict
    problem: ReynoldsProblem
    law: AbstractWearLaw
    cavitation: AbstractCavitation
    quadrature: FilmQuadrature
    settings: NewtonSettings
    exposure: str = eqx.field(static=True, default="continued")

    @property
    def sliding_distance(self) -> Array:
        """``|u2 - u1| t`` at the saved times, m."""
        return jnp.abs(self.problem.u2 - self.problem.u1) * self.ts

    def protrusion_height(self) -> Array:
        pr = self.problem
        return protrusion_height(pr.grid, pr.gap, self.worn, pr.u1, pr.u2)

    def clearance_height(self, distance=None) -> Array:
        pr = self.problem
        return clearance_height(pr.grid, pr.gap, self.worn, pr.u1, pr.u2, distance)

    def pwr(self, t_m: float = 367.0) -> float:
        """Protrusion wear rate, m/m (um/m = 1e-6), between 0 and `t_m` (s, a saved time)."""
        return wear_rate_per_distance(self.ts, self.protrusion_height(), self.problem.u1,
                                      self.problem.u2, t_m)

    def cwr(self, t_m: float = 367.0, distance=None) -> float:
        """Clearance wear rate, m/m, between 0 and `t_m`; clearance read `distance` upstream."""
        return wear_rate_per_distance(self.ts, self.clearance_height(distance),
                                      self.problem.u1, self.problem.u2, t_m)

    def fields(self, i: int) -> WearFields:
        return _fields_jit(self.problem, self.law, self.level[i], self.cavitation,
                           self.quadrature, self.settings, _exposure_index(self.exposure))


@eqx.filter_jit
def _fields_jit(problem, law, worn, cavitation, quadrature, settings, exposure="continued"):
    return wear_fields(problem, law, worn, cavitation=cavitation, quadrature=quadrature,
                       settings=settings, exposure=exposure)


def solve_wear(
    problem: ReynoldsProblem,
    law: AbstractWearLaw,
    t1,
    *,
    save_times=None,
    cavitation: AbstractCavitation = NoCavitation(),
    quadrature: FilmQuadrature = FilmQuadrature(),
    settings: NewtonSettings = NewtonSettings(),
    solver: dfx.AbstractAdaptiveSolver = dfx.Bosh3(),
    stepsize_controller: dfx.AbstractStepSizeController | None = None,
    dt0=None,
    adjoint: dfx.AbstractAdjoint = dfx.RecursiveCheckpointAdjoint(),
    max_steps: int = 256,
    max_protrusion=None,
    progress_meter: dfx.AbstractProgressMeter = dfx.NoProgressMeter(),
    warm_start: bool = True,
    exposure: str = "continued",
    throw: bool = True,
) -> WearSolution:
    """Integrate the worn depth from 0 to `t1` (see module notes).

    **Arguments:**

    - `problem`: the :class:`~jaxwear._macro.reynolds.problem.ReynoldsProblem` of the unworn
      (or `problem.worn`-worn) segment; its gap must be a :class:`~jaxwear._macro.geometry.Gap`
      with at least one diamond (tip of the first one: protrusion, clearance, exposure).
    - `law`: the wear law (:class:`~jaxwear._macro.wear.multiscale.MultiscaleWearLaw`,
      :class:`~jaxwear._macro.wear.archard.ArchardWearLaw`).
    - `t1`: end time, s (> 0).
    - `save_times`: times to save, s, finite, strictly increasing in [0, t1] (default
      ``[0, t1]``).
    - `cavitation`, `quadrature`, `settings`: the film's strategies (as ``solve_reynolds``).
    - `solver`: a diffrax adaptive solver (default ``Bosh3()``).
    - `stepsize_controller`: default ``PIDController(rtol=1e-3, atol=1e-8, norm=...)`` (atol
      in m of worn depth, RMS over the cells of the worn depth only); wrapped so that steps
      land on `save_times`. A controller of your own sees the state ``(w, aux)``: give it
      ``norm=jaxwear._macro.wear.transient._worn_rms`` to control the worn depth only.
    - `dt0`: first step, s, in ``(0, t1]`` (default ``t1 / 64``).
    - `adjoint`: diffrax adjoint (default ``RecursiveCheckpointAdjoint()``: memory grows with
      the log of the number of steps per checkpoint level, see diffrax).
    - `max_steps`: step budget (static).
    - `max_protrusion`: tip-to-matrix height at which the diamond counts as exposed, m
      (default the first diamond's ``L_D / 2``); the transient stops there.
    - `progress_meter`: e.g. ``diffrax.TextProgressMeter()`` for long runs.
    - `warm_start`: start each step's film solves from the previous step's pressure (static;
      default True; False: every film solve from its own default start).
    - `exposure`: how the matrix gives way to the pyramid (module notes): ``"continued"``
      (default: the state is the matrix level, integrated on under the exposed diamond; the
      surface is ``min(level, pyramid)`` point by point, so the border moves smoothly),
      ``"cell"`` (the former: a cell stops wearing when its centre reaches the pyramid) or
      ``"fraction"`` (a cell's rate weighted by its matrix fraction, capped at its deepest
      corner). A string here; held as data inside, so all three share one program.
    - `throw`: raise unless the result is successful (default); else flag it in `result`.

    **Returns:** :class:`WearSolution`.
    """
    check_positive("t1", t1, "s")
    if not getattr(problem.gap, "diamonds", ()):
        raise ValueError("problem.gap must be a Gap with a diamond (PyramidDiamond): the wear "
                         "transient measures protrusion from its tip")
    t1 = float(t1)
    ts = np.asarray([0.0, t1] if save_times is None else save_times, float)
    check_finite("save_times", ts, "s")
    if dt0 is not None:
        check_positive("dt0", dt0, "s")
        if is_concrete(dt0) and float(dt0) > t1:
            raise ValueError(f"dt0 = {float(dt0):.6g} s is out of range: valid range is (0, t1 "
                             f"= {t1:.6g}] s")
    if ts.ndim != 1 or ts.size < 1 or np.any(np.diff(ts) <= 0) or ts[0] < 0 or ts[-1] > t1:
        raise ValueError(f"save_times = {ts.tolist()} s must be strictly increasing in [0, t1 = "
                         f"{t1}] s")
    if stepsize_controller is None:
        stepsize_controller = dfx.PIDController(rtol=1e-3, atol=1e-8, norm=_worn_rms)
    # steps land on the save times, so saved depths are step values, never a dense-output
    # interpolant (which can dip between two steps where a cell reaches its cap)
    controller = dfx.ClipStepSizeController(stepsize_controller, step_ts=jnp.asarray(ts))
    limit = problem.gap.diamonds[0].b if max_protrusion is None else max_protrusion
    check_positive("max_protrusion", limit, "m")
    worn0 = problem.worn if problem.worn is not None else jnp.zeros(problem.grid.shape)
    mode = _exposure_index(exposure)
    args = _TransientArgs(problem, law, cavitation, quadrature, settings,
                          jnp.asarray(limit, jnp.float64), mode, bool(warm_start))
    y0 = (jnp.asarray(worn0, jnp.float64), jnp.zeros((2, *problem.grid.shape)))
    sol = dfx.diffeqsolve(
        dfx.ODETerm(_vector_field), _WarmStarted(solver), t0=0.0, t1=t1,
        dt0=t1 / 64 if dt0 is None else dt0, y0=y0, args=args,
        saveat=dfx.SaveAt(ts=jnp.asarray(ts), fn=_save_worn), stepsize_controller=controller,
        adjoint=adjoint, max_steps=max_steps, event=dfx.Event(_exposed),
        progress_meter=progress_meter, throw=False)
    exposed = jnp.any(sol.event_mask) if sol.event_mask is not None else jnp.asarray(False)
    ok = sol.result == dfx.RESULTS.successful
    result = RESULTS.where(exposed, RESULTS.diamond_exposed,
                           RESULTS.where(ok, RESULTS.successful, RESULTS.integration_failed))
    if throw:
        ts_out = result.error_if(sol.ts, result != RESULTS.successful)
    else:
        ts_out = sol.ts
    cap = worn_cap(problem)
    worn = jnp.where(jnp.isfinite(sol.ys), jnp.minimum(sol.ys, cap), sol.ys)
    return WearSolution(ts_out, worn, sol.ys, result, dict(sol.stats), problem, law,
                        cavitation, quadrature, settings, exposure)


def _save_worn(t, y, args):
    return y[0]


def wear_stiffness(
    problem: ReynoldsProblem,
    law: AbstractWearLaw,
    worn=None,
    *,
    n_iter: int = 8,
    cavitation: AbstractCavitation = NoCavitation(),
    quadrature: FilmQuadrature = FilmQuadrature(),
    settings: NewtonSettings = NewtonSettings(),
    seed: int = 0,
) -> Array:
    """Spectral radius of ``J = d rate / d w`` (1/s) by `n_iter` power iterations on ``J^T``.

    ``J^T`` has the eigenvalues of ``J``; each iteration is one vector-Jacobian product
    through the film's implicit gradient (the film solve has no forward-mode derivative).
    Multiply by the time span to judge stiffness: a product of order 1-10 is non-stiff for an
    explicit adaptive solver. **Returns:** ``|J^T v|`` after the last iteration (1/s): for this
    strongly non-normal ``J`` an estimate within a factor 2 of ``|lambda_max|`` and never above
    ``||J||_2`` (test: 0.64 ``|lambda_max|`` after 30 iterations on the coarse case with the
    continued exposure; 1.6 with the former cell exposure), enough for an order-of-magnitude
    stiffness judgement but not a bound.
    """
    if worn is None:
        worn = problem.worn if problem.worn is not None else jnp.zeros(problem.grid.shape)
    v0 = jax.random.normal(jax.random.PRNGKey(seed), problem.grid.shape)
    return _stiffness(problem, law, jnp.asarray(worn, jnp.float64), v0, int(n_iter), cavitation,
                      quadrature, settings)


@eqx.filter_jit
def _stiffness(problem, law, worn, v0, n_iter, cavitation, quadrature, settings):
    def rate(w):
        return wear_fields(problem, law, w, cavitation=cavitation, quadrature=quadrature,
                           settings=settings).level_rate

    _, vjp = jax.vjp(rate, worn)

    def body(carry, _):
        v, _ = carry
        (g,) = vjp(v)
        n = jnp.linalg.norm(g)
        return (g / jnp.where(n > 0, n, 1.0), n), n

    v0 = v0 / jnp.linalg.norm(v0)
    (_, est), _ = jax.lax.scan(body, (v0, jnp.asarray(0.0)), None, length=n_iter)
    return est

"""The wear transient: worn depth per cell integrated in time with diffrax (B.3.2, Fig. B-24).

State: the worn depth ``w`` of the matrix per cell, ``(ny, nx)``, m. Vector field (quasi-steady,
B.3.2: the film adapts instantly to the surface): solve the film for the current gap
(:func:`~jaxwear._macro.reynolds.problem.solve_reynolds`), read the wearing pressure (``p+`` or
JFO's pressure) and the slip of a debris grain at ``z = h - R_d`` (B.33–B.35), and apply the wear
law on the exposed matrix (B.44b); zero on the diamond (B.44a). The diamond does not wear: a cell
whose matrix surface ``h_c0 + w`` reaches the pyramid's surface is exposed diamond from then on,
so ``w`` is capped per cell at ``cap = max(h_D + delta_D - h_c0, 0)`` (evaluated at the cell
centre) and the film sees ``min(w, cap)``.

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

__all__ = ["WearFields", "WearSolution", "solve_wear", "wear_fields", "wear_stiffness"]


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
) -> WearFields:
    """Film solve + wear law at worn depth `worn` (m, ``(ny, nx)``; default ``problem.worn`` or 0).

    **Arguments:** `problem` (its `gap` must be a :class:`~jaxwear._macro.geometry.Gap`),
    `law` (:class:`~jaxwear._macro.wear.base.AbstractWearLaw`), `worn`; the film's strategies
    by keyword as in :func:`~jaxwear._macro.reynolds.problem.solve_reynolds`, including its
    warm start `initial_pressure` (Pa, ``(ny, nx)``, or None) and, with JFO, its
    `initial_void_fraction` (-).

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
    cap = worn_cap(problem)
    w = jnp.minimum(jnp.maximum(jnp.asarray(worn, jnp.float64), 0.0), cap)
    film = ReynoldsProblem(problem.grid, problem.gap, problem.rheology, problem.u1, problem.u2,
                           worn=w, n_quad=problem.n_quad)
    sol = solve_reynolds(film, cavitation=cavitation, quadrature=quadrature, settings=settings,
                         throw=False, initial_pressure=initial_pressure,
                         initial_void_fraction=initial_void_fraction)
    p = sol.wear_pressure
    u, v = sol.velocity_at_depth(law.R_d)
    slip = _safe_hypot(problem.u2 - u, -v)
    matrix = w < cap  # the capped depth: where worn < cap, w = max(worn, 0) < cap as well
    ok = sol.converged & jnp.all(jnp.isfinite(p))
    rate = jnp.where(matrix, law.rate(p, slip), 0.0)
    rate = jnp.where(ok, rate, jnp.nan)
    above = sol.exceeds(law.hardness())
    f = WearFields(rate, p, slip, law.specific_wear_rate(p), law.attack_angle(p), matrix,
                   law.saturated(p), w, ok, sol.newton_steps, sol.pressure, sol.void_fraction,
                   above)
    if is_concrete(above) and bool(above):
        warnings.warn(f"the film's peak wearing pressure {float(jnp.max(p)):.4g} Pa exceeds the "
                      f"wear law's hardness {float(law.hardness()):.4g} Pa: the matrix would "
                      "yield, the rigid-surface film is not valid there", RuntimeWarning,
                      stacklevel=2)
    return f


_WARM_STALL = 3


def _warm_jfo_settings(settings: NewtonSettings) -> NewtonSettings:
    """The settings of a warm JFO attempt: `settings` with at most `_WARM_STALL` non-halving
    Newton steps before it gives up (and the film is solved cold)."""
    return dataclasses.replace(settings, max_stall=min(settings.max_stall, _WARM_STALL))


class _TransientArgs(eqx.Module):
    """What the wear transient's vector field reads (diffrax's `args`), by name.

    - `problem`, `law`, `cavitation`, `quadrature`, `settings`: as :func:`solve_wear`'s.
    - `limit`: the tip-to-matrix height at which the diamond counts as exposed, m.
    - `warm`: start the film solves from the previous step's film (static).
    """

    problem: ReynoldsProblem
    law: AbstractWearLaw
    cavitation: AbstractCavitation
    quadrature: FilmQuadrature
    settings: NewtonSettings
    limit: Array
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
                    initial_pressure=p_start[0] if warm else None, initial_void_fraction=void)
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
                                quadrature=quadrature, settings=settings),
        )
    aux = jnp.stack([f.film_pressure, f.void_fraction])
    return f.rate, jnp.where(jnp.isfinite(aux), aux, 0.0)


def _exposed(t, y, args, **kwargs):
    d = args.problem.gap.diamonds[0]
    return args.problem.gap.h_c0 + jnp.max(y[0]) - d.delta_D >= args.limit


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
      matrix, m (capped at the diamond: ``min(w, cap)``).
    - `result`: a :class:`RESULTS` item. `stats`: diffrax's (``num_steps``,
      ``num_accepted_steps``, ``num_rejected_steps``).
    - `problem`, `law`, `cavitation`, `quadrature`, `settings`: what was solved.
    Methods: `protrusion_height()`, `clearance_height(distance)` (m, per saved time),
    `pwr(t_m)`, `cwr(t_m, distance)` (m of height per m of sliding), `sliding_distance` (m),
    `fields(i)` (:class:`WearFields` at saved time i, one film solve).
    """

    ts: Array
    worn: Array
    result: RESULTS
    stats: dict
    problem: ReynoldsProblem
    law: AbstractWearLaw
    cavitation: AbstractCavitation
    quadrature: FilmQuadrature
    settings: NewtonSettings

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
        return _fields_jit(self.problem, self.law, self.worn[i], self.cavitation,
                           self.quadrature, self.settings)


@eqx.filter_jit
def _fields_jit(problem, law, worn, cavitation, quadrature, settings):
    return wear_fields(problem, law, worn, cavitation=cavitation, quadrature=quadrature,
                       settings=settings)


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
    args = _TransientArgs(problem, law, cavitation, quadrature, settings,
                          jnp.asarray(limit, jnp.float64), bool(warm_start))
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
    return WearSolution(ts_out, worn, result, dict(sol.stats), problem, law, cavitation,
                        quadrature, settings)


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
    strongly non-normal ``J`` an estimate between ``|lambda_max|`` and ``||J||_2`` (test: 1.6
    ``|lambda_max|`` after 30 iterations on the coarse case), i.e. on the safe side.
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
                           settings=settings).rate

    _, vjp = jax.vjp(rate, worn)

    def body(carry, _):
        v, _ = carry
        (g,) = vjp(v)
        n = jnp.linalg.norm(g)
        return (g / jnp.where(n > 0, n, 1.0), n), n

    v0 = v0 / jnp.linalg.norm(v0)
    (_, est), _ = jax.lax.scan(body, (v0, jnp.asarray(0.0)), None, length=n_iter)
    return est

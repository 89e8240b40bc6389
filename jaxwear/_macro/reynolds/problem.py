"""Public entry point of the macroscale film: ``ReynoldsProblem`` and ``solve_reynolds``.

``solve_reynolds`` dispatches statically: a Newtonian rheology (``rheology.is_newtonian``) without
a mass-conserving cavitation strategy goes to the classical linear solve
(:func:`~jaxwear._macro.reynolds.classical.solve_classical_reynolds`: no viscosity iteration is
compiled); every other rheology goes to the generalised Newton-Krylov solve
(:mod:`jaxwear._macro.reynolds.generalised`). A mass-conserving strategy
(:class:`~jaxwear._macro.cavitation.JFOCavitation`) goes to the JFO complementarity solve
(:mod:`jaxwear._macro.reynolds.jfo`), whose flooded flux is linear for a Newtonian fluid (again no
viscosity iteration). All are differentiable (implicit gradients) with respect to the gap, the
rheology's parameters and the velocities.

Example::

    import jaxwear as jw
    grid = jw.Grid.graded(-1.5e-3, 1.5e-3, -1.5e-3, 1.5e-3, h_min=2e-6, growth=1.15)
    problem = jw.ReynoldsProblem(grid, jw.thesis_gap(),
                                 jw.Papanastasiou(61.01, 5.26, 0.48, 2.0), u1=0.0, u2=2.67)
    sol = jw.solve_reynolds(problem)
    sol.peak_pressure, sol.load            # Pa, N (p+ with the thesis's NoCavitation)
    u, v = sol.velocity_at_depth(10e-6)    # m/s at z = h - R_d, R_d = 10 um
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from ..._numerics.results import RESULTS
from ..._rheology import AbstractRheology
from ..._validation import check_finite, check_nonnegative
from ..cavitation import AbstractCavitation, NoCavitation
from ..film import FilmQuadrature, film_state
from ..film_profiles import film_profiles, velocity_at
from ..finite_volume import _cell_gradient
from ..geometry import AbstractGap, face_gaps
from ..grid import Grid
from .classical import solve_classical_reynolds
from .generalised import NewtonSettings, solve_generalised
from .jfo import solve_jfo

__all__ = ["ReynoldsProblem", "ReynoldsSolution", "solve_reynolds"]


class ReynoldsProblem(eqx.Module):
    """A stationary film problem.

    **Arguments:**

    - `grid`: the :class:`~jaxwear._macro.grid.Grid` (m).
    - `gap`: an :class:`~jaxwear._macro.geometry.AbstractGap`
      (:class:`~jaxwear._macro.geometry.Gap`, or any module ``gap(x, y, worn) -> h``, m).
    - `rheology`: an :class:`~jaxwear._rheology.AbstractRheology`.
    - `u1`, `u2`: velocities along +x of the workpiece (z = 0) and the segment (z = h), m/s.
    - `worn`: worn depth of the matrix per cell, ``(ny, nx)``, m (>= 0), or None.
    - `n_quad`: Gauss points per face for the face means (static, default 3).
    """

    grid: Grid
    gap: AbstractGap
    rheology: AbstractRheology
    u1: Float[Array, ""]
    u2: Float[Array, ""]
    worn: Float[Array, "ny nx"] | None = None
    n_quad: int = eqx.field(static=True, default=3)

    def __init__(self, grid, gap, rheology, u1, u2, worn=None, n_quad: int = 3):
        check_finite("u1", u1, "m/s")
        check_finite("u2", u2, "m/s")
        self.grid = grid
        self.gap = gap
        self.rheology = rheology
        self.u1 = jnp.asarray(u1, jnp.float64)
        self.u2 = jnp.asarray(u2, jnp.float64)
        if worn is not None:
            worn = jnp.asarray(worn, jnp.float64)
            if worn.shape != tuple(grid.shape):
                raise ValueError(
                    f"worn has shape {worn.shape}; it must be the grid's cell shape (ny, nx) = "
                    f"{tuple(grid.shape)}, worn depth in m, each >= 0"
                )
            check_nonnegative("worn", worn, "m")  # skipped under tracing (jit, grad, vmap)
        self.worn = worn
        self.n_quad = int(n_quad)


class ReynoldsSolution(eqx.Module):
    """Result of :func:`solve_reynolds`.

    - `pressure (ny, nx)`: the solved pressure, Pa (either sign with `NoCavitation`, >= the
      cavity pressure with `JFOCavitation`).
    - `void_fraction (ny, nx)`: ``1 - theta``, the part of the gap not filled with liquid (-);
      zeros with `NoCavitation`.
    - `result`: :class:`~jaxwear._numerics.results.RESULTS` of the solve (``successful`` or
      the failure), `residual` (relative; with `JFOCavitation` the larger of the mass residual
      and the complementarity RMS), `newton_steps` (0 for the classical path), `linear_steps`
      (CG or GMRES steps in all).
    Properties: `converged` (``result == RESULTS.successful``), `wear_pressure` (Pa),
    `peak_pressure` (Pa), `load` (N, of `wear_pressure`), `fill_fraction` (theta),
    `cavity_area` (m^2, cells with a void fraction above 1e-9); `exceeds(hardness)` (the
    peak wearing pressure above a hardness, Pa: a film the rigid surfaces could not carry).
    Velocities and profiles are those of the liquid (in a cavity: the Couette profile).
    Methods: `velocity_at(z)`, `velocity_at_depth(d)` and `film_profiles()` at cell centres.
    """

    problem: ReynoldsProblem
    cavitation: AbstractCavitation
    quadrature: FilmQuadrature
    pressure: Float[Array, "ny nx"]
    result: RESULTS
    residual: Float[Array, ""]
    newton_steps: Int[Array, ""]
    linear_steps: Int[Array, ""]
    void_fraction: Float[Array, "ny nx"]

    @property
    def converged(self) -> Bool[Array, ""]:
        """Whether the solve met its tolerances (``result == RESULTS.successful``)."""
        return self.result == RESULTS.successful

    @property
    def fill_fraction(self) -> Array:
        """``theta = 1 - void_fraction`` (-)."""
        return 1.0 - self.void_fraction

    @property
    def cavity_area(self) -> Array:
        """Area of the cells with a void fraction above 1e-9, m^2."""
        return jnp.sum(jnp.where(self.void_fraction > 1e-9, self.problem.grid.cell_area, 0.0))

    @property
    def wear_pressure(self) -> Array:
        """Pressure that loads the surfaces and wears (``p+`` for `NoCavitation`), Pa."""
        return self.cavitation.wear_pressure(self.pressure)

    @property
    def peak_pressure(self) -> Array:
        """Largest cell pressure, Pa."""
        return jnp.max(self.pressure)

    def exceeds(self, hardness) -> Bool[Array, ""]:
        """Whether the peak wearing pressure is above `hardness` (Pa, e.g. the matrix's
        ``H*``): there the surfaces would yield and the rigid-surface film is not valid."""
        return jnp.max(self.wear_pressure) > hardness

    @property
    def load(self) -> Array:
        """Load ``sum wear_pressure * cell area``, N."""
        return jnp.sum(self.wear_pressure * self.problem.grid.cell_area)

    def _cell_film(self):
        pr = self.problem
        g = pr.grid
        h = pr.gap(*g.meshgrid(), pr.worn)
        gx = _cell_gradient(g.x_faces, g.x_centres, g.dx, self.pressure, axis=1)
        gy = _cell_gradient(g.y_faces, g.y_centres, g.dy, self.pressure, axis=0)
        st = film_state(pr.rheology, h, gx, gy, pr.u1, pr.u2, self.quadrature)
        return h, gx, gy, st

    def velocity_at(self, z) -> tuple[Array, Array]:
        """Fluid velocity ``(u, v)`` (m/s, ``(ny, nx)`` each) at height `z` (m, scalar or
        ``(ny, nx)``, clipped to [0, h]) above the workpiece, at the cell centres (B.16)."""
        h, gx, gy, st = self._cell_film()
        return velocity_at(
            self.problem.rheology, st, h, gx, gy, self.problem.u1, z, self.quadrature
        )

    def velocity_at_depth(self, depth) -> tuple[Array, Array]:
        """Velocity at ``z = h - depth`` (m), e.g. ``depth = R_d`` for the wear law (B.33)."""
        h, gx, gy, st = self._cell_film()
        return velocity_at(
            self.problem.rheology, st, h, gx, gy, self.problem.u1, h - depth, self.quadrature
        )

    def film_profiles(self, n_heights: int = 33) -> dict[str, Array]:
        """Across-film profiles at the cell centres, arrays ``(ny, nx, n_heights)``: ``z`` (m),
        ``u``, ``v`` (m/s), ``tau`` (Pa), ``shear_rate`` (1/s), ``viscosity`` (Pa s)."""
        h, gx, gy, st = self._cell_film()
        return film_profiles(
            self.problem.rheology, st, h, gx, gy, self.problem.u1, n_heights, self.quadrature
        )


def solve_reynolds(
    problem: ReynoldsProblem,
    *,
    cavitation: AbstractCavitation = NoCavitation(),
    quadrature: FilmQuadrature = FilmQuadrature(),
    settings: NewtonSettings = NewtonSettings(),
    throw: bool = True,
    initial_pressure: Float[Array, "ny nx"] | None = None,
    initial_void_fraction: Float[Array, "ny nx"] | None = None,
) -> ReynoldsSolution:
    """Solve the stationary film of `problem` for its pressure (see module notes).

    **Arguments:**

    - `problem`: the :class:`ReynoldsProblem`.
    - `cavitation`: the cavitation strategy (default :class:`NoCavitation`, the thesis's; or
      :class:`~jaxwear._macro.cavitation.JFOCavitation`, mass-conserving, which needs
      ``u1 + u2 != 0``).
    - `quadrature`: the :class:`~jaxwear._macro.film.FilmQuadrature` across the film.
    - `settings`: :class:`~jaxwear._macro.reynolds.generalised.NewtonSettings` (its `rtol`, default
      1e-10, is also the classical solve's tolerance).
    - `throw`: raise when the solve does not converge (default); else flag it.
    - `initial_pressure`: a warm start, Pa, ``(ny, nx)`` (e.g. the pressure of the previous
      wear step), or None (default: each solver's own start). The classical path takes it as
      the CG initial guess, the generalised path starts Newton from it instead of
      ``settings.start``, the JFO path starts from it (void fraction where it is at or below
      the cavity pressure). The same tolerance applies, so the answer changes only within it.
      No gradient flows through it (``stop_gradient``); changing its values does not
      recompile.
    - `initial_void_fraction`: -, ``(ny, nx)``, in [0, 1], or None: with `initial_pressure` and
      a mass-conserving cavitation, the void fraction the cavity starts from (e.g. the
      previous solution's `void_fraction`; default 0.1 in the cells at or below the cavity
      pressure). Only the JFO path has a void fraction: with another cavitation it is an error.

    **Returns:** :class:`ReynoldsSolution`.
    """
    pr = problem
    if initial_void_fraction is not None and not cavitation.mass_conserving:
        raise ValueError(
            f"initial_void_fraction is given with cavitation = {type(cavitation).__name__}(), "
            "which has no void fraction; it is a warm start of JFOCavitation() only"
        )
    if pr.rheology.is_newtonian and not cavitation.mass_conserving:
        sol = solve_classical_reynolds(
            pr.grid,
            pr.gap,
            pr.rheology.eta,
            pr.u1,
            pr.u2,
            worn=pr.worn,
            rtol=settings.rtol,
            n_quad=pr.n_quad,
            throw=throw,
            initial_pressure=initial_pressure,
        )
        return ReynoldsSolution(
            problem=pr,
            cavitation=cavitation,
            quadrature=quadrature,
            pressure=sol.pressure,
            result=sol.result,
            residual=sol.residual,
            newton_steps=jnp.asarray(0),
            linear_steps=sol.iterations,
            void_fraction=jnp.zeros_like(sol.pressure),
        )
    fg = face_gaps(pr.gap, pr.grid, pr.worn, pr.n_quad)
    if cavitation.mass_conserving:
        sol = solve_jfo(
            pr.grid,
            fg,
            pr.rheology,
            pr.u1,
            pr.u2,
            quadrature=quadrature,
            settings=settings,
            cavitation_pressure=cavitation.cavitation_pressure,
            throw=throw,
            initial_pressure=initial_pressure,
            initial_void_fraction=initial_void_fraction,
        )
        return ReynoldsSolution(
            problem=pr,
            cavitation=cavitation,
            quadrature=quadrature,
            pressure=sol.pressure,
            result=sol.result,
            residual=jnp.maximum(sol.residual, sol.complementarity),
            newton_steps=sol.newton_steps,
            linear_steps=sol.linear_steps,
            void_fraction=sol.void_fraction,
        )
    sol = solve_generalised(
        pr.grid,
        fg,
        pr.rheology,
        pr.u1,
        pr.u2,
        quadrature=quadrature,
        settings=settings,
        throw=throw,
        initial_pressure=initial_pressure,
    )
    return ReynoldsSolution(
        problem=pr,
        cavitation=cavitation,
        quadrature=quadrature,
        pressure=sol.pressure,
        result=sol.result,
        residual=sol.residual,
        newton_steps=sol.newton_steps,
        linear_steps=sol.linear_steps,
        void_fraction=jnp.zeros_like(sol.pressure),
    )

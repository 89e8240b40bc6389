"""Generalised Reynolds: Newtonian limit, convergence flags, trends and implicit gradients."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwear._macro.cavitation import NoCavitation
from jaxwear._macro.geometry import thesis_gap
from jaxwear._macro.grid import Grid
from jaxwear._macro.reynolds.classical import solve_classical_reynolds
from jaxwear._macro.reynolds.generalised import NewtonSettings
from jaxwear._macro.reynolds.problem import ReynoldsProblem, solve_reynolds
from jaxwear._numerics.results import RESULTS
from jaxwear._rheology import Newtonian, Papanastasiou

from _fd import central_difference

L = 1.0e-3
GRID = Grid.graded(-L, L, -L, L, h_min=10e-6, growth=1.3, multiple=8)  # 24 x 24 cells
SF32 = (61.01, 5.26, 0.48, 2.0)


def _solve(rheology, settings=NewtonSettings(), throw=True, gap=None):
    gap = thesis_gap() if gap is None else gap
    return solve_reynolds(
        ReynoldsProblem(GRID, gap, rheology, 0.0, 2.67), settings=settings, throw=throw
    )


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_newtonian_through_generalised_path_is_classical():
    eta = 0.02
    cl = solve_classical_reynolds(GRID, thesis_gap(), eta, 0.0, 2.67, rtol=1e-13)
    # A Papanastasiou law with tau_y = 0, n = 1 is Newtonian but not flagged so: it takes the
    # generalised Newton path.
    gen = _solve(Papanastasiou(0.0, eta, 1.0, 2.0), NewtonSettings(rtol=1e-13))
    assert bool(gen.converged)
    # Same discrete equations, both solved to 1e-13 relative residual: 1e-10 is the target.
    err = jnp.max(jnp.abs(gen.pressure - cl.pressure)) / jnp.max(jnp.abs(cl.pressure))
    assert float(err) < 1e-10
    # The public entry dispatches a Newtonian rheology to the classical solve.
    sol = _solve(Newtonian(eta), NewtonSettings(rtol=1e-13))
    assert int(sol.newton_steps) == 0
    np.testing.assert_allclose(
        sol.pressure, cl.pressure, rtol=0, atol=1e-9 * float(cl.pressure.max())
    )


@pytest.mark.slow
def test_hbp_converges_and_solid_fraction_trend():
    # Tab. B-6 slurries (Fig. B-15): SF 32 % gives the highest pressure. SF 28 % and 30 % have
    # nearly equal apparent viscosities at the film's shear rates (1.12 g^-0.42 vs 2.09 g^-0.47
    # cross near g = 1e5 1/s), so their order is not asserted (docs/reynolds_generalised.md).
    peaks = []
    for p in [(13.23, 1.12, 0.58, 2.0), (19.79, 2.09, 0.53, 2.0), SF32]:
        sol = _solve(Papanastasiou(*p))
        assert bool(sol.converged)
        assert bool(jnp.all(jnp.isfinite(sol.pressure)))
        peaks.append(float(sol.peak_pressure))
    assert peaks[2] > max(peaks[0], peaks[1])


@pytest.mark.slow
def test_non_convergence_is_flagged_or_raised():
    settings = NewtonSettings(max_newton=1)
    sol = _solve(Papanastasiou(*SF32), settings, throw=False)
    assert not bool(sol.converged)
    with pytest.raises(eqx.EquinoxRuntimeError):
        jax.block_until_ready(_solve(Papanastasiou(*SF32), settings, throw=True).pressure)


def test_velocity_at_depth_newtonian_closed_form():
    eta = 0.02
    sol = _solve(Newtonian(eta))
    g = GRID
    X, Y = g.meshgrid()
    h = thesis_gap()(X, Y)
    from jaxwear._macro.finite_volume import _cell_gradient

    gx = _cell_gradient(g.x_faces, g.x_centres, g.dx, sol.pressure, axis=1)
    z = h - 10e-6
    u, v = sol.velocity_at_depth(10e-6)
    z = jnp.clip(z, 0.0, h)
    exact = gx / (2 * eta) * z * (z - h) + z / h * 2.67  # B.11 with u1 = 0
    np.testing.assert_allclose(u, exact, rtol=1e-10, atol=1e-12)


@pytest.mark.slow
def test_gradients_of_peak_and_load_against_central_differences():
    def outputs(tau_y, C, n):
        sol = _solve(Papanastasiou(tau_y, C, n, 2.0), NewtonSettings(rtol=1e-12))
        return sol.peak_pressure, sol.load

    args = (61.01, 5.26, 0.48)
    for which in (0, 1):
        f = lambda *a, which=which: outputs(*a)[which]  # noqa: E731
        grads = jax.grad(f, argnums=(0, 1, 2))(*args)
        for k, gk in enumerate(grads):
            fd = central_difference(f, args, k, 1e-4)
            # Central differences, step 1e-4 relative: truncation ~1e-8, solve noise
            # 1e-12 / 1e-4: 1e-5 relative covers both.
            np.testing.assert_allclose(gk, fd, rtol=1e-5)


def test_no_cavitation_uses_positive_part():
    sol = _solve(Newtonian(0.02))
    assert float(sol.pressure.min()) < 0.0
    np.testing.assert_allclose(sol.wear_pressure, jnp.maximum(sol.pressure, 0.0))
    assert isinstance(sol.cavitation, NoCavitation)
    np.testing.assert_allclose(sol.load, jnp.sum(jnp.maximum(sol.pressure, 0) * GRID.cell_area))


# Hard corner of the stability sweep (benchmarks/stress_reynolds.py): a nearly ideal Bingham
# film with a strongly shear-thinning matrix. B.30's single secant viscosity started it ~55x
# above the solution (residual 3e6 ||b||) and Newton crept; the Couette start is ~1 ||b||.
HARD = (500.0, 5.26, 0.2, 1000.0)
TINY = Grid.graded(-L, L, -L, L, h_min=40e-6, growth=1.5, multiple=8)  # 16 x 16 cells


def _solve_tiny(settings, throw):
    return solve_reynolds(
        ReynoldsProblem(TINY, thesis_gap(), Papanastasiou(*HARD), 0.0, 2.67),
        settings=settings,
        throw=throw,
    )


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_hard_corner_converges_on_tiny_grid():
    assert TINY.shape == (16, 16)
    sol = _solve_tiny(NewtonSettings(), throw=False)
    assert bool(sol.converged)
    assert bool(jnp.all(jnp.isfinite(sol.pressure)))
    assert float(sol.residual) <= 1e-10
    # Measured: 7 Newton steps, 86 GMRES iterations, residual 1.8e-11, peak 380.92 Pa. More
    # than 12 steps would mean the start or the globalisation has regressed (from B.30's start
    # the 24^2 sweep grid had crept only from 2.72e6 to 2.42e6 ||b|| in 20 steps).
    assert int(sol.newton_steps) <= 12
    # Peak of a solve converged to 1e-10 relative residual: 1e-5 relative leaves room for
    # rounding and for the film quadrature's 1e-12 stress tolerance, nothing more.
    np.testing.assert_allclose(float(sol.peak_pressure), 380.923112108752, rtol=1e-5)


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_forced_failure_is_flagged_and_raises():
    one = NewtonSettings(max_newton=1)
    sol = _solve_tiny(one, throw=False)
    assert not bool(sol.converged)
    assert sol.result == RESULTS.max_steps_reached
    assert int(sol.newton_steps) == 1
    assert float(sol.residual) > 1e-10
    with pytest.raises(eqx.EquinoxRuntimeError):
        jax.block_until_ready(_solve_tiny(one, throw=True).pressure)


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_chunked_face_films_and_stencil_jacobian_are_exact(monkeypatch):
    import jaxwear._macro.reynolds.flux as G
    from jaxwear._macro.film import FilmQuadrature
    from jaxwear._macro.geometry import face_gaps

    rh = Papanastasiou(*SF32)
    fg = face_gaps(thesis_gap(), GRID, None, 3)
    # an iterate of the slurry's size, not a solution
    p = solve_classical_reynolds(GRID, thesis_gap(), 3e-3, 0.0, 2.67).pressure

    def residual():  # traced anew, so it sees the current _CHUNK_POINTS
        return jax.jit(lambda q: G.generalised_residual(GRID, fg, rh, 0.0, 2.67, q)[0])

    r_full = residual()(p)
    # 24 x 25 x 3 = 1800 points per face family: 500 per chunk gives 4 chunks with padding
    monkeypatch.setattr(G, "_CHUNK_POINTS", 500)
    r_chunk = residual()(p)
    # Same film solves (tolerance 1e-12 per point) in another batching: equal to 1e-12 of the
    # face-flux scale h u2 / 2 * dy (the residual is a difference of such fluxes).
    flux = float(jnp.max(fg.hx)) * 2.67 / 2 * float(jnp.max(GRID.dy))
    np.testing.assert_allclose(r_chunk, r_full, rtol=0, atol=1e-12 * flux)
    # The face-tangent stencil is the exact Jacobian: compare with jax.jvp of the residual.
    tang = jax.jit(
        lambda q: G.face_tangents(GRID, fg, rh, 0.0, 2.67, q, FilmQuadrature(), None)[1:]
    )
    tx, ty = tang(p)
    v = jnp.sin(jnp.arange(p.size).reshape(p.shape)) * float(jnp.abs(p).max())
    _, jv = jax.jvp(residual(), (p,), (v,))
    np.testing.assert_allclose(
        G.jacobian_stencil(GRID, tx, ty)(v), jv, rtol=0, atol=1e-10 * float(jnp.abs(jv).max())
    )

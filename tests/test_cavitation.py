"""Mass-conserving (JFO) cavitation: the complementarity function, a closed-form 1D reference,
the flooded limit, the thesis case, implicit gradients and input errors."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwear._macro.cavitation import JFOCavitation, NoCavitation
from jaxwear._macro.geometry import thesis_gap
from jaxwear._macro.grid import Grid
from jaxwear._macro.reynolds.generalised import NewtonSettings
from jaxwear._macro.reynolds.jfo import fischer_burmeister
from jaxwear._macro.reynolds.problem import ReynoldsProblem, solve_reynolds
from jaxwear._numerics.results import RESULTS
from jaxwear._rheology import Newtonian, Papanastasiou

from _fd import central_difference
from _jfo_reference import CosineGap, swift_stieber

L = 1.0e-3
GRID = Grid.graded(-L, L, -L, L, h_min=10e-6, growth=1.3, multiple=8)  # 24 x 24 cells
SF32 = (61.01, 5.26, 0.48, 2.0)
JFO = JFOCavitation()
# One setting for every solve on GRID, so the tests share compiled solves.
TIGHT = NewtonSettings(rtol=1e-12)


def _solve(rheology, cavitation=JFO, gap=None, grid=GRID, settings=TIGHT, throw=True, u2=2.67):
    gap = thesis_gap() if gap is None else gap
    return solve_reynolds(ReynoldsProblem(grid, gap, rheology, 0.0, u2), cavitation=cavitation,
                          settings=settings, throw=throw)


def test_fischer_burmeister_complementarity_and_nan_safe_derivative():
    a = jnp.array([0.0, 2.0, 0.0, 1.0, -1.0, 0.5, -0.3])
    b = jnp.array([3.0, 0.0, 0.0, 1.0, 0.5, -0.5, -0.3])
    phi = fischer_burmeister(a, b)
    # zero exactly on the complementarity set (first three), nonzero elsewhere
    np.testing.assert_array_equal(phi[:3], 0.0)
    np.testing.assert_allclose(phi[3:], a[3:] + b[3:] - jnp.hypot(a[3:], b[3:]), rtol=1e-15)
    assert bool(jnp.all(phi[3:] != 0))
    ga, gb = jax.grad(lambda x, y: fischer_burmeister(x, y), argnums=(0, 1))(0.0, 0.0)
    assert (float(ga), float(gb)) == (1.0, 1.0)  # finite: an element of the Clarke Jacobian
    ga, gb = jax.grad(lambda x, y: fischer_burmeister(x, y), argnums=(0, 1))(0.3, 0.4)
    np.testing.assert_allclose([ga, gb], [1 - 0.3 / 0.5, 1 - 0.4 / 0.5], rtol=1e-15)


def test_one_dimensional_film_matches_swift_stieber():
    h0, eps, lx, eta, u = 10e-6, 0.5, 1e-3, 0.02, 2.0
    gap = CosineGap(h0, eps, lx)
    xc, p_ref, s_ref = swift_stieber(eps, eta, u, h0, lx)
    # Quasi-1D: 128 cells along x; y spans +-4 lx so the side leakage reaches the centre line
    # damped by ~exp(-4 pi) (< 1e-5): the centre line is the 1D film.
    grid = Grid(np.linspace(0.0, lx, 129), np.linspace(-4 * lx, 4 * lx, 33))
    sol = _solve(Newtonian(eta), gap=gap, grid=grid, u2=u)
    j = grid.ny // 2
    x = np.asarray(grid.x_centres)
    p = np.asarray(sol.pressure[j])
    s = np.asarray(sol.void_fraction[j])
    pr = np.array([p_ref(xi) for xi in x])
    sr = s_ref(x)
    # Pressure: measured 1.9e-3, 3.7e-4, 6.1e-5 of the peak at 64, 128, 256 cells (order > 2);
    # 1e-3 at 128 cells leaves a margin of 2.7.
    assert np.abs(p - pr).max() / pr.max() < 1e-3
    # Void fraction: first-order upwind transport, measured max error 0.0255, 0.0128, 0.0064.
    assert np.abs(s - sr).max() < 0.02
    # Rupture in the cell that holds x_c, or the next one (the kink of s is smeared by a cell).
    dx = lx / 128
    first_void = x[np.argmax(s > 1e-9)]
    assert xc - 0.5 * dx <= first_void <= xc + 1.5 * dx
    # Complementarity holds to the tolerance; the flooded solution would go negative here.
    assert float(sol.pressure.min()) >= -1e-9 * pr.max()
    assert float(jnp.max(jnp.abs(sol.pressure * sol.void_fraction))) < 1e-8 * pr.max()


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_no_cavity_below_the_flooded_minimum_gives_the_flooded_solution():
    eta = 0.02
    flooded = _solve(Newtonian(eta), cavitation=NoCavitation())
    pmin = float(flooded.pressure.min())
    assert pmin < 0
    sol = _solve(Newtonian(eta), cavitation=JFOCavitation(cavitation_pressure=2 * pmin))
    np.testing.assert_array_equal(sol.void_fraction, 0.0)
    # the same discrete equations solved to 1e-12 relative residual
    err = jnp.max(jnp.abs(sol.pressure - flooded.pressure)) / jnp.max(jnp.abs(flooded.pressure))
    assert float(err) < 1e-9


def test_thesis_case_cavitates_behind_the_tip():
    sol = _solve(Newtonian(0.02))
    flooded = _solve(Newtonian(0.02), cavitation=NoCavitation())
    assert bool(sol.converged)
    X, _ = GRID.meshgrid()
    void = sol.void_fraction > 1e-9
    # The cavity is the wake of the tip: downstream (x > 0) only, and where the flooded
    # pressure was negative or close behind it.
    assert bool(jnp.any(void))
    assert bool(jnp.all(X[void] > 0))
    assert float(jnp.max(sol.void_fraction)) < 1.0
    peak = float(flooded.peak_pressure)
    assert float(sol.pressure.min()) >= -1e-9 * peak
    assert float(jnp.max(jnp.abs(sol.pressure * sol.void_fraction))) < 1e-8 * peak
    # Without the suction of the negative lobe, the front of the tip carries more pressure.
    assert float(sol.peak_pressure) > peak
    assert float(sol.load) > float(flooded.load)
    np.testing.assert_allclose(sol.fill_fraction, 1 - sol.void_fraction)


def test_newtonian_gradients():
    def load(eta, h_c0, u2):
        gap = thesis_gap(h_c0=h_c0)
        return _solve(Newtonian(eta), gap=gap, u2=u2).load

    args = (0.02, 80e-6, 2.67)
    grads = jax.grad(load, argnums=(0, 1, 2))(*args)
    f0 = float(load(*args))
    # p scales with eta (the cavity does not move): d load / d eta = load / eta exactly;
    # likewise with u2 (u1 = 0).
    np.testing.assert_allclose(grads[0], f0 / args[0], rtol=1e-8)
    np.testing.assert_allclose(grads[2], f0 / args[2], rtol=1e-8)
    fd = central_difference(load, args, 1, 1e-4)
    # Central differences, step 1e-4 relative: truncation ~1e-8, solve noise 1e-12/1e-4.
    np.testing.assert_allclose(grads[1], fd, rtol=1e-5)


@pytest.mark.slow
def test_slurry_converges_with_complementarity():
    sol = _solve(Papanastasiou(*SF32))
    flooded = _solve(Papanastasiou(*SF32), cavitation=NoCavitation())
    assert bool(sol.converged)
    peak = float(flooded.peak_pressure)
    assert float(sol.pressure.min()) >= -1e-9 * peak
    assert float(jnp.max(sol.void_fraction)) < 1.0
    assert float(jnp.max(jnp.abs(sol.pressure * sol.void_fraction))) < 1e-8 * peak
    assert float(sol.cavity_area) > 0


@pytest.mark.slow
def test_slurry_gradients_against_central_differences():
    def load(tau_y, C):
        return _solve(Papanastasiou(tau_y, C, 0.48, 2.0)).load

    args = (61.01, 5.26)
    grads = jax.grad(load, argnums=(0, 1))(*args)
    for k, gk in enumerate(grads):
        np.testing.assert_allclose(gk, central_difference(load, args, k, 1e-4), rtol=1e-5)


def test_bad_input_and_failure_are_reported():
    with pytest.raises(ValueError, match="cavitation_pressure = 10.0 Pa"):
        JFOCavitation(cavitation_pressure=10.0)
    with pytest.raises(ValueError, match="u1 \\+ u2 = 0.0"):
        _solve(Newtonian(0.02), u2=0.0)
    one_step = NewtonSettings(rtol=1e-12, max_newton=1)
    sol = _solve(Newtonian(0.02), settings=one_step, throw=False)
    assert not bool(sol.converged)
    assert sol.result == RESULTS.max_steps_reached
    assert int(sol.newton_steps) == 1
    with pytest.raises(eqx.EquinoxRuntimeError):
        jax.block_until_ready(_solve(Newtonian(0.02), settings=one_step).pressure)


@pytest.mark.slow
def test_a_solve_that_cannot_reach_its_tolerance_stops_early_with_its_cause():
    # rtol 1e-17 is below float64 rounding of the mass residual: the merit stops halving and
    # Newton stops after max_stall steps instead of running out max_newton line searches. At
    # the rounding floor whether the merit still falls a little (a stall) or not at all (the
    # line search finds no decrease) is the rounding's: compiled at XLA's default level the
    # solve stalls, at the tests' level 0 (tests/conftest.py) its line search gives up first.
    # Either is a failure that names its cause, reached well before max_newton.
    unreachable = NewtonSettings(rtol=1e-17, max_stall=3, max_newton=60)
    sol = _solve(Newtonian(0.02), settings=unreachable, throw=False)
    assert sol.result in (RESULTS.stalled, RESULTS.line_search_failed)
    assert not bool(sol.converged)
    assert int(sol.newton_steps) < 30
    # ... and the iterate it stopped at is the converged solution of a reachable tolerance
    ref = _solve(Newtonian(0.02))
    scale = float(jnp.max(ref.pressure))
    np.testing.assert_allclose(sol.pressure, ref.pressure, rtol=0, atol=1e-10 * scale)


@pytest.mark.slow
def test_core_drill_unworn_gap_converges_on_the_report_grid():
    # The report's default 48^2 grid on the 3 mm domain, the Newtonian equivalent of the SF 32 %
    # slurry: with the Krylov tolerance relative to the merit instead of to ||rhs||, Newton
    # stalled here at a merit of 6.0e-10 (rtol 1e-10) for any max_newton; it now converges in
    # 10 steps, with a cavity (void fraction > 1e-3) over 17 % of the cells behind the tip.
    half = 8 * 187.5e-6  # 8 b, b the diamond half-width
    grid = Grid.graded(-half, half, -half, half, h_min=2e-6, growth=1.3, h_max=half / 8)
    sol = _solve(Newtonian(0.016300), grid=grid, settings=NewtonSettings(), throw=False)
    assert sol.result == RESULTS.successful
    assert int(sol.newton_steps) <= 15
    assert float(sol.residual) <= 1e-10
    assert 0.10 < float(jnp.mean(sol.void_fraction > 1e-3)) < 0.25


@pytest.mark.slow
def test_slurry_warm_start_from_its_own_solution_converges_at_once():
    # The report's 48^2 grid: the SF 32 % slurry's cavity is a film at rest (zero pressure
    # gradient, tangent conductances at their 1e-30 floor); the V-cycle on those returned NaN
    # and the warm-started solve failed its first line search. With floored preconditioner
    # conductances it converges in 2 Newton steps, to the cold solution.
    half = 8 * 187.5e-6
    grid = Grid.graded(-half, half, -half, half, h_min=2e-6, growth=1.3, h_max=half / 8)
    pr = ReynoldsProblem(grid, thesis_gap(), Papanastasiou(*SF32), 0.0, 2.67)
    cold = solve_reynolds(pr, cavitation=JFO)
    warm = solve_reynolds(pr, cavitation=JFO, initial_pressure=cold.pressure, throw=False)
    assert warm.result == RESULTS.successful
    assert int(warm.newton_steps) <= 3
    scale = float(jnp.max(cold.pressure))
    # both meet rtol 1e-10 on the mass balance: the pressures agree to ~1e-8 of the peak
    np.testing.assert_allclose(warm.pressure, cold.pressure, rtol=0, atol=1e-7 * scale)
    # with the void fraction too, the start is the solution itself (measured: 1 step)
    both = solve_reynolds(pr, cavitation=JFO, initial_pressure=cold.pressure,
                          initial_void_fraction=cold.void_fraction, throw=False)
    assert both.result == RESULTS.successful
    assert int(both.newton_steps) <= 1
    np.testing.assert_allclose(both.pressure, cold.pressure, rtol=0, atol=1e-7 * scale)


@pytest.mark.slow
def test_slurry_warm_start_on_a_worn_gap_converges_and_a_failed_one_is_redone_cold():
    # On the report's 48^2 grid the SF 32 % slurry's JFO film, started from the unworn film on
    # a gap worn for 12 s, used to stall (16 Newton steps, GMRES out of its 200 steps at each:
    # the Fischer-Burmeister steps near the cavity's border). With the min-function steps of a
    # warm start it converges in 2 (measured), to the cold solve's rate.
    from jaxwear._macro.film import FilmQuadrature
    from jaxwear._macro.wear.multiscale import MultiscaleWearLaw
    from jaxwear._macro.wear.transient import (
        _TransientArgs,
        _vector_field,
        _warm_jfo_settings,
        _WarmArgs,
        wear_fields,
    )

    half = 8 * 187.5e-6
    grid = Grid.graded(-half, half, -half, half, h_min=2e-6, growth=1.3, h_max=half / 8)
    pr = ReynoldsProblem(grid, thesis_gap(), Papanastasiou(*SF32), 0.0, 2.67)
    law = MultiscaleWearLaw(attack_angle_law="consistent")
    f0 = wear_fields(pr, law, cavitation=JFO)
    worn = f0.rate * 12.0
    cold = wear_fields(pr, law, worn, cavitation=JFO)
    assert bool(cold.film_converged)
    warm = wear_fields(pr, law, worn, cavitation=JFO, initial_pressure=f0.film_pressure,
                       initial_void_fraction=f0.void_fraction)
    assert bool(warm.film_converged)
    assert int(warm.newton_steps) <= 3
    # both films meet rtol 1e-10: the rates agree far below the transient's rtol 1e-3
    peak = float(jnp.max(cold.rate))
    np.testing.assert_allclose(warm.rate, cold.rate, rtol=0, atol=1e-6 * peak)
    # A start far from the solution (30x the film's pressure) fails the warm attempt (at most
    # 3 steps that do not halve the merit); the transient's vector field then solves cold.
    bad = jnp.stack([30.0 * f0.film_pressure, f0.void_fraction])
    attempt = wear_fields(pr, law, worn, cavitation=JFO,
                          settings=_warm_jfo_settings(NewtonSettings()),
                          initial_pressure=bad[0], initial_void_fraction=bad[1])
    assert not bool(attempt.film_converged)  # the case the redo is for
    # exposure 0: the default (continued: the state is the matrix level, its rate level_rate)
    args = _TransientArgs(pr, law, JFO, FilmQuadrature(), NewtonSettings(),
                          jnp.asarray(93.75e-6), jnp.asarray(0), True)
    rate, aux = eqx.filter_jit(_vector_field)(0.0, (worn, bad), _WarmArgs(args, bad))
    assert bool(jnp.all(jnp.isfinite(rate)))
    np.testing.assert_allclose(rate, cold.level_rate, rtol=0, atol=1e-6 * peak)
    np.testing.assert_allclose(aux[1], cold.void_fraction, rtol=0, atol=1e-6)


@pytest.mark.slow
def test_slurry_jfo_on_a_gap_worn_for_159_s_converges_cold_and_warm():
    # tests/data/jfo_slurry_worn_159s.npz: a stage state of the printed-B.38 JFO transient of
    # the SF 32 % slurry (48^2 report grid) at t = 159 s, with the film it started from, saved
    # where the film failed before the JFO solver's min-function steps and forcing: cold, the
    # line search found no decrease at a merit of 9.3e-6 after 16 steps; warm, it stalled.
    # Measured now: cold 11 Newton steps, warm 4.
    from pathlib import Path

    d = np.load(Path(__file__).parent / "data" / "jfo_slurry_worn_159s.npz")
    half = 8 * 187.5e-6
    grid = Grid.graded(-half, half, -half, half, h_min=2e-6, growth=1.3, h_max=half / 8)
    pr = ReynoldsProblem(grid, thesis_gap(), Papanastasiou(*SF32), 0.0, 2.67,
                         worn=jnp.asarray(d["worn"]))
    cold = solve_reynolds(pr, cavitation=JFO, throw=False)
    assert cold.result == RESULTS.successful
    assert int(cold.newton_steps) <= 14
    warm = solve_reynolds(pr, cavitation=JFO, initial_pressure=jnp.asarray(d["start_pressure"]),
                          initial_void_fraction=jnp.asarray(d["start_void_fraction"]),
                          throw=False)
    assert warm.result == RESULTS.successful
    assert int(warm.newton_steps) <= 6
    # both meet rtol 1e-10 on the mass balance: the pressures agree far below the peak
    scale = float(jnp.max(cold.pressure))
    np.testing.assert_allclose(warm.pressure, cold.pressure, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(warm.void_fraction, cold.void_fraction, rtol=0, atol=1e-6)


def test_initial_void_fraction_is_checked_before_solving():
    pr = ReynoldsProblem(GRID, thesis_gap(), Newtonian(0.02), 0.0, 2.67)
    z = jnp.zeros(GRID.shape)
    with pytest.raises(ValueError, match="NoCavitation.*no void fraction"):
        solve_reynolds(pr, initial_pressure=z, initial_void_fraction=z)
    with pytest.raises(ValueError, match="without initial_pressure"):
        solve_reynolds(pr, cavitation=JFO, initial_void_fraction=z)
    with pytest.raises(ValueError, match=r"shape \(3, 3\)"):
        solve_reynolds(pr, cavitation=JFO, initial_pressure=z,
                       initial_void_fraction=jnp.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"spans \[0.0, 1.5\].*\[0, 1\]"):
        solve_reynolds(pr, cavitation=JFO, initial_pressure=z,
                       initial_void_fraction=z.at[0, 0].set(1.5))

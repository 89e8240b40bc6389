"""Result codes: every failure of a solve or fit is named by a ``RESULTS`` item, ``throw=True``
raises its message, and the booleans users read are derived from it."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw
from jaxwear._macro.cavitation import JFOCavitation
from jaxwear._macro.film import FilmQuadrature
from jaxwear._macro.geometry import thesis_gap
from jaxwear._macro.grid import Grid
from jaxwear._macro.reynolds.classical import solve_classical_reynolds
from jaxwear._macro.reynolds.generalised import NewtonSettings
from jaxwear._macro.reynolds.problem import ReynoldsProblem, solve_reynolds
from jaxwear._numerics.curve_fit import curve_fit
from jaxwear._numerics.results import RESULTS
from jaxwear._rheology import Newtonian, Papanastasiou

L = 1.0e-3
TINY = Grid.graded(-L, L, -L, L, h_min=40e-6, growth=1.5, multiple=8)  # 16 x 16 cells
HARD = (500.0, 5.26, 0.2, 1000.0)  # the stress sweep's hard corner (test_generalised.py)


def _problem(rheology):
    return ReynoldsProblem(TINY, thesis_gap(), rheology, 0.0, 2.67)


def test_results_is_exported_and_successful_has_no_message():
    assert jw.RESULTS is RESULTS
    sol = solve_classical_reynolds(TINY, thesis_gap(), 0.02, 0.0, 2.67)
    assert sol.result == RESULTS.successful
    assert bool(sol.converged)


def test_classical_linear_solve_failed():
    sol = solve_classical_reynolds(TINY, thesis_gap(), 0.02, 0.0, 2.67, max_iter=1, throw=False)
    assert sol.result == RESULTS.linear_solve_failed
    assert not bool(sol.converged)
    with pytest.raises(eqx.EquinoxRuntimeError, match="linear solve"):
        jax.block_until_ready(
            solve_classical_reynolds(TINY, thesis_gap(), 0.02, 0.0, 2.67, max_iter=1).pressure)


def test_classical_nonfinite():
    # A NaN source term (checks on values are the caller's; the solve must not return it as a
    # number).
    sol = solve_classical_reynolds(TINY, thesis_gap(), 0.02, 0.0, 2.67, throw=False,
                                   source=lambda x, y: jnp.nan * x)
    assert sol.result == RESULTS.nonfinite
    with pytest.raises(eqx.EquinoxRuntimeError, match="NaN"):
        jax.block_until_ready(solve_classical_reynolds(
            TINY, thesis_gap(), 0.02, 0.0, 2.67, source=lambda x, y: jnp.nan * x).pressure)


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_jfo_max_steps_line_search_and_nonfinite():
    cav = JFOCavitation()
    sol = solve_reynolds(_problem(Newtonian(0.02)), cavitation=cav,
                         settings=NewtonSettings(max_newton=1), throw=False)
    assert sol.result == RESULTS.max_steps_reached
    assert int(sol.newton_steps) == 1
    # no trial allowed: the first line search fails
    sol = solve_reynolds(_problem(Newtonian(0.02)), cavitation=cav,
                         settings=NewtonSettings(max_backtracks=0), throw=False)
    assert sol.result == RESULTS.line_search_failed
    with pytest.raises(eqx.EquinoxRuntimeError, match="line search"):
        jax.block_until_ready(solve_reynolds(_problem(Newtonian(0.02)), cavitation=cav,
                                             settings=NewtonSettings(max_backtracks=0)).pressure)
    # a NaN viscosity, past the host checks under jit
    @eqx.filter_jit
    def solve(eta):
        return solve_reynolds(_problem(Newtonian(eta)), cavitation=cav, throw=False)

    assert solve(jnp.asarray(jnp.nan)).result == RESULTS.nonfinite


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_generalised_max_steps_reached():
    sol = solve_reynolds(_problem(Papanastasiou(*HARD)),
                         settings=NewtonSettings(max_newton=1), throw=False)
    assert sol.result == RESULTS.max_steps_reached
    assert not bool(sol.converged)
    with pytest.raises(eqx.EquinoxRuntimeError, match="most steps"):
        jax.block_until_ready(solve_reynolds(_problem(Papanastasiou(*HARD)),
                                             settings=NewtonSettings(max_newton=1)).pressure)


@pytest.mark.slow
def test_generalised_stalled():
    # B.30's start puts the hard corner ~55x above its solution and Newton creeps (module
    # notes of generalised.py): with max_stall = 1 the first step that does not halve the
    # residual stops the solve.
    sol = solve_reynolds(_problem(Papanastasiou(*HARD)),
                         settings=NewtonSettings(start="b30", max_stall=1), throw=False)
    assert sol.result == RESULTS.stalled
    assert int(sol.newton_steps) < 40


@pytest.mark.slow
def test_generalised_film_failed():
    # One Newton step per film stress solve cannot meet the film's 1e-12 tolerance from the
    # previous iterate's stresses. (With the default predicted stresses, start of every trial
    # film solve, one step a solve is enough on this grid: the films converge across the outer
    # Newton steps, and the solve succeeds.)
    sol = solve_reynolds(_problem(Papanastasiou(*HARD)), quadrature=FilmQuadrature(max_steps=1),
                         settings=NewtonSettings(predict_stresses=False), throw=False)
    assert sol.result == RESULTS.film_failed
    assert not bool(sol.converged)


def _line(p, x):
    return p["a"] * x + p["b"]


def test_least_squares_result():
    x = np.linspace(1.0, 2.0, 10)
    fit = curve_fit(_line, x, 3 * x + 1, {"a": 1.0, "b": 1.0})
    assert fit.result == RESULTS.successful and bool(fit.converged)
    fit = curve_fit(_line, x, 3 * x + 1, {"a": 1.0, "b": 1.0}, max_steps=1, throw=False)
    assert fit.result == RESULTS.max_steps_reached and not bool(fit.converged)

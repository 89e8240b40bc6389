"""Warm starts of ``solve_reynolds`` (``initial_pressure``) and the ``worn`` field's checks."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwear._macro.cavitation import JFOCavitation
from jaxwear._macro.geometry import thesis_gap
from jaxwear._macro.grid import Grid
from jaxwear._macro.reynolds.problem import ReynoldsProblem, solve_reynolds
from jaxwear._rheology import Newtonian, Papanastasiou

L = 1.5e-3
GRID = Grid.graded(-L, L, -L, L, h_min=40e-6, growth=1.5, multiple=8)
SLURRY = Papanastasiou(61.01, 5.26, 0.48, 2.0)  # thesis SF 32 % slurry (Tab. B-6)
U2 = 2.67


def _worn(depth=0.1e-6):
    """~0.1 um of wear on the matrix cells of a ring around the diamond (where the matrix sets
    the gap, so the worn depth changes h)."""
    X, Y = GRID.meshgrid()
    r = jnp.abs(X) + jnp.abs(Y)
    return jnp.where((r > 0.25e-3) & (r < 0.6e-3), depth, 0.0)


ZERO = jnp.zeros(GRID.shape)


def _solve(rheology, worn=ZERO, initial=None, cavitation=None, rtol=1e-10, films="nested"):
    # `worn` is always an array, so the unworn and the worn solves share one compilation.
    # The warm start's Newton counts are those of the nested film coupling (the default): a
    # pressure alone restarts the joint coupling's films (the report's) from their
    # superposition guess, so a warm joint re-solve takes 4 Newton steps (measured here and in
    # benchmarks/results/reynolds_generalised.md), tested apart below.
    kw = {} if cavitation is None else {"cavitation": cavitation}
    from jaxwear._macro.reynolds.generalised import NewtonSettings
    return solve_reynolds(ReynoldsProblem(GRID, thesis_gap(), rheology, 0.0, U2, worn=worn),
                          initial_pressure=initial, settings=NewtonSettings(rtol=rtol,
                                                                            films=films), **kw)


def _rel(a, b):
    return float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b)))


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_generalised_warm_start_after_small_wear_step():
    base = _solve(SLURRY)
    cold = _solve(SLURRY, worn=_worn())
    warm = _solve(SLURRY, worn=_worn(), initial=base.pressure)
    assert bool(cold.converged) and bool(warm.converged)
    # The wear changes the pressure (otherwise the test would prove nothing) ...
    assert _rel(base.pressure, cold.pressure) > 1e-6
    # ... and both solves meet ||r|| <= 1e-10 ||b||: the pressures agree to a few times that
    # (the conditioning of the stencil on this graded grid, measured ~1e-11).
    assert _rel(warm.pressure, cold.pressure) < 1e-8
    assert int(warm.newton_steps) <= 2
    assert int(warm.newton_steps) < int(cold.newton_steps)
    assert int(warm.linear_steps) < int(cold.linear_steps)
    print("generalised cold/warm newton", int(cold.newton_steps), int(warm.newton_steps),
          "linear", int(cold.linear_steps), int(warm.linear_steps))


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_joint_warm_start_after_small_wear_step_gives_the_same_pressure():
    # The joint coupling (the report's) from the unworn pressure: the same answer as its cold
    # solve, in no more Newton steps (4 against 5-6 measured: its films restart from the
    # superposition guess, so the pressure alone saves little; the >= 2-step goal is the
    # nested path's above)
    base = _solve(SLURRY, films="joint")
    cold = _solve(SLURRY, worn=_worn(), films="joint")
    warm = _solve(SLURRY, worn=_worn(), initial=base.pressure, films="joint")
    assert bool(cold.converged) and bool(warm.converged)
    assert _rel(base.pressure, cold.pressure) > 1e-6
    assert _rel(warm.pressure, cold.pressure) < 1e-8
    assert int(warm.newton_steps) <= int(cold.newton_steps)


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_warm_start_from_the_solution_itself_takes_no_newton_step():
    base = _solve(SLURRY)
    again = _solve(SLURRY, initial=base.pressure)
    assert int(again.newton_steps) == 0
    np.testing.assert_array_equal(np.asarray(again.pressure), np.asarray(base.pressure))


def test_classical_warm_start_same_pressure_fewer_cg_steps():
    eta = 0.02
    base = _solve(Newtonian(eta))
    cold = _solve(Newtonian(eta), worn=_worn())
    warm = _solve(Newtonian(eta), worn=_worn(), initial=base.pressure)
    # Both CG solves stop at ||b - A p|| <= 1e-10 ||b||: same pressure to the tolerance.
    assert _rel(warm.pressure, cold.pressure) < 1e-8
    assert int(warm.linear_steps) < int(cold.linear_steps)
    print("classical cold/warm CG", int(cold.linear_steps), int(warm.linear_steps))


def test_jfo_warm_start_same_pressure_and_cavity():
    cav = JFOCavitation()
    base = _solve(Newtonian(0.02), cavitation=cav)
    cold = _solve(Newtonian(0.02), worn=_worn(), cavitation=cav)
    warm = _solve(Newtonian(0.02), worn=_worn(), cavitation=cav, initial=base.pressure)
    assert bool(cold.converged) and bool(warm.converged)
    # Mass residual and complementarity both <= 1e-10: pressures and void fractions agree.
    assert _rel(warm.pressure, cold.pressure) < 1e-8
    np.testing.assert_allclose(warm.void_fraction, cold.void_fraction, atol=1e-8)
    assert int(warm.newton_steps) <= int(cold.newton_steps)
    print("jfo cold/warm newton", int(cold.newton_steps), int(warm.newton_steps),
          "linear", int(cold.linear_steps), int(warm.linear_steps))


# The slurry variants compile the generalised solve twice over (20-100 s each on 2 cores): they
# run in CI's slow suite; the Newtonian ones check the same property through the classical solve.
_RHEOLOGIES = [
    pytest.param(Newtonian(0.02), id="newtonian"),
    pytest.param(SLURRY, id="slurry", marks=pytest.mark.slow),  # compile-bound
]


@pytest.mark.parametrize("rheology", _RHEOLOGIES)
def test_none_is_bit_for_bit_the_default(rheology):
    a = solve_reynolds(ReynoldsProblem(GRID, thesis_gap(), rheology, 0.0, U2, worn=ZERO))
    b = _solve(rheology, initial=None)  # nested: the default settings, spelt out
    np.testing.assert_array_equal(np.asarray(a.pressure), np.asarray(b.pressure))


def test_no_gradient_through_the_initial_guess():
    base = _solve(Newtonian(0.02))

    def peak(p0, eta):
        pr = ReynoldsProblem(GRID, thesis_gap(), Newtonian(eta), 0.0, U2, worn=ZERO)
        return solve_reynolds(pr, initial_pressure=p0).peak_pressure

    g_p0, g_eta = jax.grad(peak, argnums=(0, 1))(base.pressure, 0.02)
    assert float(jnp.max(jnp.abs(g_p0))) == 0.0
    # The peak of a Newtonian film is linear in eta: d peak / d eta = peak / eta (exact for the
    # discrete system; both solves to 1e-10).
    np.testing.assert_allclose(float(g_eta), float(base.peak_pressure) / 0.02, rtol=1e-8)


@pytest.mark.parametrize("rheology", _RHEOLOGIES)
def test_warm_start_values_do_not_recompile(rheology):
    from jaxwear._macro.reynolds import classical, generalised
    jitted = generalised._solve_jit if rheology is SLURRY else classical._solve
    base = _solve(rheology)
    _solve(rheology, initial=base.pressure)
    n = jitted._cached._cache_size()
    assert n >= 1  # the solve went through this compiled function
    _solve(rheology, initial=1.001 * base.pressure)
    assert jitted._cached._cache_size() == n


@pytest.mark.parametrize("bad", [-1.0, np.nan, np.inf])
def test_worn_bad_values_are_refused(bad):
    worn = jnp.zeros(GRID.shape).at[3, 4].set(bad)
    with pytest.raises(ValueError, match=r"worn .*(range|finite)"):
        ReynoldsProblem(GRID, thesis_gap(), SLURRY, 0.0, U2, worn=worn)


def test_worn_negative_names_value_and_range():
    with pytest.raises(ValueError, match=r"worn = .*min -1.*valid range is \[0, inf\] m"):
        ReynoldsProblem(GRID, thesis_gap(), SLURRY, 0.0, U2, worn=-jnp.ones(GRID.shape))


def test_worn_wrong_shape_is_refused():
    with pytest.raises(ValueError, match=r"worn has shape \(3, 3\)"):
        ReynoldsProblem(GRID, thesis_gap(), SLURRY, 0.0, U2, worn=jnp.zeros((3, 3)))


def test_worn_check_skipped_under_jit_and_grad():
    def load(depth):
        worn = jnp.full(GRID.shape, depth)
        pr = ReynoldsProblem(GRID, thesis_gap(), Newtonian(0.02), 0.0, U2, worn=worn)
        return solve_reynolds(pr).load

    g = eqx.filter_jit(jax.grad(load))(jnp.asarray(0.1e-6))
    assert np.isfinite(float(g))


def test_initial_pressure_wrong_shape_is_refused():
    with pytest.raises(ValueError, match="initial_pressure has shape"):
        _solve(SLURRY, initial=jnp.zeros((2, 2)))

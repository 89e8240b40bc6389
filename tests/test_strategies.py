"""Strategies as values: Newton starts, smoothers, linear solvers, gaps, the cavity pressure."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw
from jaxwear._macro.finite_volume import apply_diffusion, classical_conductances, couette_rhs
from jaxwear._macro.geometry import AbstractGap, face_gaps, thesis_gap
from jaxwear._macro.grid import Grid
from jaxwear._macro.reynolds import jfo
from jaxwear._macro.reynolds.generalised import NewtonSettings
from jaxwear._macro.reynolds.problem import ReynoldsProblem, solve_reynolds
from jaxwear._numerics.multigrid import multigrid_preconditioner

from _fd import central_difference

L = 1.0e-3
TINY = Grid.graded(-L, L, -L, L, h_min=40e-6, growth=1.5, multiple=8)  # 16 x 16 cells


def test_former_strings_map_to_the_strategy_modules():
    assert NewtonSettings(start="couette") == NewtonSettings(start=jw.CouetteStart())
    assert NewtonSettings(start="b30") == NewtonSettings(start=jw.B30Start())
    assert NewtonSettings() == NewtonSettings(start=jw.CouetteStart(),
                                              smoother=jw.LineSmoother())
    assert NewtonSettings(smoother="point").smoother == jw.PointSmoother()
    # the default linear solver is GMRES with the former settings
    assert NewtonSettings(restart=20, max_linear=50).krylov == jw.GMRES(restart=20, max_steps=50)
    hash(NewtonSettings(start="b30", smoother="point"))  # static: must hash
    with pytest.raises(ValueError, match="NewtonSettings.start = 'newton'"):
        NewtonSettings(start="newton")
    with pytest.raises(ValueError, match="smoother = 'jacobi'"):
        NewtonSettings(smoother="jacobi")
    with pytest.raises(ValueError, match="initial_pressure"), pytest.warns(UserWarning):
        NewtonSettings(start=jw.WarmStart(jnp.zeros(TINY.shape)))  # (a static array: warned)
    with pytest.raises(ValueError, match="linear_solver"):
        NewtonSettings(linear_solver="gmres")


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_smoother_modules_and_names_give_the_same_vcycle():
    fg = face_gaps(thesis_gap(), TINY, None, 3)
    Kx, Ky = classical_conductances(TINY, fg, 0.02)
    r = couette_rhs(TINY, fg, 0.0, 2.67)
    for name, module in (("line", jw.LineSmoother()), ("point", jw.PointSmoother())):
        a = multigrid_preconditioner(TINY, Kx, Ky, smoother=name)(r)
        b = multigrid_preconditioner(TINY, Kx, Ky, smoother=module)(r)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_cg_and_gmres_strategies_solve_the_classical_system():
    # The same SPD system by either linear solver, against a dense solve.
    fg = face_gaps(thesis_gap(), TINY, None, 3)
    Kx, Ky = classical_conductances(TINY, fg, 0.02)
    b = couette_rhs(TINY, fg, 0.0, 2.67)
    A = lambda p: apply_diffusion(TINY, Kx, Ky, p)  # noqa: E731
    M = multigrid_preconditioner(TINY, Kx, Ky)
    dense = jax.vmap(lambda e: A(e.reshape(TINY.shape)).ravel())(jnp.eye(b.size)).T
    ref = jnp.linalg.solve(dense, b.ravel()).reshape(TINY.shape)
    for solver in (jw.CG(max_steps=100), jw.GMRES(restart=40, max_steps=200)):
        out = solver.solve(A, b, M, 1e-12)
        assert bool(out.converged)
        # residual 1e-12 relative; the condition number of this graded system is ~1e4
        np.testing.assert_allclose(out.x, ref, rtol=0, atol=1e-7 * float(jnp.abs(ref).max()))


def test_gaps_share_an_abstract_base():
    assert isinstance(thesis_gap(), AbstractGap)
    assert isinstance(jw.InclinedSlider(2e-6, 1e-6, -L, L), AbstractGap)
    with pytest.raises(TypeError):
        AbstractGap()


def test_flow_curve_model_class_is_the_same_fit_as_its_key():
    g = np.logspace(0, 3, 20)
    t = 10.0 + 2.0 * g**0.5
    by_class = jw.fit_flow_curve(g, t, jw.HerschelBulkley)
    by_key = jw.fit_flow_curve(g, t, "hb")
    assert by_class.model == "hb" and by_class.params == by_key.params
    assert by_class.result == jw.RESULTS.successful and by_class.converged
    # noiseless data of the model itself: parameters back to 1e-6
    np.testing.assert_allclose([by_class.params[k] for k in ("tau_y", "C", "n")],
                               [10.0, 2.0, 0.5], rtol=1e-6)
    with pytest.raises(ValueError, match="model = Newtonian"):
        jw.fit_flow_curve(g, t, jw.Newtonian)


def _net_load(p_cav):
    pr = ReynoldsProblem(TINY, thesis_gap(), jw.Newtonian(0.02), 0.0, 2.67)
    sol = solve_reynolds(pr, cavitation=jw.JFOCavitation(p_cav))
    return jnp.sum(sol.pressure * TINY.cell_area)  # the cavity (p = p_c) included


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_cavitation_pressure_gradient_against_central_differences():
    flooded = solve_reynolds(ReynoldsProblem(TINY, thesis_gap(), jw.Newtonian(0.02), 0.0, 2.67))
    p_cav = -0.05 * float(flooded.peak_pressure)
    g = jax.grad(_net_load)(p_cav)
    # Central differences, step 1e-4 relative: the cavity keeps its cells (no switching),
    # truncation ~1e-8, solve noise ~1e-11 / 1e-4; 1e-5 relative is the target.
    fd = central_difference(_net_load, (p_cav,), 0, 1e-4)
    assert abs(float(g)) > 0
    np.testing.assert_allclose(float(g), float(fd), rtol=1e-5)


def test_cavitation_pressure_values_do_not_recompile():
    _net_load(-100.0)
    n = jfo._solve_jit._cached._cache_size()
    _net_load(-200.0)
    assert jfo._solve_jit._cached._cache_size() == n

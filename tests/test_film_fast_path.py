"""The fast film path (default) against the former path kept as the reference.

The defaults are one linearised film solve per tangent set (``FilmQuadrature.tangents =
"linearise"``), the fused residual-and-Jacobian per-point Newton step (``newton = "fused"``), the
16385-point fluidity table (``table_points``) and predicted film stresses as the warm start of
the line-search trials (``NewtonSettings.predict_stresses``). The reference is the former path:
``"per_direction"``, ``"reference"``, 4097 points, no prediction. Both solve the same equations
to the same tolerances, so they agree to those tolerances, not bit for bit.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw
from jaxwear._macro.film import FilmQuadrature, film_state
from jaxwear._macro.film_inverse import film_rheology

SF32 = (61.01, 5.26, 0.48, 2.0)  # Tab. B-2 / B-6: tau_y Pa, C Pa s^n, n -, m s
REF_QUAD = FilmQuadrature(tangents="per_direction", newton="reference", table_points=4097)
REF_SETTINGS = jw.NewtonSettings(predict_stresses=False)


def _points():
    """Film points of the thesis film's range: gaps 1-80 um, gradients up to 1e9 Pa/m."""
    rng = np.random.default_rng(0)
    h = 10 ** rng.uniform(-6, np.log10(80e-6), 64)
    gx = rng.choice([-1, 1], 64) * 10 ** rng.uniform(5, 9, 64)
    gy = rng.choice([-1, 1], 64) * 10 ** rng.uniform(4, 9, 64)
    return jnp.asarray(h), jnp.asarray(gx), jnp.asarray(gy)


def test_fine_table_fluidity_equals_the_former_table():
    law = jw.Papanastasiou(*SF32)
    t = jnp.asarray(10 ** np.linspace(-8, 6, 2001))
    fine = film_rheology(law, 16385).fluidity(t)
    coarse = film_rheology(law, 4097).fluidity(t)
    # Both polish log g to |log F(g) - log tau| <= 1e-13 and end with one Newton step in g:
    # equal to 1e-12 relative (a few ulps of the 1e-13 polish tolerance).
    np.testing.assert_allclose(fine, coarse, rtol=1e-12)


@pytest.mark.slow  # compile-bound: two film solves
def test_fused_film_newton_equals_the_reference_step():
    law = jw.Papanastasiou(*SF32)
    h, gx, gy = _points()
    fast = film_state(law, h, gx, gy, 0.0, 2.67)
    ref = film_state(law, h, gx, gy, 0.0, 2.67, REF_QUAD)
    assert bool(jnp.all(fast.converged)) and bool(jnp.all(ref.converged))
    # Same iterates, each converged to 1e-12 of its velocity scale: the fluxes agree to 1e-11
    # of the Couette flux h u2 / 2 (the scale of q).
    scale = h * 2.67 / 2
    np.testing.assert_allclose(fast.qx / scale, ref.qx / scale, rtol=0, atol=1e-11)
    np.testing.assert_allclose(fast.qy / scale, ref.qy / scale, rtol=0, atol=1e-11)


@pytest.mark.slow  # compile-bound: four solves, each compiled once
def test_fast_solve_equals_the_reference_solve():
    from jaxwear._macro.geometry import face_gaps
    from jaxwear._macro.reynolds.generalised import solve_generalised

    L = 1.0e-3
    grid = jw.Grid.graded(-L, L, -L, L, h_min=40e-6, growth=1.5, multiple=8)  # 16 x 16
    problem = jw.ReynoldsProblem(grid, jw.thesis_gap(), jw.Papanastasiou(*SF32), 0.0, 2.67)
    fast = jw.solve_reynolds(problem)
    ref = jw.solve_reynolds(problem, quadrature=REF_QUAD, settings=REF_SETTINGS)
    assert bool(fast.converged) and bool(ref.converged)
    # Both meet ||r|| <= 1e-10 ||b_ref|| with films converged to 1e-12: peak and load agree far
    # inside the 1e-4 target (measured ~1e-11).
    assert float(fast.peak_pressure) == pytest.approx(float(ref.peak_pressure), rel=1e-8)
    assert float(fast.load) == pytest.approx(float(ref.load), rel=1e-8)
    # A Newtonian film through the generalised path: the same Newton steps, rounding only.
    fg = face_gaps(jw.thesis_gap(), grid, None, 3)
    args = (grid, fg, jw.Newtonian(0.02), 0.0, 2.67)
    fast = solve_generalised(*args)
    ref = solve_generalised(*args, quadrature=REF_QUAD, settings=REF_SETTINGS)
    np.testing.assert_allclose(
        fast.pressure, ref.pressure, rtol=0, atol=1e-12 * float(jnp.abs(ref.pressure).max())
    )


@pytest.mark.slow  # compile-bound: two face-tangent programs
def test_fast_face_tangents_equal_the_reference():
    from jaxwear._macro.geometry import face_gaps
    from jaxwear._macro.reynolds.flux import face_tangents

    L = 1.0e-3
    grid = jw.Grid.graded(-L, L, -L, L, h_min=40e-6, growth=1.5, multiple=8)  # 16 x 16
    fg = face_gaps(jw.thesis_gap(), grid, None, 3)
    p = jw.solve_classical_reynolds(grid, jw.thesis_gap(), 3e-3, 0.0, 2.67).pressure
    law = jw.Papanastasiou(*SF32)

    def tangents(quad):
        return jax.jit(lambda q: face_tangents(grid, fg, law, 0.0, 2.67, q, quad, None)[1:])(p)

    (fx, fy), (rx, ry) = tangents(FilmQuadrature()), tangents(REF_QUAD)
    for a, b in zip(fx + fy, rx + ry, strict=True):
        # implicit tangents of films converged to 1e-12: equal to 1e-9 of their largest size
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * float(jnp.abs(b).max()))

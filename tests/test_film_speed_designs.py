"""The coupled film iterations (``NewtonSettings(films="joint" | "closed")``) against the former
nested path, and their gradients against central differences.

``"joint"`` carries the face wall stresses as unknowns of the Newton iteration (their 2x2 blocks
condensed into the pressure stencil, no film solve); ``"closed"`` solves the films at every trial
but takes the flux tangents in closed form from the solved films' nodes. Both solve the same
discrete equations to the same tolerances as ``"nested"``, so they agree with it to those
tolerances, not bit for bit.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw
from jaxwear._macro.film import condense, film_blocks, film_state

SF32 = (61.01, 5.26, 0.48, 2.0)  # Tab. B-2 / B-6: tau_y Pa, C Pa s^n, n -, m s
L = 1.0e-3
GRID = jw.Grid.graded(-L, L, -L, L, h_min=40e-6, growth=1.5, multiple=8)  # 16 x 16
# The former path (films="nested", default settings) on GRID, measured 2026-12-20: peak
# pressure (Pa) and p+ load (N); converged to ||r|| = 9.3e-11 ||b_ref||.
NESTED_PEAK = 5150.68299425
NESTED_LOAD = 4.0533190291e-04


def _load(tau_y, settings):
    law = jw.Papanastasiou(tau_y, *SF32[1:])
    pr = jw.ReynoldsProblem(GRID, jw.thesis_gap(), law, 0.0, 2.67)
    sol = jw.solve_reynolds(pr, settings=settings)
    return sol.load, sol.peak_pressure


# Compile-bound: the joint solve's forward and backward programs and a film_state jvp; on the
# shared 2-core machine (load ~30) the two joint tests took ~20 min with their compilation, so
# they run in the slow suite.
@pytest.fixture(scope="module")
def joint():
    settings = jw.NewtonSettings(films="joint")
    (load, peak), grad = jax.value_and_grad(
        lambda t: _load(t, settings), has_aux=True
    )(jnp.asarray(SF32[0]))
    return settings, float(load), float(peak), float(grad)


@pytest.mark.slow
def test_joint_solve_equals_the_nested_solve(joint):
    _, load, peak, _ = joint
    # Both meet ||r|| <= 1e-10 ||b_ref|| (the joint one with every face film's no-slip residual
    # <= 1e-10 of its velocity scale, the nested one to 1e-12): the answers agree to the order
    # of those tolerances times the conditioning; 1e-8 relative leaves a factor ~100 (measured
    # 1e-11 on this grid).
    assert peak == pytest.approx(NESTED_PEAK, rel=1e-8)
    assert load == pytest.approx(NESTED_LOAD, rel=1e-8)


@pytest.mark.slow
def test_joint_gradient_equals_central_differences(joint):
    settings, _, _, grad = joint
    # Central difference of the load in tau_y with a 1e-4 relative step: truncation
    # ~(1e-4)^2 |f'''/f'| ~ 1e-8, rounding ~1e-10 / 1e-4 (the solve tolerance over the
    # step) ~ 1e-6 relative; the implicit gradient is exact to the solve tolerance. 1e-5.
    h = 1e-4 * SF32[0]
    up = float(_load(jnp.asarray(SF32[0] + h), settings)[0])
    dn = float(_load(jnp.asarray(SF32[0] - h), settings)[0])
    assert grad == pytest.approx((up - dn) / (2 * h), rel=1e-5)


@pytest.mark.slow
def test_closed_form_tangents_equal_the_implicit_ones():
    law = jw.Papanastasiou(*SF32)
    rng = np.random.default_rng(0)
    h = jnp.asarray(10 ** rng.uniform(-6, np.log10(80e-6), 32))  # gaps 1-80 um
    gx = jnp.asarray(rng.choice([-1, 1], 32) * 10 ** rng.uniform(5, 9, 32))  # Pa/m
    gy = jnp.asarray(rng.choice([-1, 1], 32) * 10 ** rng.uniform(4, 9, 32))
    st, d_gx = jax.jvp(lambda a: film_state(law, h, a, gy, 0.0, 2.67), (gx,), (jnp.ones(32),))
    _, bl = film_blocks(law, h, gx, gy, 0.0, 2.67, (st.tau_x0, st.tau_y0))
    T, _, _, AB = condense(bl)
    # The closed form is the exact derivative of the discrete quadrature (moving cut included)
    # at a film solved to 1e-12: equal to the custom_root tangent to ~1e-12 of |dqx/dgx|
    # (measured 1.2e-12); without the cut's motion it was 7e-4 off. 1e-9.
    scale = jnp.abs(d_gx.qx)
    np.testing.assert_allclose(T[0][0] / scale, d_gx.qx / scale, rtol=0, atol=1e-9)
    np.testing.assert_allclose(T[1][0] / scale, d_gx.qy / scale, rtol=0, atol=1e-9)
    np.testing.assert_allclose(-AB[0][0], d_gx.tau_x0, rtol=1e-9, atol=0)
    # and the flux of the blocks, int (h - z) phi tau dz, is the centred flux of film_state
    # where R = 0: to 1e-10 of the Couette flux (films solved to 1e-12 of their scale)
    np.testing.assert_allclose(bl.q[0] / (h * 1.335), st.qx / (h * 1.335), rtol=0, atol=1e-10)


def test_bad_film_coupling_is_refused():
    with pytest.raises(ValueError, match=r"NewtonSettings.films = 'monolithic'.*'joint'"):
        jw.NewtonSettings(films="monolithic")

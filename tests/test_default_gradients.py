"""Implicit gradients of the film solves against central differences, in the default run.

The slow suite checks them on 24^2 (tests/test_generalised.py, tests/test_cavitation.py); here
the same checks run on the cheapest grids where they mean something:
- the generalised (Papanastasiou) solve on the 16 x 16 graded grid of the hard-corner test
  (h_min 40 um, growth 1.5, 2 mm square): the tip is under-resolved, but the discrete peak and
  load are smooth functions of tau_y, C and n, which is all a gradient check needs;
- JFO with the SF 32 % slurry on the same grid (d load / d tau_y, d load / d C);
- JFO with a Newtonian film on the 80 x 80 thesis grid of `test_headline_numbers.py` (shared
  compiled solve, same xdist worker), d load / d eta (slow suite; the default run checks the
  JFO Newtonian gradients on a smaller grid in `test_cavitation.py`).

Step and tolerance. Central differences with relative step h = 1e-4: truncation O(h^2)
(measured on the 16^2 grid, generalised solve: 5.5e-6 at h = 1e-3 and 5.5e-8 at h = 1e-4 for
the worst parameter, n; 1e-11 to 5e-11 for tau_y and C; JFO slurry: 2.7e-11 and 1.1e-11 for
tau_y and C), rounding and solver noise ~ rtol / h = 1e-12 / 1e-4 = 1e-8. 1e-6 relative is 15x
the worst measured difference. The Newtonian JFO load is linear in eta, so there only the noise
remains.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw

from _fd import central_difference
from _thesis_film import SETTINGS, SF32, thesis_grid

L = 1.0e-3
TINY = jw.Grid.graded(-L, L, -L, L, h_min=40e-6, growth=1.5, multiple=8)
THESIS_GRID = thesis_grid(1)  # 80 x 80
RTOL = 1e-6  # see the module docstring


def _solve(grid, rheology, cavitation):
    problem = jw.ReynoldsProblem(grid, jw.thesis_gap(), rheology, 0.0, 2.67)
    return jw.solve_reynolds(problem, cavitation=cavitation, settings=SETTINGS)


def test_generalised_peak_and_load_gradients_in_tau_y_c_n():
    assert TINY.shape == (16, 16)

    def outputs(tau_y, C, n):
        sol = _solve(TINY, jw.Papanastasiou(tau_y, C, n, SF32[3]), jw.NoCavitation())
        return jnp.stack([sol.peak_pressure, sol.load])

    args = SF32[:3]
    jac = np.stack([np.asarray(j) for j in jax.jacrev(outputs, argnums=(0, 1, 2))(*args)], 1)
    # measured: d peak / d (tau_y, C, n) = 2.65 Pa/Pa, 948 Pa/(Pa s^n), 6.08e4 Pa;
    # d load / d (...) = 1.64e-7 N/Pa, 7.52e-5 N/(Pa s^n), 4.74e-3 N: all clearly nonzero.
    assert np.all(np.abs(jac) > 0)
    for k in range(3):
        fd = central_difference(lambda *a: np.asarray(outputs(*a)), list(args), k, 1e-4)
        np.testing.assert_allclose(jac[:, k], fd, rtol=RTOL)


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_jfo_slurry_load_gradients_in_tau_y_and_c():
    def load(tau_y, C):
        rheology = jw.Papanastasiou(tau_y, C, SF32[2], SF32[3])
        return _solve(TINY, rheology, jw.JFOCavitation()).load

    args = SF32[:2]
    grads = jax.grad(load, argnums=(0, 1))(*args)
    for k, g in enumerate(grads):
        fd = central_difference(lambda *a: float(load(*a)), list(args), k, 1e-4)
        np.testing.assert_allclose(float(g), fd, rtol=RTOL)


# The JFO Newtonian gradients (eta, h_c0, u2) are checked in the default run on a smaller grid
# (tests/test_cavitation.py::test_newtonian_gradients); this one on the 80^2 thesis grid adds
# the compile of its adjoint (~30 s on 2 cores), so it runs in CI's slow suite.
@pytest.mark.slow  # compile-bound
@pytest.mark.xdist_group("thesis_film")  # shares the 80^2 JFO solve of the headline pins
def test_jfo_newtonian_load_gradient_in_eta():
    def load(eta):
        return _solve(THESIS_GRID, jw.Newtonian(eta), jw.JFOCavitation()).load

    eta = 0.02
    g = float(jax.grad(load)(eta))
    fd = central_difference(lambda e: float(load(e)), [eta], 0, 1e-4)
    np.testing.assert_allclose(g, fd, rtol=RTOL)
    # and exactly: p scales with eta (the cavity does not move), so d load / d eta = load / eta
    np.testing.assert_allclose(g, float(load(eta)) / eta, rtol=1e-8)

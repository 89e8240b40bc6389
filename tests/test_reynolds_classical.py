"""Classical Reynolds: closed-form slider, manufactured solution, scipy reference, gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.sparse.linalg as spla

from jaxwear._macro.finite_volume import diffusion_matrix_scipy
from jaxwear._macro.geometry import InclinedSlider, thesis_gap
from jaxwear._macro.grid import Grid, graded_faces
from jaxwear._macro.reynolds.classical import classical_system, load, solve_classical_reynolds

B = 187.5e-6  # b = L_D / 2 (Tab. B-4), m
ETA, U2 = 0.02, 2.67  # Tab. B-4


def _spsolve(system):
    A = diffusion_matrix_scipy(system.Kx, system.Ky).tocsc()
    return spla.spsolve(A, np.asarray(system.rhs).ravel()).reshape(system.rhs.shape)


# -- infinitely wide inclined slider ------------------------------------------------------------
def _slider_exact(x, L, h_in, h_out, eta, U):
    """Closed form of d/dx(h^3/(12 eta) p') = U/2 h', p(0) = p(L) = 0, h linear."""
    hp = (h_out - h_in) / L
    h = h_in + hp * x
    hm = 2 * h_in * h_out / (h_in + h_out)
    p = 6 * eta * U / hp * (-1 / h + hm / (2 * h**2) + 1 / h_in - hm / (2 * h_in**2))
    K = h_in / h_out
    W = 6 * eta * U * L**2 / (h_in - h_out) ** 2 * (np.log(K) - 2 * (K - 1) / (K + 1))
    return p, W


def _slider_grid(L):
    # infinitely wide: a strip 8 L long in y with p = 0 at its ends; the side leakage decays
    # like exp(-pi |y| / L) and is ~1e-5 at the centre line; y graded towards the centre
    yf = graded_faces(-4 * L, 4 * L, (0.0,), L / 16, 1.3, L, 8)
    return Grid(np.linspace(0.0, L, 65), yf)


def test_inclined_slider_closed_form():
    L, h_in, h_out = 1e-3, 20e-6, 10e-6
    grid = _slider_grid(L)
    sol = solve_classical_reynolds(grid, InclinedSlider(h_in, h_out, 0.0, L), ETA, 0.0, U2)
    assert bool(sol.converged) and float(sol.residual) < 1e-10
    j = int(np.argmin(np.abs(np.asarray(grid.y_centres))))
    x = np.asarray(grid.x_centres)
    p_ref, W_ref = _slider_exact(x, L, h_in, h_out, ETA, U2)
    p_row = np.asarray(sol.pressure[j])
    # second-order discretisation error with dx = L/64: measured 1.4e-3 of the peak
    # (3.6e-4 at L/128, ratio 3.95); the side leakage is below 1e-5
    np.testing.assert_allclose(p_row, p_ref, rtol=0, atol=2e-3 * p_ref.max())
    W = float(np.sum(p_row * np.asarray(grid.dx)))
    np.testing.assert_allclose(W, W_ref, rtol=1.5e-3)  # measured 8.2e-4 (1.9e-4 at L/128)


# -- manufactured solution, observed order ----------------------------------------------------
LM = 1e-3  # domain side, m
H0 = 20e-6
P0 = 1e5


def _h(x, y):
    return H0 * (1.0 + 0.5 * jnp.sin(2 * jnp.pi * x / LM) * jnp.cos(jnp.pi * y / LM))


class _SmoothGap:
    def __call__(self, x, y, worn=None):
        return _h(x, y)


def _p_exact(x, y):
    return P0 * jnp.sin(jnp.pi * x / LM) * jnp.sin(jnp.pi * y / LM) * jnp.exp(x / LM)


def _source_scalar(x, y):
    k = lambda x, y: _h(x, y) ** 3 / (12 * ETA)  # noqa: E731
    qx = lambda x, y: -k(x, y) * jax.grad(_p_exact, 0)(x, y) + 0.5 * U2 * _h(x, y)  # noqa: E731
    qy = lambda x, y: -k(x, y) * jax.grad(_p_exact, 1)(x, y)  # noqa: E731
    return jax.grad(qx, 0)(x, y) + jax.grad(qy, 1)(x, y)


_source = jnp.vectorize(_source_scalar)


def _mms_error(grid):
    sys_ = jax.jit(lambda g: classical_system(g, _SmoothGap(), ETA, 0.0, U2, source=_source))(
        grid)
    p = _spsolve(sys_)
    X, Y = grid.meshgrid()
    pe = np.asarray(_p_exact(X, Y))
    area = np.asarray(grid.cell_area)
    return np.sqrt(np.sum((p - pe) ** 2 * area) / np.sum(pe**2 * area))


@pytest.mark.parametrize("kind", ["uniform", "graded"])
def test_manufactured_solution_second_order(kind):
    errs, hs = [], []
    for k in (1, 2, 4):
        if kind == "uniform":
            grid = Grid.uniform(0.0, LM, 0.0, LM, 16 * k, 16 * k)
        else:  # same smooth map refined: h_min, growth - 1, h_max all divided by k
            grid = Grid.graded(0.0, LM, 0.0, LM, h_min=LM / 80 / k, growth=1 + 0.25 / k,
                               h_max=LM / 10 / k, x_focus=(0.3 * LM,), y_focus=(0.7 * LM,),
                               multiple=1)
        errs.append(_mms_error(grid))
        hs.append(float(jnp.max(grid.dx)))
    orders = np.diff(np.log(errs)) / np.diff(np.log(hs))
    # the scheme is second order on smooth problems; the finest pair must show >= 1.9
    assert orders[-1] >= 1.9, (errs, orders)
    assert errs[-1] < 5e-3


# -- multigrid-CG against scipy on the same discretisation --------------------------------------
def test_solver_matches_spsolve_thesis_case():
    L = 4 * B
    grid = Grid.graded(-L, L, -L, L, h_min=2e-6, growth=1.25, h_max=L / 8, multiple=8)
    gap = thesis_gap()
    sol = solve_classical_reynolds(grid, gap, ETA, 0.0, U2, rtol=1e-12)
    p_ref = _spsolve(jax.jit(lambda g: classical_system(g, gap, ETA, 0.0, U2))(grid))
    # both solve the same matrix; CG stops at ||r|| <= 1e-12 ||b||, which bounds the error by
    # cond(A) * 1e-12 ~ 1e-9 here
    rel = np.linalg.norm(np.asarray(sol.pressure) - p_ref) / np.linalg.norm(p_ref)
    assert rel < 1e-8
    assert int(sol.iterations) < 40


def test_bad_input_and_nonconvergence():
    grid = Grid.uniform(-2 * B, 2 * B, -2 * B, 2 * B, 16, 16)
    with pytest.raises(ValueError, match="eta"):
        solve_classical_reynolds(grid, thesis_gap(), -1.0, 0.0, U2)
    with pytest.raises(ValueError, match="rtol"):
        solve_classical_reynolds(grid, thesis_gap(), ETA, 0.0, U2, rtol=2.0)
    sol = solve_classical_reynolds(grid, thesis_gap(), ETA, 0.0, U2, max_iter=1, rtol=1e-14,
                                   throw=False)
    assert not bool(sol.converged) and float(sol.residual) > 1e-14
    # max_iter and rtol are traced: this reuses the compiled solve of the slider test
    with pytest.raises(Exception, match="did not converge"):
        jax.block_until_ready(solve_classical_reynolds(
            _slider_grid(1e-3), InclinedSlider(20e-6, 10e-6, 0.0, 1e-3), ETA, 0.0, U2,
            max_iter=1, rtol=1e-14))


# -- gradients of peak pressure and load against central differences ----------------------------
def test_gradients_against_finite_differences():
    L = 3 * B
    grid = Grid.graded(-L, L, -L, L, h_min=4e-6, growth=1.3, h_max=L / 6, multiple=8)

    def outputs(eta, h_c0, L_D):
        sol = solve_classical_reynolds(grid, thesis_gap(h_c0, 0.01, L_D), eta, 0.0, U2)
        p = sol.pressure
        return jnp.stack([jnp.max(p), load(grid, p, positive_only=True)])

    x0 = np.array([ETA, 80e-6, 375e-6])
    J = np.stack(jax.jacrev(outputs, argnums=(0, 1, 2))(*x0), axis=1)  # (2 outputs, 3 params)
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1e-6 * x0[k]
        fd = (np.asarray(outputs(*(x0 + e))) - np.asarray(outputs(*(x0 - e)))) / (2 * e[k])
        # central FD with a relative step 1e-6: truncation ~1e-12, rounding ~1e-10 / 1e-6;
        # the peak is smooth as long as its cell does not change, which this step guarantees
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-5)


# -- multigrid building blocks ---------------------------------------------------------------
def test_coarse_conductances_rediscretise_uniform_problem():
    from jaxwear._macro.finite_volume import conductances
    from jaxwear._numerics.multigrid import coarsen_conductances

    fine = Grid.uniform(0.0, 1.0, 0.0, 0.75, 8, 6)
    coarse = Grid.uniform(0.0, 1.0, 0.0, 0.75, 4, 3)
    Kf = conductances(fine, jnp.ones((6, 9)), jnp.ones((7, 8)))
    Kc = conductances(coarse, jnp.ones((3, 5)), jnp.ones((4, 4)))
    # series/parallel rule = exact rediscretisation for uniform conductivity (to rounding)
    for got, ref in zip(coarsen_conductances(*Kf), Kc, strict=False):
        np.testing.assert_allclose(got, ref, rtol=1e-13)


@pytest.mark.parametrize("smoother", ["line", "point"])
def test_multigrid_preconditioner_is_spd_on_odd_grid(smoother):
    from jaxwear._numerics.multigrid import multigrid_preconditioner

    rng = np.random.default_rng(3)
    ny, nx = 5, 7  # odd counts: the last three cells merge
    Kx = jnp.asarray(10.0 ** rng.uniform(-3, 3, (ny, nx + 1)))  # 6 decades of jumps
    Ky = jnp.asarray(10.0 ** rng.uniform(-3, 3, (ny + 1, nx)))
    M = jax.jit(lambda r: multigrid_preconditioner(None, Kx, Ky, smoother=smoother)(r))
    u, v = (jnp.asarray(rng.standard_normal((ny, nx))) for _ in range(2))
    Mu, Mv = M(u), M(v)
    # symmetric V-cycle (pre-smoother reversed after the coarse correction, R = P^T): exact
    # symmetry up to rounding of the ~1e6-conditioned operations
    np.testing.assert_allclose(jnp.vdot(v, Mu), jnp.vdot(u, Mv), rtol=1e-9)
    assert float(jnp.vdot(u, Mu)) > 0 and float(jnp.vdot(v, Mv)) > 0

"""The wear transient on the core-drill case (classical film, coarse grid: fast compiles)."""

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jaxwear as jw
from jaxwear._macro import wear as W
from jaxwear._macro.wear.transient import _worn_rms

B = 187.5e-6  # b = L_D / 2, m
ETA = 0.0163  # Newtonian equivalent of the SF 32 % slurry (B.30), Pa s


def _problem(eta=ETA, h_c0=80e-6):
    half = 6 * B
    grid = jw.Grid.graded(-half, half, -half, half, h_min=8e-6, growth=1.4, h_max=half / 5,
                          multiple=8)
    return jw.ReynoldsProblem(grid, jw.thesis_gap(h_c0=h_c0), jw.Newtonian(eta), 0.0, 2.67)


LAW = W.MultiscaleWearLaw(attack_angle_law="printed")
TIGHT = dfx.PIDController(rtol=1e-8, atol=1e-14)


def test_transient_matches_scipy_on_the_same_vector_field():
    pr = _problem()
    sol = W.solve_wear(pr, LAW, 761.0, save_times=[0.0, 367.0, 761.0],
                       stepsize_controller=TIGHT, max_steps=4096)
    # the state's derivative: the continued matrix level's rate (also under the exposed
    # pyramid, where the surface is the pyramid's), the transient's default exposure
    rate = jax.jit(lambda w: W.wear_fields(pr, LAW, w).level_rate)
    shape = pr.grid.shape
    ref = solve_ivp(lambda t, y: np.asarray(rate(jnp.asarray(y.reshape(shape)))).ravel(),
                    (0.0, 761.0), np.zeros(np.prod(shape)), method="RK45",
                    t_eval=[0.0, 367.0, 761.0], rtol=1e-9, atol=1e-15)
    assert ref.success
    cap = np.asarray(W.worn_cap(pr))
    ref_w = np.minimum(ref.y.T.reshape((3,) + shape), cap)
    got = np.asarray(sol.worn)
    scale = ref_w[-1].max()
    assert scale > 20e-6  # tens of um of wear: the case is not trivial
    # both integrate the same field to ~1e-8 relative; the film's gap has a kink where the
    # matrix meets the pyramid (min of the two), which both resolve only to their step
    # rejection (with the former cell exposure the rate itself switched off there and left
    # ~1e-6 of the largest depth)
    assert np.max(np.abs(got - ref_w)) / scale < 1e-5
    lev = ref.y.T.reshape((3,) + shape)
    assert np.max(np.abs(np.asarray(sol.level) - lev)) / lev[-1].max() < 1e-5


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_wear_is_monotone_capped_and_zero_on_the_diamond():
    pr = _problem()
    sol = W.solve_wear(pr, LAW, 761.0, save_times=np.sort(np.r_[np.linspace(0, 761.0, 9), 367.0]))
    w = np.asarray(sol.worn)
    cap = np.asarray(W.worn_cap(pr))
    assert np.all(np.isfinite(w))
    assert np.all(np.diff(w, axis=0) >= -1e-15)  # wear never decreases
    assert np.all(w <= cap + 1e-18)  # the matrix never goes below the pyramid's surface
    assert np.all(w[:, cap == 0.0] == 0.0)  # the exposed diamond does not wear
    hp, hc = np.asarray(sol.protrusion_height()), np.asarray(sol.clearance_height())
    assert hp[0] == pytest.approx(80e-6 - 0.8e-6, rel=1e-12)  # h_c0 - delta_D at t = 0
    assert np.all(np.diff(hp) >= 0) and np.all(np.diff(hc) >= 0)
    assert sol.pwr() > sol.cwr() > 0  # the crater in front of the diamond wears fastest


def _loss(H_star, eta, h_c0):
    law = W.MultiscaleWearLaw(H_star, 0.073e-6, 10e-6, "consistent")
    sol = W.solve_wear(_problem(eta, h_c0), law, 367.0, stepsize_controller=TIGHT,
                       max_steps=1024)
    return jnp.sum(sol.worn[-1] * sol.problem.grid.cell_area) / 1e-15  # worn volume, 1e-15 m^3


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_gradients_through_the_transient_match_central_differences():
    args = (6.39e9, ETA, 80e-6)
    g = jax.grad(_loss, argnums=(0, 1, 2))(*args)
    for k, rel in ((0, 1e-4), (1, 1e-4), (2, 1e-5)):
        e = rel * args[k]
        up, dn = list(args), list(args)
        up[k] += e
        dn[k] -= e
        fd = (float(_loss(*up)) - float(_loss(*dn))) / (2 * e)
        # smooth in each parameter away from cap switches; the tight tolerance keeps the
        # adaptive step choice's contribution below ~1e-7 of the loss
        assert float(g[k]) == pytest.approx(fd, rel=1e-4), k


def test_exposed_diamond_is_reported_not_hidden():
    pr = _problem()
    fast = W.ArchardWearLaw(1 / 6.39e9)
    with pytest.raises(Exception, match="max_protrusion"):
        W.solve_wear(pr, fast, 2000.0, max_protrusion=85e-6)
    sol = W.solve_wear(pr, fast, 2000.0, max_protrusion=85e-6, throw=False,
                       save_times=[0.0, 2000.0])
    assert sol.result == jw.RESULTS.diamond_exposed
    assert not np.isfinite(np.asarray(sol.ts)[-1])  # the end was never reached


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_stiffness_estimate_against_the_dense_jacobian():
    pr = _problem()
    jac = jax.jacrev(lambda w: W.wear_fields(pr, LAW, w).level_rate)(jnp.zeros(pr.grid.shape))
    n = int(np.prod(pr.grid.shape))
    eig = np.linalg.eigvals(np.asarray(jac).reshape(n, n))
    rho = np.max(np.abs(eig))
    est = float(W.wear_stiffness(pr, LAW, n_iter=30))
    norm2 = np.linalg.norm(np.asarray(jac).reshape(n, n), 2)
    assert est <= norm2 * (1 + 1e-12)  # |J^T v| for a unit v never exceeds ||J||_2
    # J (of the matrix level's rate, the state of the continued exposure) is far from normal
    # (the film couples a cell to its downstream neighbours): 30 power iterations on J^T read
    # 0.64 |lambda_max| here (1.6 |lambda_max| for the former cell-exposure rate). A stiffness
    # judgement is an order-of-magnitude one (|lambda| x span of 1-10 is non-stiff), so the
    # estimate must be within a factor 2 of |lambda_max|; a wrong Jacobian or a broken
    # iteration misses that by orders of magnitude
    assert 0.5 * rho <= est <= 2.0 * rho
    assert rho * 761.0 < 10
    assert est * 761.0 < 10  # the case is not stiff: an explicit solver is the right choice


def test_bad_input_is_refused_before_computing():
    pr = _problem()
    with pytest.raises(ValueError, match="t1"):
        W.solve_wear(pr, LAW, -1.0)
    with pytest.raises(ValueError, match="save_times"):
        W.solve_wear(pr, LAW, 10.0, save_times=[0.0, 20.0])
    with pytest.raises(ValueError, match="max_protrusion"):
        W.solve_wear(pr, LAW, 10.0, max_protrusion=0.0)
    flat = jw.ReynoldsProblem(pr.grid, jw.Gap(80e-6), jw.Newtonian(ETA), 0.0, 2.67)
    with pytest.raises(ValueError, match="diamond"):
        W.solve_wear(flat, LAW, 10.0)


def _slurry_loss(tau_y, C, n, h_c0):
    # the SF 32 % slurry (generalised film) on the 16^2 grid of the default gradient checks,
    # four fixed steps of 25 s (dtmin = dtmax: no adaptive step choice in the derivative)
    half = 1.0e-3
    grid = jw.Grid.graded(-half, half, -half, half, h_min=40e-6, growth=1.5, multiple=8)
    pr = jw.ReynoldsProblem(grid, jw.thesis_gap(h_c0=h_c0), jw.Papanastasiou(tau_y, C, n, 2.0),
                            0.0, 2.67)
    fixed = dfx.PIDController(rtol=1.0, atol=1.0, dtmin=25.0, dtmax=25.0, norm=_worn_rms)
    sol = W.solve_wear(pr, W.MultiscaleWearLaw(attack_angle_law="consistent"), 100.0,
                       stepsize_controller=fixed, dt0=25.0, max_steps=5,
                       settings=jw.NewtonSettings(rtol=1e-12))
    return jnp.sum(sol.worn[-1] * grid.cell_area) / 1e-15  # worn volume, 1e-15 m^3


@pytest.mark.slow  # compile-bound (the generalised film and its adjoint inside diffrax)
def test_slurry_transient_gradients_in_rheology_and_clearance_match_central_differences():
    args = (61.01, 5.26, 0.48, 80e-6)
    g = jax.grad(_slurry_loss, argnums=(0, 1, 2, 3))(*args)
    assert all(float(x) != 0.0 for x in g)
    for k in range(4):
        e = 1e-4 * args[k]
        up, dn = list(args), list(args)
        up[k] += e
        dn[k] -= e
        fd = (float(_slurry_loss(*up)) - float(_slurry_loss(*dn))) / (2 * e)
        # truncation O(1e-8) (relative step 1e-4), film noise rtol / step = 1e-8; fixed steps
        assert float(g[k]) == pytest.approx(fd, rel=1e-5), k


@pytest.mark.slow  # compile-bound (JFO inside diffrax); runs in CI's slow suite
def test_jfo_transient_matches_scipy_on_the_same_vector_field():
    # Mass-conserving cavitation inside the transient. Its first step starts the film solves
    # from a zero pressure, which now starts JFO cold (it failed from P = 1e-30 Pa before), and
    # the later ones from the previous step's pressure; scipy's RK45 on the same jitted field,
    # each evaluation a cold JFO solve, is the reference.
    pr = _problem()
    jfo = jw.JFOCavitation()
    ctrl = dfx.PIDController(rtol=1e-6, atol=1e-12)
    sol = W.solve_wear(pr, LAW, 761.0, save_times=[0.0, 367.0, 761.0], cavitation=jfo,
                       stepsize_controller=ctrl, max_steps=1024)
    assert sol.result == jw.RESULTS.successful
    rate = jax.jit(lambda w: W.wear_fields(pr, LAW, w, cavitation=jfo).level_rate)
    shape = pr.grid.shape
    ref = solve_ivp(lambda t, y: np.asarray(rate(jnp.asarray(y.reshape(shape)))).ravel(),
                    (0.0, 761.0), np.zeros(np.prod(shape)), method="RK45",
                    t_eval=[0.0, 367.0, 761.0], rtol=1e-7, atol=1e-13)
    assert ref.success
    ref_w = np.minimum(ref.y.T.reshape((3,) + shape), np.asarray(W.worn_cap(pr)))
    scale = ref_w[-1].max()
    assert scale > 20e-6
    # measured 1.15e-4 of the largest depth (5.5 nm of 48 um), away from the caps as well: the
    # JFO field is not smooth (cavity cells switch within the film's tolerance, warm-started
    # here, cold in scipy), so the two integrators see slightly different fields; 1e-3
    assert np.max(np.abs(np.asarray(sol.worn) - ref_w)) / scale < 1e-3

"""The fused line-Jacobi steps of the multigrid smoother against their definition, and the
checks of the preconditioner's arguments."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear  # noqa: F401  (float64)
from jaxwear._macro.finite_volume import diffusion_matrix_scipy
from jaxwear._numerics import multigrid as mg

NY, NX = 5, 7


def _conductances(seed):
    rng = np.random.default_rng(seed)
    Kx = 10.0 ** rng.uniform(-1, 1, (NY, NX + 1))
    Ky = 10.0 ** rng.uniform(-1, 1, (NY + 1, NX))
    return Kx, Ky, rng


@pytest.mark.parametrize("direction", ["x", "y"])
@pytest.mark.parametrize("from_zero", [False, True])
def test_fused_line_step_is_damped_line_jacobi(direction, from_zero):
    # z + omega T^-1 (r - A z), T = the line blocks of A (couplings along `direction` only),
    # by dense linear algebra; the fused step forms r - N z inside the scans instead
    Kx, Ky, rng = _conductances(1)
    A = diffusion_matrix_scipy(Kx, Ky).toarray()
    j, i = np.divmod(np.arange(NX * NY), NX)
    same_line = (j[:, None] == j[None, :]) if direction == "x" else (i[:, None] == i[None, :])
    T = np.where(same_line, A, 0.0)
    r = rng.standard_normal((NY, NX))
    z = np.zeros((NY, NX)) if from_zero else rng.standard_normal((NY, NX))
    omega = 0.6
    ref = z.ravel() + omega * np.linalg.solve(T, r.ravel() - A @ z.ravel())
    lev = mg._make_level(jnp.asarray(Kx), jnp.asarray(Ky))
    got = jax.jit(mg._line_relax, static_argnums=(3,))(
        lev, jnp.asarray(r), None if from_zero else jnp.asarray(z), direction, omega
    )
    # conductances within two decades: the line blocks are well conditioned (rounding ~1e-15)
    np.testing.assert_allclose(
        np.asarray(got).ravel(), ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max()
    )


@pytest.mark.slow  # compile-bound (a vmapped V-cycle and a PCG loop)
def test_vcycle_default_damping_is_spd_and_cg_converges():
    # the default (omega = 0.6) V-cycle is symmetric positive definite: its dense matrix is
    # symmetric to rounding, its eigenvalues are positive, and preconditioned CG converges
    from jaxwear._macro.finite_volume import apply_diffusion
    from jaxwear._numerics.cg import pcg

    Kx, Ky, rng = _conductances(2)
    Kx, Ky = jnp.asarray(Kx), jnp.asarray(Ky)
    M = mg.multigrid_preconditioner(None, Kx, Ky)
    eye = jnp.eye(NX * NY).reshape(-1, NY, NX)
    Md = np.asarray(jax.jit(jax.vmap(M))(eye)).reshape(NX * NY, NX * NY).T
    np.testing.assert_allclose(Md, Md.T, rtol=0, atol=1e-12 * np.abs(Md).max())
    assert np.linalg.eigvalsh(0.5 * (Md + Md.T)).min() > 0
    b = jnp.asarray(rng.standard_normal((NY, NX)))
    res = jax.jit(
        lambda b: pcg(lambda p: apply_diffusion(None, Kx, Ky, p), b, M, rtol=1e-12, max_iter=50)
    )(b)
    assert bool(res.converged)
    A = diffusion_matrix_scipy(Kx, Ky).toarray()
    ref = np.linalg.solve(A, np.asarray(b).ravel())
    # residual 1e-12 relative, condition number of A ~1e2: error ~1e-10 of the solution
    np.testing.assert_allclose(
        np.asarray(res.x).ravel(), ref, rtol=0, atol=1e-9 * np.abs(ref).max()
    )


def test_bad_damping_and_smoothing_steps_raise():
    Kx, Ky = jnp.ones((NY, NX + 1)), jnp.ones((NY + 1, NX))
    with pytest.raises(ValueError, match=r"omega = 1.5 .*\(0, 1\]"):
        mg.multigrid_preconditioner(None, Kx, Ky, omega=1.5)
    with pytest.raises(ValueError, match="omega = 0"):
        mg.multigrid_preconditioner(None, Kx, Ky, omega=0.0)
    with pytest.raises(ValueError, match="n_smooth = 0 must be a positive integer"):
        mg.multigrid_preconditioner(None, Kx, Ky, n_smooth=0)

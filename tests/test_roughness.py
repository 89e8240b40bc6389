"""Roughness parameters (Eq. C.1-C.4) against hand-computed values, closed forms and scipy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats

from jaxwear import roughness_parameters


def test_hand_computed_symmetric():
    # z' = [-2, -1, 0, 1, 2]: Ra = 6/5, Rq = sqrt(2), Rsk = 0, Rku = (34/5) / 4 = 1.7
    r = roughness_parameters(jnp.array([0.0, 1.0, 2.0, 3.0, 4.0]))
    # float64 rounding only: a few ulps
    assert float(r.ra) == pytest.approx(1.2, rel=1e-14)
    assert float(r.rq) == pytest.approx(np.sqrt(2.0), rel=1e-14)
    assert abs(float(r.rsk)) < 1e-14
    assert float(r.rku) == pytest.approx(1.7, rel=1e-14)


def test_hand_computed_two_level():
    # z = [0, 0, 0, 3]: a two-level (Bernoulli p = 1/4, jump 3) profile.
    # Ra = 9/8, Rq = 3 sqrt(3)/4, Rsk = (1 - 2p)/sqrt(p(1-p)) = 2/sqrt(3),
    # Rku = (1 - 6 p (1-p)) / (p (1-p)) + 3 = 7/3
    r = roughness_parameters(jnp.array([0.0, 0.0, 0.0, 3.0]))
    assert float(r.ra) == pytest.approx(9 / 8, rel=1e-14)
    assert float(r.rq) == pytest.approx(3 * np.sqrt(3) / 4, rel=1e-14)
    assert float(r.rsk) == pytest.approx(2 / np.sqrt(3), rel=1e-13)
    assert float(r.rku) == pytest.approx(7 / 3, rel=1e-13)


def test_sine_closed_form():
    # z = A sin(2 pi k x / L) on N equally spaced points over whole periods: the discrete means of
    # sin^2 and sin^4 are exactly 1/2 and 3/8 (trigonometric polynomials of degree < N); with M
    # (even) points per period, sum_j |sin(2 pi j / M)| = 2 cot(pi / M) exactly, -> 2/pi as M grows.
    A, N = 0.5e-6, 4000
    x = np.arange(N) / N
    r = roughness_parameters(A * jnp.sin(2 * np.pi * 5 * x))
    assert float(r.rq) == pytest.approx(A / np.sqrt(2), rel=1e-12)
    assert abs(float(r.rsk)) < 1e-10
    assert float(r.rku) == pytest.approx(1.5, rel=1e-12)
    M = N // 5
    assert float(r.ra) == pytest.approx(A * 2 / M / np.tan(np.pi / M), rel=1e-12)
    assert float(r.ra) == pytest.approx(2 * A / np.pi, rel=1e-5)  # the continuous limit


def test_against_scipy_random_profile():
    rng = np.random.default_rng(3)
    z = rng.gamma(2.0, 0.3e-6, size=(4, 500))  # skewed heights
    r = roughness_parameters(jnp.asarray(z))
    zp = z - z.mean(axis=-1, keepdims=True)
    np.testing.assert_allclose(r.ra, np.abs(zp).mean(-1), rtol=1e-12)
    np.testing.assert_allclose(r.rq, z.std(axis=-1), rtol=1e-12)
    np.testing.assert_allclose(r.rsk, scipy.stats.skew(z, axis=-1), rtol=1e-10)
    np.testing.assert_allclose(r.rku, scipy.stats.kurtosis(z, axis=-1, fisher=False), rtol=1e-10)


def test_linear_detrend_removes_tilt():
    rng = np.random.default_rng(4)
    x = np.linspace(0.0, 100e-6, 300)
    z = rng.normal(0.0, 0.2e-6, 300)
    z -= np.polyval(np.polyfit(x, z, 1), x)  # no trend of its own
    tilted = z + 3e-3 * x + 1e-6
    a = roughness_parameters(jnp.asarray(z))
    b = roughness_parameters(jnp.asarray(tilted), jnp.asarray(x), detrend="linear")
    for f in ("ra", "rq", "rsk", "rku"):
        # least-squares removal of an exact line: rounding only (heights ~1e-7, tilt ~3e-7)
        np.testing.assert_allclose(getattr(b, f), getattr(a, f), rtol=1e-7, atol=1e-18)


def test_gradients_match_finite_differences():
    rng = np.random.default_rng(5)
    z0 = jnp.asarray(rng.normal(0.0, 1.0, 40))
    v = jnp.asarray(rng.normal(0.0, 1.0, 40))
    for name in ("ra", "rq", "rsk", "rku"):
        f = lambda z, name=name: getattr(roughness_parameters(z), name)  # noqa: E731
        g = jnp.dot(jax.grad(f)(z0), v)
        h = 1e-6
        fd = (f(z0 + h * v) - f(z0 - h * v)) / (2 * h)
        # central differences: O(h^2) truncation ~1e-12, rounding ~1e-16/h = 1e-10
        assert float(g) == pytest.approx(float(fd), rel=1e-7, abs=1e-9)


def test_flat_profile_and_jit_vmap():
    flat = roughness_parameters(jnp.full(10, 2e-6))
    assert float(flat.ra) == 0.0 and float(flat.rq) == 0.0
    assert np.isnan(float(flat.rsk)) and np.isnan(float(flat.rku))
    g = jax.grad(lambda z: roughness_parameters(z).rq + roughness_parameters(z).ra)(
        jnp.full(10, 2e-6)
    )
    assert np.all(np.isfinite(np.asarray(g)))
    rng = np.random.default_rng(6)
    z = jnp.asarray(rng.normal(size=(3, 50)))
    batched = jax.jit(jax.vmap(roughness_parameters))(z)
    direct = roughness_parameters(z)
    np.testing.assert_allclose(batched.rku, direct.rku, rtol=1e-13)


def test_bad_options():
    with pytest.raises(ValueError, match="detrend"):
        roughness_parameters(jnp.ones(5), detrend="quadratic")
    with pytest.raises(ValueError, match="abscissae"):
        roughness_parameters(jnp.ones(5), detrend="linear")

"""Film integrals: slot fluxes against closed forms, Newtonian limit, velocity profile,
gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwear._macro.film import FilmQuadrature, film_state
from jaxwear._macro.film_inverse import film_rheology
from jaxwear._macro.film_profiles import film_profiles, velocity_at
from jaxwear._rheology import Bingham, Newtonian, Papanastasiou, PowerLaw

from _fd import central_difference

H = jnp.array([80e-6, 20e-6, 1e-6, 45e-6])
GX = jnp.array([1e8, -3e7, 5e9, 2e6])
GY = jnp.array([0.0, 2e7, -1e9, 4e6])


def test_newtonian_flux_is_classical_to_rounding():
    eta = 0.02
    st = film_state(Newtonian(eta), H, GX, GY, 0.3, 2.67, FilmQuadrature(n_points=2))
    k = H**3 / (12 * eta)
    # Two Gauss points integrate the quadratic moments exactly: rounding only (float64).
    np.testing.assert_allclose(st.qx, -k * GX + H * (0.3 + 2.67) / 2, rtol=1e-13)
    np.testing.assert_allclose(st.qy, -k * GY, rtol=1e-13)
    np.testing.assert_allclose(st.S, k, rtol=1e-13)
    assert bool(jnp.all(st.converged))


@pytest.mark.parametrize("n", [0.2, 0.48, 1.0, 1.5])
def test_power_law_slot_flux(n):
    C = 5.26
    h = jnp.array([80e-6, 10e-6, 50e-6])
    G = jnp.array([1e6, 1e8, -1e7])
    st = film_state(PowerLaw(C, n), h, G, 0.0, 0.0, 0.0, FilmQuadrature(n_points=8))
    a = h / 2
    exact = -jnp.sign(G) * 2 * n / (2 * n + 1) * (jnp.abs(G) / C) ** (1 / n) * a ** (2 + 1 / n)
    # The film is cut where tau changes sign, so each part is a pure power of z with the
    # |z|^(1/n - 1) singularity at a panel end: Gauss-Legendre converges fast for n <= 1
    # (measured < 1e-11); for n = 1.5 the integrand is infinite at the end (exponent -1/3) and the
    # rule converges algebraically (measured 2.3e-6 with 8 points).
    np.testing.assert_allclose(st.qx, exact, rtol=1e-8 if n <= 1 else 1e-5)


def test_bingham_slot_flux():
    tau_y, eta0 = 61.0, 0.11
    G = jnp.array([3e6, 1e7, 1e8])
    h = jnp.full(3, 80e-6)
    st = film_state(Bingham(tau_y, eta0), h, G, 0.0, 0.0, 0.0, FilmQuadrature(16, 8))
    a = h / 2
    r = tau_y / (G * a)
    exact = -2 * a**3 * G / (3 * eta0) * (1 - 1.5 * r + 0.5 * r**3)  # Buckingham slot flux
    # The plug edge |tau| = tau_y is a kink inside a panel: composite Gauss error O(panel^2),
    # measured ~1e-5 with 8 panels of 16 points.
    np.testing.assert_allclose(st.qx, exact, rtol=1e-4)


def test_papanastasiou_tends_to_bingham():
    tau_y, eta0 = 61.0, 0.11
    G = jnp.array([3e6, 1e7])
    h = jnp.full(2, 80e-6)
    st = film_state(
        Papanastasiou(tau_y, eta0, 1.0, 1e4), h, G, 0.0, 0.0, 0.0, FilmQuadrature(16, 8)
    )
    a = h / 2
    r = tau_y / (G * a)
    exact = -2 * a**3 * G / (3 * eta0) * (1 - 1.5 * r + 0.5 * r**3)
    # m = 1e4 s: regularisation error ~ 1/(m gdot) weighted over the film, below 1e-3 here.
    np.testing.assert_allclose(st.qx, exact, rtol=1e-3)


def test_tabulated_papanastasiou_matches_rheology():
    t = jnp.concatenate([jnp.zeros(1), jnp.geomspace(1e-14, 1e12, 4000)])
    for p in [
        (61.01, 5.26, 0.48, 2.0),
        (500.0, 5.26, 0.2, 1000.0),
        (0.0, 5.26, 1.5, 0.1),
        (500.0, 0.1, 1.5, 1000.0),
    ]:
        law = Papanastasiou(*p)
        a = film_rheology(law).fluidity(t)
        b = law.fluidity(t)
        # Both invert the same law to rounding (log-residual 1e-13 or below).
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=0)


def test_newtonian_couette_poiseuille_velocity():
    eta, u1, u2 = 0.02, 0.5, 2.67
    h = jnp.array([80e-6, 30e-6])
    G = jnp.array([4e7, -1e8])
    st = film_state(Newtonian(eta), h, G, 0.0, u1, u2)
    z = jnp.array([0.3, 0.9]) * h
    u, v = velocity_at(Newtonian(eta), st, h, G, 0.0, u1, z)
    exact = G / (2 * eta) * z * (z - h) + (1 - z / h) * u1 + z / h * u2  # B.11
    np.testing.assert_allclose(u, exact, rtol=1e-12)
    np.testing.assert_allclose(v, 0.0, atol=1e-15)
    prof = film_profiles(Newtonian(eta), st, h, G, 0.0, u1, n_heights=5)
    np.testing.assert_allclose(prof["u"][:, 0], u1, rtol=1e-12)
    np.testing.assert_allclose(prof["u"][:, -1], u2, rtol=1e-12)
    np.testing.assert_allclose(prof["viscosity"], eta, rtol=1e-12)


def test_wall_velocity_matches_no_slip_non_newtonian():
    law = Papanastasiou(61.01, 5.26, 0.48, 2.0)
    st = film_state(law, H, GX, GY, 0.0, 2.67)
    u, v = velocity_at(law, st, H, GX, GY, 0.0, H)
    # No slip at z = h is what the stress solve enforces (relative tolerance 1e-12 of the
    # velocity scale; absolute 1e-9 m/s against ~m/s velocities).
    np.testing.assert_allclose(u, 2.67, atol=1e-9)
    np.testing.assert_allclose(v, 0.0, atol=1e-9)
    assert bool(jnp.all(st.converged))


@pytest.mark.slow
def test_stress_solve_extreme_rheologies_no_nan():
    key = jax.random.PRNGKey(0)
    h = 1e-6 + 79e-6 * jax.random.uniform(key, (400,))
    g = 1e8 * jax.random.normal(key, (400,))
    for p in [
        (500.0, 5.26, 0.2, 1000.0),
        (500.0, 5.26, 1.5, 0.1),
        (0.0, 5.26, 1.5, 0.1),
        (0.0, 0.1, 0.2, 0.1),
    ]:
        st = film_state(Papanastasiou(*p), h, g, 0.3 * g, 0.0, 2.67)
        assert bool(jnp.all(st.converged)), p
        assert bool(jnp.all(jnp.isfinite(st.qx)) and jnp.all(jnp.isfinite(st.qy)))


@pytest.mark.slow
def test_flux_gradients_against_central_differences():
    def q(tau_y, C, n, gx, h):
        st = film_state(Papanastasiou(tau_y, C, n, 2.0), h, gx, 2e7, 0.0, 2.67)
        return st.qx + 3.0 * st.qy

    args = (61.01, 5.26, 0.48, 1e8, 50e-6)
    grads = jax.grad(q, argnums=(0, 1, 2, 3, 4))(*args)
    for k, gk in enumerate(grads):
        fd = central_difference(q, args, k, 1e-5)
        # Central differences with a 1e-5 relative step: truncation ~1e-10, rounding ~1e-9.
        np.testing.assert_allclose(gk, fd, rtol=1e-6)

"""Rheology models, inverse flow curve, rheometry and dimensionless helpers (B.1, B.3, B.23,
B.30)."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwear._calibration.rheometry import (
    characteristic_shear_rate,
    cone_plate,
    dimensionless_viscosity,
    herschel_bulkley_number,
    newtonian_equivalent_viscosity,
    solid_fraction,
)
from jaxwear._rheology import (
    FLUIDITY_STRESS_FLOOR,
    Bingham,
    HerschelBulkley,
    Newtonian,
    Papanastasiou,
    PowerLaw,
)

from _fd import central_difference_at

SF32 = dict(tau_y=61.01, C=5.26, n=0.48)  # Tab. B-2 / B-6

# jit-compiled entry points, reused across parameter values (models are array pytrees).
_sr = jax.jit(lambda mod, t: mod.shear_rate(t))
_fl = jax.jit(lambda mod, t: mod.fluidity(t))
_dsr_dtau = jax.jit(jax.grad(lambda t, mod: mod.shear_rate(t)))
_dsr_dpar = jax.jit(jax.grad(lambda mod, t: mod.shear_rate(t)))
ALL_MODELS = [
    Newtonian(0.02),
    PowerLaw(48.96, 0.20),
    PowerLaw(2.0, 1.4),
    Bingham(82.84, 0.11),
    Bingham(0.0, 0.11),
    HerschelBulkley(**SF32),
    HerschelBulkley(0.0, 2.0, 1.3),
    Papanastasiou(**SF32, m=2.0),
    Papanastasiou(0.0, 2.0, 1.3, 2.0),
    Papanastasiou(10.0, 2.0, 1.3, 2.0),
    Papanastasiou(10.0, 2.0, 1.0, 2.0),
]


# --- formulas against hand-computed values ------------------------------------------------


def test_solid_fraction_text_values():
    # B.1 with rho_d = 2650, rho_w = 1000: (50/2650)/(50/2650 + 40/1000) = 0.32051...
    assert float(solid_fraction(50, 40)) == pytest.approx(0.3205128205, rel=1e-10)
    # DESIGN.md §5: 50/50 and 50/45 give 27.4 % and 29.5 % (Tab. B-1's SF column).
    assert float(solid_fraction(50, 50)) == pytest.approx(0.2739726, rel=1e-6)
    assert float(solid_fraction(50, 45)) == pytest.approx(0.2954210, rel=1e-6)


def test_cone_plate_hand_values():
    # T = 1e-3 N m, R = 20 mm: tau = 3e-3 / (2 pi 8e-6) = 59.683 Pa; omega/phi = 2/0.02 = 100.
    tau, g = cone_plate(1e-3, 2.0, 0.02, 0.02)
    assert float(tau) == pytest.approx(3e-3 / (2 * math.pi * 0.02**3), rel=1e-14)
    assert float(tau) == pytest.approx(59.6831, rel=1e-5)
    assert float(g) == pytest.approx(100.0, rel=1e-14)


def test_newtonian_equivalent_viscosity_sf32():
    # B.30: gdot* = 2.67 / 40e-6 = 66750 1/s; eta_N = 5.26 * 66750^(-0.52) = 0.0163 Pa s (thesis).
    r = Papanastasiou(**SF32, m=2.0)
    assert float(characteristic_shear_rate(0.0, 2.67, 80e-6)) == pytest.approx(66750.0, rel=1e-14)
    eta_n = float(newtonian_equivalent_viscosity(r, 0.0, 2.67, 80e-6))
    assert eta_n == pytest.approx(5.26 * 66750.0 ** (-0.52), rel=1e-13)
    assert round(eta_n, 4) == 0.0163


def test_dimensionless_viscosity_matches_dimensional():
    # B.30 (with the corrected sign) is an exact rewriting of B.23: eta / eta_N, to rounding.
    r = Papanastasiou(**SF32, m=2.0)
    g = jnp.logspace(-3, 6, 40)
    eta_n = newtonian_equivalent_viscosity(r, 0.0, 2.67, 80e-6)
    ref = r.viscosity(g) / eta_n
    got = dimensionless_viscosity(r, g, 0.0, 2.67, 80e-6)
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    hb = herschel_bulkley_number(r, 0.0, 2.67, 80e-6)
    # HB = tau_y / (C gdot*^n) (the thesis's printed tau_y / (gdot*^n eta_N) is not dimensionless)
    assert float(hb) == pytest.approx(61.01 / (5.26 * 66750.0**0.48), rel=1e-13)


@pytest.mark.parametrize("g", [1e-3, 0.5, 10.0, 2000.0])
def test_stress_hand_values(g):
    e = math.exp(-2.0 * g)
    hbp = 5.26 * g**0.48 + 61.01 * (1 - e)
    cases = [
        (Newtonian(0.02), 0.02 * g),
        (PowerLaw(48.96, 0.2), 48.96 * g**0.2),
        (Bingham(82.84, 0.11), 82.84 + 0.11 * g),
        (HerschelBulkley(**SF32), 61.01 + 5.26 * g**0.48),
        (Papanastasiou(**SF32, m=2.0), hbp),
    ]
    for model, ref in cases:
        # float64 rounding of a handful of operations: 1e-13 relative.
        assert float(model.stress(g)) == pytest.approx(ref, rel=1e-13)
        assert float(model.stress(-g)) == pytest.approx(-ref, rel=1e-13)  # odd
        assert float(model.viscosity(g)) == pytest.approx(ref / g, rel=1e-13)
        assert float(model.viscosity(-g)) == pytest.approx(ref / g, rel=1e-13)


def test_viscosity_limits_at_zero():
    assert float(Newtonian(0.02).viscosity(0.0)) == 0.02
    assert float(PowerLaw(2.0, 0.5).viscosity(0.0)) == math.inf
    assert float(PowerLaw(2.0, 1.5).viscosity(0.0)) == 0.0
    assert float(HerschelBulkley(**SF32).viscosity(0.0)) == math.inf
    assert float(Papanastasiou(10.0, 2.0, 1.0, 3.0).viscosity(0.0)) == pytest.approx(32.0)
    assert float(Papanastasiou(10.0, 2.0, 1.5, 3.0).viscosity(0.0)) == pytest.approx(30.0)


# --- limits of the regularisation ---------------------------------------------------------


def test_hbp_tends_to_hb_for_large_m():
    # m = 1e6 s and g >= 1e-3: exp(-1000) underflows; the laws agree to float64 rounding.
    g = jnp.logspace(-3, 4, 30)
    hb = HerschelBulkley(**SF32).stress(g)
    hbp = Papanastasiou(**SF32, m=1e6).stress(g)
    np.testing.assert_allclose(hbp, hb, rtol=1e-14)

    # and the error decreases with m. B.2.2 says e_r <= 1e-2 for g >= 2 at m = 2; by hand
    # e_r(2) = 61.01 e^-4 / (61.01 + 5.26 * 2^0.48) = 0.0163, and e_r <= 1e-2 from g = 2.25 on.
    def e_r(m, g):
        return float(
            abs(Papanastasiou(**SF32, m=m).stress(g) / HerschelBulkley(**SF32).stress(g) - 1)
        )

    assert e_r(0.5, 2.0) > e_r(2.0, 2.0) > e_r(10.0, 2.0)
    assert e_r(2.0, 2.0) == pytest.approx(
        61.01 * math.exp(-4) / (61.01 + 5.26 * 2**0.48), rel=1e-12
    )
    assert e_r(2.0, 2.25) < 1e-2 < e_r(2.0, 2.2)


def test_hbp_tends_to_power_law_for_small_m():
    # tau_y (1 - exp(-m g)) <= tau_y m g = 61e-18 g <= 6.1e-13 Pa, against C g^n >= 0.19 Pa.
    g = jnp.logspace(-3, 4, 30)
    pl = PowerLaw(5.26, 0.48).stress(g)
    hbp = Papanastasiou(**SF32, m=1e-18).stress(g)
    np.testing.assert_allclose(hbp, pl, rtol=1e-11)


# --- inverse flow curve -------------------------------------------------------------------


@pytest.mark.parametrize("model", ALL_MODELS, ids=lambda m: type(m).__name__)
def test_inverse_round_trip_each_model(model):
    g = jnp.logspace(-6, 5, 60)
    g2 = _sr(model, model.stress(g))
    tau_y = float(getattr(model, "tau_y", 0.0))
    if isinstance(model, (Bingham, HerschelBulkley)) and tau_y > 0:
        # ideal plateau: every stress up to tau_y maps to 0; above it the closed form.
        np.testing.assert_allclose(model.shear_rate(tau_y * jnp.linspace(0, 1, 5)), 0.0)
    # closed forms: a few roundings; HBP: Newton to ~1 ulp of the stress residual. Near a yield
    # stress the inversion is ill-conditioned: the relative error in g is bounded by a few ulp
    # divided by the log-log slope dlog(tau)/dlog(g) of the flow curve.
    slope = jax.vmap(jax.grad(lambda s: jnp.log(model.stress(jnp.exp(s)))))(jnp.log(g))
    for g_back in (g2, _sr(model, -model.stress(g))):
        err = np.abs(np.asarray(g_back) / np.asarray(g) - 1)
        assert np.max(err * np.asarray(slope)) < 2e-15
        assert np.max(err[np.asarray(slope) > 1e-2]) < 1e-12


def _random_hbp(n_samples, seed):
    rng = np.random.default_rng(seed)
    n = rng.uniform(0.2, 1.5, n_samples)
    tau_y = rng.uniform(0.0, 500.0, n_samples) * (rng.random(n_samples) > 0.1)  # 10 % no yield
    m = 10 ** rng.uniform(-1, 3, n_samples)
    C = 10 ** rng.uniform(-3, 2, n_samples)
    return tau_y, C, n, m


@jax.jit
def _hbp_inv(tau, tau_y, C, n, m):
    return jax.vmap(lambda *a: Papanastasiou(*a[1:]).shear_rate(a[0]))(tau, tau_y, C, n, m)


@jax.jit
def _hbp_fwd(g, tau_y, C, n, m):
    return jax.vmap(lambda *a: Papanastasiou(*a[1:]).stress(a[0]))(g, tau_y, C, n, m)


def test_hbp_inverse_wide_parameter_ranges():
    tau_y, C, n, m = _random_hbp(20000, 0)
    rng = np.random.default_rng(1)
    tau = 10 ** rng.uniform(-8, 7, tau_y.size)
    g = np.asarray(_hbp_inv(tau, tau_y, C, n, m))
    assert np.all(np.isfinite(g)) and np.all(g > 0)
    # backward error: F(g) reproduces |tau| to a few ulp (1e-14 leaves ~50 ulp of margin).
    back = np.asarray(_hbp_fwd(g, tau_y, C, n, m))
    assert np.max(np.abs(back / tau - 1)) < 1e-14
    # forward error from a known shear rate: 1e-12 relative where the flow curve is not flat;
    # on a yield plateau the relative error is bounded by ulp / (dlog tau / dlog g).
    g0 = 10 ** rng.uniform(-6, 5, tau_y.size)
    t0 = _hbp_fwd(g0, tau_y, C, n, m)
    g1 = np.asarray(_hbp_inv(t0, tau_y, C, n, m))
    slope = np.asarray(
        jax.vmap(jax.grad(lambda s, *p: jnp.log(Papanastasiou(*p).stress(jnp.exp(s)))))(
            jnp.log(g0), tau_y, C, n, m
        )
    )
    err = np.abs(g1 / g0 - 1)
    assert np.max(err * slope) < 1e-14
    assert np.max(err[slope > 1e-2]) < 1e-12


def test_inverse_jit_vmap_shapes_and_no_recompile():
    traces = []

    @jax.jit
    def f(model, tau):
        traces.append(1)
        return model.shear_rate(tau), model.fluidity(tau)

    tau = jnp.linspace(-200.0, 200.0, 12).reshape(3, 4)
    g1, _ = f(Papanastasiou(**SF32, m=2.0), tau)
    g2, _ = f(Papanastasiou(19.79, 2.09, 0.53, 2.0), tau)
    assert g1.shape == (3, 4) and len(traces) == 1  # new parameter values: no new trace
    assert not np.allclose(g1, g2)


# --- NaN-safety and limits at zero --------------------------------------------------------


@functools.partial(jax.jit, static_argnums=0)
def _zero_checks(name, model):
    def fn(t, mod):
        return getattr(mod, name)(t)

    t0 = jnp.asarray(0.0)
    return fn(t0, model), jax.grad(fn)(t0, model), jax.grad(fn, argnums=1)(t0, model)


@pytest.mark.parametrize("model", ALL_MODELS, ids=lambda m: type(m).__name__)
def test_zero_stress_values_and_gradients_finite(model):
    for val, grad_tau, grad_par in (
        _zero_checks("shear_rate", model),
        _zero_checks("fluidity", model),
    ):
        leaves = jax.tree_util.tree_leaves(grad_par)
        assert np.isfinite(val) and np.isfinite(grad_tau)
        assert all(np.all(np.isfinite(x)) for x in leaves)
    assert float(model.shear_rate(0.0)) == 0.0
    assert np.isfinite(jax.grad(model.stress)(0.0))
    assert np.all(np.isfinite(jax.grad(model.viscosity)(0.0)))


def test_fluidity_limits_at_zero():
    assert float(Newtonian(0.02).fluidity(0.0)) == pytest.approx(50.0)
    assert float(PowerLaw(2.0, 0.5).fluidity(0.0)) == 0.0
    assert float(PowerLaw(2.0, 1.0).fluidity(0.0)) == pytest.approx(0.5)
    # n > 1, no yield: held at its value at the floor (finite).
    pl = PowerLaw(2.0, 1.5)
    assert float(pl.fluidity(0.0)) == pytest.approx(
        FLUIDITY_STRESS_FLOOR ** (1 / 1.5 - 1) / 2.0 ** (1 / 1.5), rel=1e-12
    )
    assert float(HerschelBulkley(**SF32).fluidity(0.0)) == 0.0
    assert float(Bingham(0.0, 0.1).fluidity(0.0)) == pytest.approx(10.0)
    assert float(Papanastasiou(**SF32, m=2.0).fluidity(0.0)) == 0.0
    # n = 1: tau ~ (C + tau_y m) g; n > 1 with yield: tau ~ tau_y m g.
    assert float(Papanastasiou(10.0, 2.0, 1.0, 3.0).fluidity(0.0)) == pytest.approx(1 / 32.0)
    assert float(Papanastasiou(10.0, 2.0, 1.5, 3.0).fluidity(0.0)) == pytest.approx(1 / 30.0)
    # ... and those limits are approached continuously (1e-7 Pa: tau_y m g dominates C g^n).
    assert float(Papanastasiou(10.0, 2.0, 1.5, 3.0).fluidity(1e-7)) == pytest.approx(
        1 / 30.0, rel=1e-4
    )


def test_fluidity_is_rate_over_stress():
    tau = jnp.logspace(-6, 6, 30)
    for model in ALL_MODELS:
        np.testing.assert_allclose(_fl(model, tau), _sr(model, tau) / tau, rtol=1e-13, atol=0)


# --- gradients against finite differences -------------------------------------------------


@pytest.mark.parametrize("tau", [1e-6, 5.0, 61.0, 80.0, 1e4])
def test_hbp_inverse_gradients_against_finite_differences(tau):
    p0 = dict(tau_y=61.01, C=5.26, n=0.48, m=2.0)

    def g_of(name):
        return lambda v: float(_sr(Papanastasiou(**{**p0, name: v}), tau))

    grads = _dsr_dpar(Papanastasiou(**p0), tau)
    for name in p0:
        # central differences, step 1e-5 relative: truncation ~1e-10, rounding ~1e-11 relative.
        v = p0[name]
        ref = central_difference_at(g_of(name), v, 1e-5 * v)
        # rounding of the difference quotient: ~eps g / (1e-5 v); allow 1e-9 g / v absolute.
        g0 = float(_sr(Papanastasiou(**p0), tau))
        assert float(getattr(grads, name)) == pytest.approx(ref, rel=1e-6, abs=1e-9 * g0 / v)
    model = Papanastasiou(**p0)
    ref_t = central_difference_at(lambda t: float(_sr(model, t)), tau, 1e-5 * tau)
    dgdt = float(_dsr_dtau(jnp.asarray(tau), model))
    assert dgdt == pytest.approx(ref_t, rel=1e-6)
    # and the inverse-function identity dg/dtau = 1 / (dtau/dg) exactly (implicit derivative).
    dtdg = jax.grad(model.stress)(_sr(model, tau))
    assert dgdt == pytest.approx(1 / float(dtdg), rel=1e-12)


def test_vmap_of_grad_matches_finite_differences():
    tau_y, C, n, m = _random_hbp(64, 3)
    tau = 10 ** np.random.default_rng(4).uniform(-3, 4, 64)
    d = jax.jit(jax.vmap(jax.grad(lambda t, *p: Papanastasiou(*p).fluidity(t))))(
        tau, tau_y, C, n, m
    )
    h = 1e-5 * tau
    fj = jax.jit(jax.vmap(lambda *a: Papanastasiou(*a[1:]).fluidity(a[0])))
    f = lambda t: np.asarray(fj(t, tau_y, C, n, m))  # noqa: E731
    ref = (f(tau + h) - f(tau - h)) / (2 * h)
    np.testing.assert_allclose(d, ref, rtol=1e-5, atol=1e-9 * np.max(np.abs(ref)))


@pytest.mark.parametrize(
    "model",
    [PowerLaw(2.0, 0.6), HerschelBulkley(**SF32), Bingham(82.84, 0.11)],
    ids=lambda m: type(m).__name__,
)
def test_closed_form_inverse_gradients(model):
    tau = 300.0
    g = model.shear_rate(tau)
    assert float(jax.grad(model.shear_rate)(tau)) == pytest.approx(
        1 / float(jax.grad(model.stress)(g)), rel=1e-12
    )


# --- bad input ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make, word",
    [
        (lambda: Newtonian(-1.0), "eta"),
        (lambda: PowerLaw(0.0, 0.5), "C"),
        (lambda: PowerLaw(1.0, -0.5), "n"),
        (lambda: Bingham(-1.0, 0.1), "tau_y"),
        (lambda: HerschelBulkley(1.0, 1.0, float("nan")), "n"),
        (lambda: Papanastasiou(1.0, 1.0, 0.5, 0.0), "m"),
        (lambda: solid_fraction(-1.0, 40.0), "m_debris"),
        (lambda: cone_plate(1.0, 1.0, 0.0, 0.02), "radius"),
        (lambda: characteristic_shear_rate(0.0, 1.0, -1e-6), "h"),
    ],
)
def test_bad_parameters_raise(make, word):
    with pytest.raises(ValueError, match=word):
        make()

"""Scratch test: B.4–B.6 geometry, B.7 hardening fit (a round trip through the Fig. B-9
reconstruction, and against scipy), Hertz 3D -> 2D (C.19–C.23)."""

import math

import numpy as np
import pytest
from scipy.optimize import curve_fit as scipy_curve_fit

from jaxwear._calibration.data import (
    FIG_B9,
    SCRATCH_NOISE,
    SCRATCH_SEED,
    generate_scratch_series,
    load_scratch_series,
)
from jaxwear._calibration.hertz import hertz_equivalent_load_2d
from jaxwear._calibration.scratch import (
    attack_angle,
    fit_scratch_hardness,
    hardening_law,
    residual_depth_from_hardness,
    scratch_half_width,
    scratch_hardness,
)

R_S, F_S = 100e-6, 10.0


def test_geometry_hand_values():
    # h_r = 3 um, R_s = 100 um: a = sqrt(600 - 9) um = 24.3105 um; theta = asin(0.243105);
    # H = 10 / (pi a^2 / 2) = 20 / (pi * 591e-12) = 10.772 GPa.
    h = 3e-6
    a = float(scratch_half_width(h, R_S))
    assert a == pytest.approx(math.sqrt(591e-12), rel=1e-14)
    theta = math.asin(math.sqrt(591e-12) / R_S)
    assert float(attack_angle(h, R_S)) == pytest.approx(theta, rel=1e-14)
    H = float(scratch_hardness(F_S, h, R_S))
    assert H == pytest.approx(20 / (math.pi * 591e-12), rel=1e-14)
    assert float(scratch_hardness(F_S, h, R_S)) == pytest.approx(10.772e9, rel=1e-4)


def test_depth_from_hardness_inverts_b6():
    H = np.array([6.39e9, 8e9, 11.3e9])
    h = residual_depth_from_hardness(F_S, H, R_S)
    np.testing.assert_allclose(scratch_hardness(F_S, h, R_S), H, rtol=1e-13)


@pytest.mark.parametrize(
    "call, word",
    [
        (lambda: scratch_half_width(-1e-6, R_S), "h_r"),
        (lambda: scratch_half_width(2e-4, R_S), "h_r"),  # deeper than the tip radius
        (lambda: scratch_hardness(0.0, 1e-6, R_S), "F_s"),
        (lambda: scratch_half_width(1e-6, float("nan")), "R_s"),
        (lambda: hertz_equivalent_load_2d(nu_m=0.6), "nu_m"),
        (lambda: hertz_equivalent_load_2d(modulus_2d="x"), "modulus_2d"),
    ],
)
def test_bad_input(call, word):
    with pytest.raises(ValueError, match=word):
        call()


def test_shipped_series_is_the_documented_generator():
    s = load_scratch_series()
    g = generate_scratch_series(SCRATCH_SEED)
    np.testing.assert_array_equal(s["pass"], g["pass"])
    np.testing.assert_array_equal(s["residual_depth"], g["residual_depth"])
    np.testing.assert_array_equal(s["scratch_hardness"], g["scratch_hardness"])
    # the two columns are the same measurement (B.4/B.6), to rounding.
    np.testing.assert_allclose(scratch_hardness(F_S, s["residual_depth"], R_S),
                               s["scratch_hardness"], rtol=1e-13)


def test_round_trip_fit_recovers_fig_b9():
    """Round trip, not a validation: the series is generated from Fig. B-9's law with 0.1 %
    log-normal noise on the depth (``generate_scratch_series``); the fit must give the
    generating parameters back and leave residuals of the generator's noise level."""
    s = load_scratch_series()
    fit = fit_scratch_hardness(s["pass"], scratch_hardness(F_S, s["residual_depth"], R_S))
    assert fit.passes.min() == 2  # first pass ignored by default
    for k in ("H_star", "delta_H", "kappa"):
        # within the noise: 3 standard errors (0.1 % noise on the depth, 9 points, 3 parameters)
        assert abs(fit.params[k] - FIG_B9[k]) <= 3 * fit.stderr[k], (k, fit.params[k],
                                                                     fit.stderr[k])
    # and close in absolute terms: H* within 1 %, dH within 1 %, kappa within 3 %.
    assert fit.params["H_star"] == pytest.approx(6.39e9, rel=0.01)
    assert fit.params["delta_H"] == pytest.approx(4.906e9, rel=0.01)
    assert fit.params["kappa"] == pytest.approx(0.227, rel=0.03)
    # R² is 1 - RSS/TSS of the fitted passes, recomputed here from the predictions.
    H = fit.hardness
    pred = fit.predict(fit.passes)
    assert fit.r2 == pytest.approx(1 - np.sum((pred - H) ** 2) / np.sum((H - H.mean()) ** 2),
                                   rel=1e-12)
    # The residual scatter is the generator's: relative hardness noise = depth noise sigma
    # (H ~ 1/h for h << R). s^2 (N - 3) / sigma^2 is chi-square with 6 degrees of freedom:
    # its 0.5 % and 99.5 % quantiles (0.676, 18.55) bound s / sigma to [0.34, 1.76]
    # (measured 0.81). A wrong law or a fit stuck short of the optimum leaves a larger scatter.
    s_rel = np.sqrt(np.sum((pred / H - 1) ** 2) / (H.size - 3))
    assert 0.34 * SCRATCH_NOISE <= s_rel <= 1.76 * SCRATCH_NOISE, s_rel


def test_fit_agrees_with_scipy_and_exact_data():
    s = load_scratch_series()
    n, H = s["pass"][1:].astype(float), s["scratch_hardness"][1:]
    fit = fit_scratch_hardness(s["pass"], s["scratch_hardness"])
    ref, cov = scipy_curve_fit(
        lambda x, a, b, k: a + b * np.exp(-k * x), n, H / 1e9, p0=[6.0, 5.0, 0.2],
        ftol=1e-15, xtol=1e-15, gtol=1e-15,
    )
    ref_se = np.sqrt(np.diag(cov)) * np.array([1e9, 1e9, 1.0])
    values = (ref[0] * 1e9, ref[1] * 1e9, ref[2])
    for k, v, se in zip(("H_star", "delta_H", "kappa"), values, ref_se, strict=True):
        # Measured: parameters agree to 1.2e-10 relative (kappa) and standard errors to
        # 1.1e-7; tolerances about 10x the worst agreement.
        assert fit.params[k] == pytest.approx(v, rel=1e-9)
        assert fit.stderr[k] == pytest.approx(se, rel=1e-6)
    # exact law, all passes kept: the generating parameters to optimiser tolerance.
    n_all = np.arange(1, 11, dtype=float)
    exact = fit_scratch_hardness(n_all, hardening_law(FIG_B9, n_all), skip_first=False)
    for k in ("H_star", "delta_H", "kappa"):
        assert exact.params[k] == pytest.approx(FIG_B9[k], rel=1e-7)
    assert exact.predict(3.0) == pytest.approx(6.39e9 + 4.906e9 * math.exp(-0.681), rel=1e-7)


def test_skip_first_drops_pass_one_only():
    n = np.arange(2, 11, dtype=float)  # a series without pass 1: nothing is dropped
    fit = fit_scratch_hardness(n, hardening_law(FIG_B9, n))
    assert fit.passes.size == 9
    assert fit.params["kappa"] == pytest.approx(0.227, rel=1e-7)


def test_fit_bad_input():
    with pytest.raises(ValueError, match="fewer"):
        fit_scratch_hardness([1, 2, 3], [3e9, 2e9, 1e9])  # 2 left after dropping pass 1
    with pytest.raises(ValueError, match="non-positive"):
        fit_scratch_hardness([1, 2, 3, 4, 5], [3e9, -2e9, 1e9, 1e9, 1e9])
    with pytest.raises(ValueError, match="non-finite"):
        fit_scratch_hardness([1, 2, 3, 4, 5], [3e9, np.inf, 1e9, 1e9, 1e9])


def test_hertz_equivalence_design_correction():
    # Hand values (DESIGN.md §5): 1/E* = (1 - 0.31^2) / (2 * 210 GPa) = 2.152e-12 1/Pa,
    # a = (1.5 * 100e-6 * 10 / E*)^(1/3) = 14.78 um (Tab. C-8 prints 10.48 um),
    # p_max = 1.5 * 10 / (pi a^2) = 2.186e10 Pa (Tab. C-8: 2.18e4 MPa),
    # 1/E*_2D = (1 - 0.31) / 210 GPa = 3.286e-12 1/Pa (thesis: 3.33e-6 1/MPa),
    # F_2D = p_max^2 pi R / E*_2D = 4.93e5 N/m (thesis 4.95e5), a_2D = 14.4 um (thesis 14.5).
    h = hertz_equivalent_load_2d()
    E3 = 2 * 210e9 / (1 - 0.31**2)
    a3 = (1.5 * 100e-6 * 10 / E3) ** (1 / 3)
    p = 1.5 * 10 / (math.pi * a3**2)
    E2 = 210e9 / (1 - 0.31)
    F2 = p**2 * math.pi * 100e-6 / E2
    assert h.E_star_3d == pytest.approx(E3, rel=1e-14)
    assert h.a_3d == pytest.approx(a3, rel=1e-14)
    assert h.a_3d == pytest.approx(14.78e-6, rel=1e-3)
    assert h.p_max == pytest.approx(2.18e10, rel=0.005)
    assert h.load_2d == pytest.approx(F2, rel=1e-13)
    assert h.load_2d == pytest.approx(4.95e5, rel=0.01)
    assert h.a_2d == pytest.approx(14.5e-6, rel=0.01)
    # the 2D Hertz peak pressure of that load is the 3D one (C.22 = C.23)
    p_2d = math.sqrt(h.E_star_2d * h.load_2d / (math.pi * 100e-6))
    assert p_2d == pytest.approx(h.p_max, rel=1e-13)
    # the textbook plane-strain modulus (1 - nu^2)/E gives a larger equivalent load
    ps = hertz_equivalent_load_2d(modulus_2d="plane_strain")
    assert ps.p_max == h.p_max and ps.load_2d > h.load_2d

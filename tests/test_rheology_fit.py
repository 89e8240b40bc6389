"""Flow-curve calibration: generic optax least squares, agreement with scipy, real data, and
round trips through the Tab. B-2 reconstruction (data generated from the law it is fitted with:
they check the fit, not the thesis)."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import curve_fit as scipy_curve_fit

from jaxwear._calibration.data import (
    FLOW_CURVE_NOISE,
    FLOW_CURVE_SEED,
    TAB_B2,
    data_dir,
    generate_flow_curves,
    load_flow_curve,
    load_real_flow_curves,
)
from jaxwear._calibration.flow_curve_fit import (
    _GUESS,
    FLOW_CURVE_MODELS,
    compare_flow_curve_models,
    fit_flow_curve,
)
from jaxwear._numerics.curve_fit import curve_fit
from jaxwear._numerics.least_squares import least_squares
from jaxwear._rheology import HerschelBulkley

SHARED_REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-flow-curves"


def _scipy_fit(model, g, t, residual, p0):
    fn, names, *_ = FLOW_CURVE_MODELS[model]

    def f(x, *p):
        return np.asarray(fn(dict(zip(names, p, strict=True)), jnp.asarray(x)))

    start = [p0[k] for k in names]
    kw = dict(p0=start, ftol=1e-15, xtol=1e-15, gtol=1e-15, maxfev=200000)
    if residual == "log":
        popt, pcov = scipy_curve_fit(lambda x, *p: np.log(f(x, *p)), g, np.log(t), **kw)
    else:
        popt, pcov = scipy_curve_fit(f, g, t, **kw)
    stderr = np.sqrt(np.diag(pcov))
    return dict(zip(names, popt, strict=True)), dict(zip(names, stderr, strict=True))


# --- the generic fitter -------------------------------------------------------------------


def _exp_model(p, x):
    return p["a"] * jnp.exp(-p["b"] * x) + p["c"]


def test_least_squares_exact_data_recovers_parameters():
    # noise-free data: the optimum is the generating point to optimiser tolerance.
    x = jnp.linspace(0.0, 5.0, 30)
    true = {"a": 3.0, "b": 0.7, "c": 0.5}
    y = _exp_model(true, x)
    res = curve_fit(_exp_model, x, y, {"a": 1.0, "b": 0.2, "c": 1.0})
    for k, v in true.items():
        assert float(res.params[k]) == pytest.approx(v, rel=1e-8)
    assert float(res.r2) == pytest.approx(1.0, abs=1e-14)
    assert bool(res.converged)


def _affine_residual(p, data):
    x, y = data
    return p["m"] * x + p["q"] - y


def test_linear_problem_matches_closed_form_and_stderr():
    # unconstrained linear least squares: parameters and s^2 (X^T X)^-1 in closed form.
    rng = np.random.default_rng(5)
    x = np.linspace(0, 1, 40)
    y = 2.0 * x - 0.3 + 0.05 * rng.standard_normal(40)
    res = least_squares(_affine_residual, {"m": 1.0, "q": 0.0}, (jnp.asarray(x), jnp.asarray(y)),
                        positive=False)
    X = np.stack([x, np.ones_like(x)], axis=1)
    beta, rss, *_ = np.linalg.lstsq(X, y, rcond=None)
    cov = rss[0] / (40 - 2) * np.linalg.inv(X.T @ X)
    assert float(res.params["m"]) == pytest.approx(beta[0], rel=1e-9)
    assert float(res.params["q"]) == pytest.approx(beta[1], rel=1e-8)
    np.testing.assert_allclose([res.stderr["m"], res.stderr["q"]], np.sqrt(np.diag(cov)),
                               rtol=1e-7)
    # AIC = N ln(RSS/N) + 2P
    assert float(res.aic) == pytest.approx(40 * np.log(rss[0] / 40) + 4, rel=1e-9)
    assert np.isnan(float(res.r2))


def _model_with_dead_parameter(p, x):
    return p["a"] * x + 0.0 * p["dead"]


def test_unidentifiable_parameter_gets_infinite_stderr_and_positive_subset():
    x = jnp.linspace(1.0, 2.0, 20)
    y = 3.0 * x + 0.01 * jnp.sin(7 * x)
    res = curve_fit(_model_with_dead_parameter, x, y, {"a": 1.0, "dead": 0.5}, positive=("a",))
    assert np.isinf(float(res.stderr["dead"]))  # zero Jacobian column: not identifiable
    assert np.isfinite(float(res.stderr["a"]))
    assert float(res.params["dead"]) == 0.5  # untouched: zero gradient
    # closed form of the one-parameter slope fit through the origin
    slope = float(jnp.sum(x * y) / jnp.sum(x * x))
    assert float(res.params["a"]) == pytest.approx(slope, rel=1e-9)
    with pytest.raises(ValueError, match="not parameters"):
        curve_fit(_model_with_dead_parameter, x, y, {"a": 1.0, "dead": 0.5}, positive=("b",))


def test_fit_does_not_recompile_for_new_data_values():
    from jaxwear._numerics import least_squares as _lsq

    before = _lsq._solve._cache_size()
    x = jnp.linspace(0.0, 5.0, 30)
    for a in (2.0, 3.0, 4.0):
        y = _exp_model({"a": a, "b": 0.7, "c": 0.5}, x)
        curve_fit(_exp_model, x, y, {"a": 1.0, "b": 0.2, "c": 1.0})
    assert _lsq._solve._cache_size() - before <= 1


def test_bad_fitter_input():
    x = jnp.linspace(0.0, 5.0, 2)
    with pytest.raises(ValueError, match="at least as many"):
        curve_fit(_exp_model, x, x + 1, {"a": 1.0, "b": 0.2, "c": 1.0})
    with pytest.raises(ValueError, match="residual"):
        curve_fit(_exp_model, x, x + 1, {"a": 1.0}, residual="cubic")
    with pytest.raises(ValueError, match="must be finite and > 0"):
        curve_fit(_exp_model, jnp.ones(5), jnp.ones(5), {"a": -1.0, "b": 0.2, "c": 1.0})


def test_non_convergence_is_reported_not_returned():
    x = jnp.linspace(0.0, 5.0, 30)
    y = _exp_model({"a": 3.0, "b": 0.7, "c": 0.5}, x)
    with pytest.raises(RuntimeError, match="did not converge"):
        curve_fit(_exp_model, x, y, {"a": 1.0, "b": 0.2, "c": 1.0}, max_steps=2)
    res = curve_fit(_exp_model, x, y, {"a": 1.0, "b": 0.2, "c": 1.0}, max_steps=2, throw=False)
    assert not bool(res.converged)


# --- reconstructed Tab. B-2 data ----------------------------------------------------------


def test_shipped_flow_curves_are_the_documented_generator():
    gen = generate_flow_curves(FLOW_CURVE_SEED)
    for sf, d in gen.items():
        shipped = load_flow_curve(sf)
        assert shipped["shear_rate"].size == 50  # 25 rates x 2 repeats
        np.testing.assert_array_equal(shipped["shear_rate"], d["shear_rate"])
        np.testing.assert_array_equal(shipped["shear_stress"], d["shear_stress"])
        assert shipped["shear_rate"].min() == pytest.approx(0.1)
        assert shipped["shear_rate"].max() == pytest.approx(2000.0)
    assert FLOW_CURVE_NOISE == 0.02
    assert (data_dir() / "README.md").read_text().count("reconstructed") >= 1


@pytest.mark.parametrize("sf", [32, 30, 27])
def test_round_trip_hb_fit_recovers_tab_b2(sf):
    """Round trip, not a validation: the curves are generated from Tab. B-2's HB law with 2 %
    noise (``generate_flow_curves``); the fit must give the generating parameters back."""
    d = load_flow_curve(sf)
    fit = fit_flow_curve(d["shear_rate"], d["shear_stress"], "hb")
    ref = TAB_B2[sf]["hb"]
    assert fit.r2 >= 0.99
    for k in ("tau_y", "C", "n"):
        # within the noise: 3 Jacobian standard errors (2 % multiplicative noise, 50 points).
        assert abs(fit.params[k] - ref[k]) <= 3 * fit.stderr[k], (k, fit.params[k], fit.stderr[k])


def test_round_trip_model_comparison_ranks_hb_first():
    """Round trip: on curves generated from an HB law, HB must rank first by AIC."""
    d = load_flow_curve(32)
    fits = compare_flow_curve_models(d["shear_rate"], d["shear_stress"])
    assert list(fits)[0] == "hb"
    assert fits["hb"].r2 > fits["power"].r2 and fits["hb"].r2 > fits["bingham"].r2
    # Tab. B-2 (SF 32 %): Bingham R² 0.8987 and power-law 0.9299, both far below HB's.
    assert fits["bingham"].r2 < 0.95 and fits["power"].r2 < 0.95


@pytest.mark.parametrize("model", ["hb", "power", "bingham"])
@pytest.mark.parametrize("residual", ["linear", "log"])
def test_agrees_with_scipy_on_reconstructed_data(model, residual):
    d = load_flow_curve(32)
    g, t = d["shear_rate"], d["shear_stress"]
    fit = fit_flow_curve(g, t, model, residual=residual)
    ref, ref_se = _scipy_fit(model, g, t, residual, _GUESS[model](g, t))
    for k in ref:
        # Measured over these six fits (Levenberg-Marquardt): parameters agree to 1.4e-8
        # relative at worst (hb, log), standard errors to 6.1e-8 (scipy's finite-difference
        # Jacobian at 1e-15 tolerances is itself good to ~1e-9). Tolerances >= 7x the worst.
        assert fit.params[k] == pytest.approx(ref[k], rel=1e-7)
        # same standard-error definition (s^2 (J^T J)^-1): equal up to the optimum's accuracy.
        assert fit.stderr[k] == pytest.approx(ref_se[k], rel=1e-6)


def test_hbp_fit_tends_to_hb_on_hb_data():
    d = load_flow_curve(32)
    hb = fit_flow_curve(d["shear_rate"], d["shear_stress"], "hb")
    hbp = fit_flow_curve(d["shear_rate"], d["shear_stress"], "hbp")
    # data from an ideal HB law: the regularised fit is at least as good and close to HB.
    assert hbp.rss <= hb.rss * (1 + 1e-9)
    assert hbp.params["tau_y"] == pytest.approx(hb.params["tau_y"], rel=0.05)
    assert hbp.params["n"] == pytest.approx(hb.params["n"], rel=0.05)


def test_recovers_known_parameters_from_exact_synthetic_curve():
    g = np.logspace(-1, np.log10(2000), 40)
    t = np.asarray(HerschelBulkley(20.0, 3.0, 0.6).stress(g))
    fit = fit_flow_curve(g, t, "hb", residual="log")
    for k, v in {"tau_y": 20.0, "C": 3.0, "n": 0.6}.items():
        assert fit.params[k] == pytest.approx(v, rel=1e-7)


@pytest.mark.parametrize(
    "g, t, word",
    [
        (np.array([1.0, 2.0, np.nan, 4.0]), np.ones(4), "non-finite"),
        (np.array([1.0, 2.0, 3.0, 4.0]), np.array([1.0, -2.0, 3.0, 4.0]), "non-positive"),
        (np.array([1.0, 2.0]), np.array([1.0, 2.0]), "fewer"),
        (np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0]), "equal length"),
    ],
)
def test_bad_flow_curve_data(g, t, word):
    with pytest.raises(ValueError, match=word):
        fit_flow_curve(g, t, "hb")


def test_unknown_model():
    with pytest.raises(ValueError, match="model"):
        fit_flow_curve(np.ones(5), np.ones(5), "casson")


# --- real, measured flow curves -----------------------------------------------------------


@pytest.mark.parametrize("phi", [0.8, 0.72, 0.65])
@pytest.mark.parametrize("residual", ["linear", "log"])
def test_real_emulsion_hb_fit_agrees_with_scipy(phi, residual):
    d = load_real_flow_curves()[phi]
    g, t = d["shear_rate"], d["shear_stress"]
    fit = fit_flow_curve(g, t, "hb", residual=residual)
    ref, ref_se = _scipy_fit("hb", g, t, residual, _GUESS["hb"](g, t))
    for k in ref:
        # Measured over these six fits (Levenberg-Marquardt): parameters agree to 2.7e-9
        # relative at worst, standard errors to 5.6e-8. Tolerances 1e-8 (the target for the
        # fast fit) and about 20x the worst standard-error agreement.
        assert fit.params[k] == pytest.approx(ref[k], rel=1e-8)
        assert fit.stderr[k] == pytest.approx(ref_se[k], rel=1e-6)
    # Herschel–Bulkley describes these yield-stress emulsions well (R² on the stress scale;
    # the log-residual fit weights the low stresses more and scores a little lower on it).
    assert fit.r2 > (0.999 if residual == "linear" else 0.99)


def test_packaged_real_data_is_the_shared_copy():
    if not SHARED_REAL.is_dir():
        pytest.skip(f"shared real-flow-curve folder not present at {SHARED_REAL}")
    src = SHARED_REAL / "Dinkgreve2015_fig2.csv"
    assert (data_dir() / "Dinkgreve2015_fig2.csv").read_bytes() == src.read_bytes()
    direct = load_real_flow_curves(src)
    assert sorted(direct) == [0.65, 0.66, 0.68, 0.7, 0.72, 0.76, 0.8]
    assert direct[0.8]["shear_rate"].size == 21 and direct[0.65]["shear_rate"].size == 20

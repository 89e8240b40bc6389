"""Calibration of the CZM-fatigue law with optax: known parameters are recovered."""

import numpy as np
import pytest

from jaxwear._meso.contact.base import drive_contact
from jaxwear._meso.contact.czm import CZMParams, czm_fatigue, czm_initial_state
from jaxwear._meso.contact.fit import fit_czm


def _cycles(amps, n_cycles, n=10):
    one = lambda a: np.concatenate([np.linspace(0, a, n + 1)[1:], np.linspace(a, 0, n + 1)[1:]])  # noqa: E731
    return np.concatenate([np.tile(one(a), n_cycles) for a in amps])


def test_recover_from_traction_separation_curve():
    true = CZMParams(p_lim=800e6, delta_res=2e-9, p_res=100e6, dD_f_n=0.0)
    g = np.linspace(0, 3e-9, 151)[1:]
    pn, _, _ = drive_contact(czm_fatigue, true, czm_initial_state(), g, 0 * g)
    init = CZMParams(p_lim=600e6, delta_res=2.6e-9, p_res=50e6, dD_f_n=0.0)  # 25-50 % off
    fit = fit_czm(init, g, 0 * g, traction_n=pn, free=("p_lim", "delta_res", "p_res"))
    # noise-free synthetic data from the same law: recovery to well below the data's rounding
    for name, v in (("p_lim", 800e6), ("delta_res", 2e-9), ("p_res", 100e6)):
        assert float(getattr(fit.params, name)) == pytest.approx(v, rel=1e-8), name
    assert bool(fit.result.converged) and float(fit.result.rss) < 1e-20
    assert float(fit.params.k0) == 1e18  # fixed parameters untouched


def test_recover_from_fatigue_damage_curve():
    # two amplitudes (200 and 600 MPa at D = 0) separate p_f from dD_f
    true = CZMParams(p_f=100e6, dD_f_n=2e-10)
    g = _cycles([0.2e-9, 0.6e-9], 5)
    _, _, st = drive_contact(czm_fatigue, true, czm_initial_state(), g, 0 * g)
    assert 0.05 < float(st.damage[-1]) < 0.5
    init = CZMParams(p_f=50e6, dD_f_n=1e-10)
    fit = fit_czm(init, g, 0 * g, damage=st.damage, free=("p_f", "dD_f_n"))
    assert float(fit.params.p_f) == pytest.approx(100e6, rel=1e-8)
    assert float(fit.params.dD_f_n) == pytest.approx(2e-10, rel=1e-8)


@pytest.mark.slow  # one more compilation (the smooth law under L-BFGS): ~20 s on 2 cores
def test_smooth_continuation_escapes_the_flat_region():
    # start with p_f = 700 MPa, above every pressure of the data (max 600 MPa): the exact law
    # predicts D = 0 whatever p_f and dD_f, so its gradient is zero and L-BFGS cannot move; a
    # continuation through the smooth law (temperatures 0.1, 0.03) reaches the exact stage close
    # enough to converge.
    true = CZMParams(p_f=100e6, dD_f_n=2e-10)
    g = _cycles([0.2e-9, 0.6e-9], 5)
    _, _, st = drive_contact(czm_fatigue, true, czm_initial_state(), g, 0 * g)
    init = CZMParams(p_f=700e6, dD_f_n=1e-10)
    stuck = fit_czm(init, g, 0 * g, damage=st.damage, free=("p_f", "dD_f_n"))
    # zero gradient: L-BFGS stops at once where it started, far from the data
    assert float(stuck.params.p_f) == pytest.approx(700e6, rel=1e-14)  # log-exp round trip
    assert float(stuck.result.rss) > 0.1
    fit = fit_czm(
        init, g, 0 * g, damage=st.damage, free=("p_f", "dD_f_n"),
        temperatures=(0.1, 0.03),
    )
    assert float(fit.params.p_f) == pytest.approx(100e6, rel=1e-6)
    assert float(fit.params.dD_f_n) == pytest.approx(2e-10, rel=1e-6)


def test_fit_input_errors():
    p = CZMParams()
    g = np.linspace(0, 1e-9, 5)
    with pytest.raises(ValueError, match="target"):
        fit_czm(p, g, g, free=("p_lim",))
    with pytest.raises(ValueError, match="not a CZMParams field"):
        fit_czm(p, g, g, traction_n=g, free=("friction",))
    with pytest.raises(ValueError, match="p_res"):
        fit_czm(p, g, g, traction_n=g, free=("p_res",))  # p_res = 0 cannot be scaled in log

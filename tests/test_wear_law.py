"""Wear laws: the thesis's multiscale k_w (B.37-B.41) in both attack-angle readings, Archard."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwear._macro.wear import ArchardWearLaw, MultiscaleWearLaw

H, R_D, R_A = 6.39e9, 10e-6, 0.073e-6  # B.7 scratch hardness, Tab. B-9 debris radius, r_d*


def k_theta_reference(p, law="consistent"):
    """k_w written in theta (B.38, B.41) in extended precision: an independent evaluation."""
    p = np.asarray(p, np.longdouble)
    a = np.sqrt(8 * np.longdouble(R_D) ** 2 * p / (np.pi * np.longdouble(H)))  # B.39-B.40
    s = (
        a / np.longdouble(R_A)
        if law == "consistent"
        else (a * 1e6) / (np.longdouble(R_A) * 1e6) ** 2
    )
    theta = np.where(s < 1, np.arcsin(np.minimum(s, 1)), np.pi / 2)
    return (2 * theta - np.sin(2 * theta)) / (np.pi * np.sin(theta) ** 2) / np.longdouble(H)


@pytest.mark.parametrize("reading", ["consistent", "printed"])
def test_specific_wear_rate_matches_the_theta_form(reading):
    law = MultiscaleWearLaw(H, R_A, R_D, attack_angle_law=reading)
    p_sat = float(law.saturation_pressure())
    # from deep in the series branch (s ~ 1e-4) to saturation and beyond
    # (not at p_sat itself: there the square-root cusp turns a 1e-16 rounding of s into 1e-8
    # of k_w, which is the law's own sensitivity, not an error)
    p = p_sat * np.concatenate([np.logspace(-8, -0.0001, 400), [1.0 + 1e-9, 1.5, 10.0]])
    got = np.asarray(law.specific_wear_rate(jnp.asarray(p)))
    ref = k_theta_reference(p, reading).astype(float)
    # extended-precision reference; the float64 closed form loses ~1e-12 near s = 1 to the
    # sqrt(1 - s^2), the series is truncated at s^6 ~ 1e-12 relative at its s = 1e-2 switch
    np.testing.assert_allclose(got, ref, rtol=1e-10)
    assert np.all(np.diff(got) >= 0)  # k_w grows with the pressure (Fig. B-31)


def test_saturation_pressures_of_the_two_readings():
    # consistent: a_d = r_d* at p = pi H r^2 / (8 R_d^2); printed: a_d[um] = r_d*[um]^2
    c = MultiscaleWearLaw(H, R_A, R_D, "consistent")
    pr = MultiscaleWearLaw(H, R_A, R_D, "printed")
    assert float(c.saturation_pressure()) == pytest.approx(
        math.pi * H * R_A**2 / (8 * R_D**2), rel=1e-14
    )
    assert float(c.saturation_pressure()) == pytest.approx(133.7e3, rel=1e-3)
    assert float(pr.saturation_pressure()) == pytest.approx(713.2, rel=1e-3)
    for law in (c, pr):
        ps = float(law.saturation_pressure())
        assert not bool(law.saturated(ps * (1 - 1e-9)))
        assert bool(law.saturated(ps * (1 + 1e-9)))
        assert float(law.attack_angle(2 * ps)) == pytest.approx(math.pi / 2, abs=0)
        assert float(law.specific_wear_rate(2 * ps)) == pytest.approx(1 / H, rel=1e-15)
    # printed / consistent sin(theta) = (1 um) / r_d*
    s_c = float(c.sine_attack_angle(1e3))
    s_p = float(pr.sine_attack_angle(1e3))
    assert s_p / s_c == pytest.approx(1e-6 / R_A, rel=1e-13)


def test_gradient_is_finite_at_the_cap_at_zero_and_matches_differences_elsewhere():
    law = MultiscaleWearLaw(H, R_A, R_D, "consistent")
    ps = float(law.saturation_pressure())

    def wear(p, H_, r):
        return MultiscaleWearLaw(H_, r, R_D, "consistent").rate(p, 0.4)

    g = jax.grad(wear, argnums=(0, 1, 2))
    # at the cap itself (s = 1 exactly): the saturated branch, k_w = 1/H*, rate = p v / H*
    at_cap = [float(x) for x in g(ps, H, R_A)]
    assert all(math.isfinite(x) for x in at_cap)
    assert at_cap[0] == pytest.approx(0.4 / H, rel=1e-12)  # d(p v/H)/dp
    assert at_cap[1] == pytest.approx(-ps * 0.4 / H**2, rel=1e-12)  # d/dH* of the constant k_w
    assert at_cap[2] == 0.0  # r_d* no longer matters
    # at p = 0: rate ~ p^1.5, derivative 0, finite in every parameter
    assert [float(x) for x in g(0.0, H, R_A)] == [0.0, 0.0, 0.0]
    # away from the cusp: central differences (relative step 1e-6: truncation ~1e-12,
    # rounding ~1e-10 relative; the cusp's curvature at s = 0.9 keeps the error below 1e-7)
    for frac in (1e-6, 1e-2, 0.3, 0.81):
        args = [frac * ps, H, R_A]
        grads = g(*args)
        for k in range(3):
            e = 1e-6 * args[k]
            up, dn = list(args), list(args)
            up[k] += e
            dn[k] -= e
            fd = (float(wear(*up)) - float(wear(*dn))) / (2 * e)
            assert float(grads[k]) == pytest.approx(fd, rel=1e-6)


def test_archard_and_bad_input():
    law = ArchardWearLaw(1 / H, R_d=R_D)
    p = jnp.array([0.0, 1e3, 2e4])
    np.testing.assert_allclose(np.asarray(law.rate(p, 0.5)), np.asarray(p) * 0.5 / H, rtol=1e-15)
    assert np.all(np.isnan(np.asarray(law.attack_angle(p))))
    with pytest.raises(ValueError, match="H_star"):
        MultiscaleWearLaw(H_star=-1.0)
    with pytest.raises(ValueError, match="r_d"):
        MultiscaleWearLaw(r_d=0.0)
    with pytest.raises(ValueError, match="attack_angle_law"):
        MultiscaleWearLaw(attack_angle_law="degrees")
    with pytest.raises(ValueError, match="k_w"):
        ArchardWearLaw(-1e-12)

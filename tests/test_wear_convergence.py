"""Grid convergence of the crater's reading and of the wear rates (slow suite).

- The border reading (``crater_height``'s default: the max of ``min(Q, pyramid)``) on a
  smooth matrix level whose crater bottom lies on the pyramid, against scipy's constrained
  maximum, on three uniform grids (no film solve).
"""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw

B = 187.5e-6
GAP = jw.thesis_gap()


def _cap(X, Y):
    return np.maximum((np.abs(X) + np.abs(Y)) * 80e-6 / B + 0.8e-6 - 80e-6, 0.0)


def _level(X, Y):
    # a smooth matrix level (continued under the pyramid) whose crater bottom lies on the
    # pyramid's upstream face, near (-1.02 b, 0.42 b)
    return (40e-6 * np.exp(-(((X + 0.8 * B) / (0.6 * B)) ** 2) - ((Y - 0.25 * B) / (0.5 * B)) ** 2)
            + 5e-6 * (X + 2 * B) / B)


@pytest.mark.slow  # three grids up to 320^2 (compiles of the reading per shape)
def test_crater_border_reading_converges_where_the_bottom_lies_on_the_pyramid():
    # reference: the max of min(level, cap) by scipy's SLSQP (level below the cap), 3.6033e-5
    # m; on uniform grids the border reading (max of min(Q, pyramid), Q the 3 x 3 quadratic of
    # the continued level) errs by 3.6e-3, 2.0e-3, 8.9e-5, 2.0e-5 (n = 40 ... 320; asserted:
    # below 2.5e-3 and falling 4x per halving from n = 80), the former quadratic of the
    # capped field by 9e-2, 7e-2, 1e-2, 1e-2 (the kink)
    import scipy.optimize as so

    def neg(z):  # z in units of b, depths in um (scaling for SLSQP)
        return -1e6 * _level(z[0] * B, z[1] * B)

    def below_cap(z):
        return 1e6 * (_cap(z[0] * B, z[1] * B) - _level(z[0] * B, z[1] * B))

    res = so.minimize(neg, [-1.0, 0.4], method="SLSQP", options=dict(ftol=1e-14, maxiter=500),
                      constraints=[{"type": "ineq", "fun": below_cap}])
    true = -res.fun * 1e-6
    # (SLSQP stops on "positive directional derivative" at the optimum's rounding: the
    # constraint is active and met)
    assert abs(below_cap(res.x)) < 1e-9 and true == pytest.approx(3.6033e-5, rel=1e-4)
    errs, old = [], []
    for n in (80, 160, 320):
        g = jw.Grid.uniform(-4 * B, 4 * B, -4 * B, 4 * B, n, n)
        X, Y = (np.asarray(a) for a in g.meshgrid())
        lev = _level(X, Y)
        hp = float(jw.crater_height(g, GAP, jnp.asarray(lev), 0.0, 2.67)) - 80e-6 + 0.8e-6
        hq = float(jw.crater_height(g, GAP, jnp.asarray(np.minimum(lev, _cap(X, Y))), 0.0,
                                    2.67, method="quadratic")) - 80e-6 + 0.8e-6
        errs.append(abs(hp / true - 1))
        old.append(abs(hq / true - 1))
    assert errs[0] < 2.5e-3 and errs[1] / errs[2] > 4.0
    assert all(e < o for e, o in zip(errs, old, strict=True))


# --------------------------------------------------------------- the slurry transient, 20^2

U2, T_M = 2.67, 367.0


def _nested_faces(focus, n, half=8 * B):
    """The nested grids of ``benchmarks/bench_wear_convergence.py`` (its ``nested_faces``):
    the cell-count density of h_min 4 um, growth 1.3, h_max b around `focus`, inverted at
    n + 1 equally spaced values."""
    focus = np.asarray(focus, float)
    pts = [np.linspace(-half, half, 20001)]
    for f in focus:
        off = np.geomspace(4e-6 / 50.0, 2 * half, 4000)
        pts += [f - off, f + off, np.array([f])]
    x = np.unique(np.clip(np.concatenate(pts), -half, half))
    d = np.min(np.abs(x[:, None] - focus[None, :]), axis=1)
    rho = 1.0 / np.minimum(B, 4e-6 + 0.3 * d)
    phi = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(x))])
    faces = np.interp(np.linspace(0.0, phi[-1], n + 1), phi, x)
    faces[0], faces[-1] = -half, half
    return faces


# benchmarks/results/wear_convergence.json, n = 20: (PWR at the crater, CWR), um/m
STUDY_20 = {
    ("tip", "consistent"): (0.002566279925534027, 0.0009480157863896518),
    ("tip", "printed"): (0.03895255461615207, 0.014499150023271233),
    ("crater", "consistent"): (0.0037135146516023764, 0.0008887181721796893),
    ("crater", "printed"): (0.04317214770110279, 0.020064622761603597),
}
FOCUS = {"tip": ((0.0,), (0.0,)), "crater": ((0.0, -B), (0.0, -0.25 * B, 0.25 * B))}


@pytest.mark.slow  # one compile of the slurry transient (both maps and readings share it)
def test_slurry_wear_rates_on_the_cheapest_nested_grids_reproduce_the_study():
    # The convergence study's coarsest level (20^2) of both grid maps, graded around the tip
    # and around the crater, at the report's fast settings, continued exposure: the study's
    # numbers are reproduced by the library's public path. The same steps on the same
    # machine give the same digits; across machines the film's iterations may end at other
    # iterates within rtol 1e-7, which moves a rate by ~1e-6 of itself: rel 1e-4.
    import diffrax as dfx

    from jaxwear._macro.wear.transient import _worn_rms

    slurry = jw.Papanastasiou(61.01, 5.26, 0.48, 2.0)
    ctrl = dfx.PIDController(rtol=jnp.asarray(1e-2), atol=jnp.asarray(1e-8), norm=_worn_rms)
    for fam, (fx, fy) in FOCUS.items():
        g = jw.Grid(_nested_faces(fx, 20), _nested_faces(fy, 20))
        pr = jw.ReynoldsProblem(g, GAP, slurry, 0.0, U2, n_quad=2)
        for reading in ("consistent", "printed"):
            sol = jw.solve_wear(pr, jw.MultiscaleWearLaw(attack_angle_law=reading), 761.0,
                                save_times=[0.0, T_M, 761.0], stepsize_controller=ctrl,
                                settings=jw.NewtonSettings(rtol=1e-7),
                                quadrature=jw.FilmQuadrature(n_points=4))
            pwr, cwr = jw.crater_pwr(sol, T_M) * 1e6, sol.cwr(T_M) * 1e6
            ref = STUDY_20[(fam, reading)]
            assert pwr == pytest.approx(ref[0], rel=1e-4), (fam, reading)
            assert cwr == pytest.approx(ref[1], rel=1e-4), (fam, reading)

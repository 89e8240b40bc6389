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

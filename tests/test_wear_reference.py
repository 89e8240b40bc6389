"""What the docs and the README say about the wear transient, pinned against independent
references: a hand calculation of the rate (B.16's Newtonian profile, B.37-B.43) cell by cell
and the equivalence of the two readings of B.38."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw
from jaxwear._macro import wear as W
from jaxwear._macro.wear.transient import _fields_jit

B = 187.5e-6  # b = L_D / 2, m
ETA = 0.0163  # Newtonian equivalent of the SF 32 % slurry (B.30), Pa s
H_STAR, R_A, R_D = 6.39e9, 0.073e-6, 10e-6  # B.7, B.3.1.2, Tab. B-9


def _coarse():
    half = 6 * B
    grid = jw.Grid.graded(-half, half, -half, half, h_min=8e-6, growth=1.4, h_max=half / 5,
                          multiple=8)
    return jw.ReynoldsProblem(grid, jw.thesis_gap(), jw.Newtonian(ETA), 0.0, 2.67)


def _cell_gradient_np(faces, centres, widths, p, axis):
    """The scheme's cell-centred derivative (face values interpolated linearly between the two
    neighbouring centres, 0 on the boundary faces), written out in numpy."""
    pm = np.moveaxis(p, axis, -1)
    t = (faces[1:-1] - centres[:-1]) / (centres[1:] - centres[:-1])
    inner = pm[..., :-1] + t * (pm[..., 1:] - pm[..., :-1])
    zero = np.zeros(pm.shape[:-1] + (1,))
    pf = np.concatenate([zero, inner, zero], axis=-1)
    return np.moveaxis((pf[..., 1:] - pf[..., :-1]) / widths, -1, axis)


def _k_hand(p, reading):
    """B.37-B.41 in theta: a_d from B.39-B.40, sin theta from B.38 (either reading)."""
    a = math.sqrt(8 * R_D**2 * p / (math.pi * H_STAR))
    s = a / R_A if reading == "consistent" else (a * 1e6) / (R_A * 1e6) ** 2
    th = math.asin(min(s, 1.0))
    return (2 * th - math.sin(2 * th)) / (math.pi * math.sin(th) ** 2) / H_STAR


@pytest.mark.parametrize("reading", ["consistent", "printed"])
def test_wear_rate_cell_by_cell_against_a_hand_calculation(reading):
    pr = _coarse()
    law = W.MultiscaleWearLaw(H_STAR, R_A, R_D, reading)
    worn = np.zeros(pr.grid.shape)
    f = _fields_jit(pr, law, jnp.asarray(worn), jw.NoCavitation(), jw.FilmQuadrature(),
                      jw.NewtonSettings())
    g = pr.grid
    p = np.asarray(f.film_pressure)
    gx = _cell_gradient_np(np.asarray(g.x_faces), np.asarray(g.x_centres), np.asarray(g.dx),
                           p, 1)
    gy = _cell_gradient_np(np.asarray(g.y_faces), np.asarray(g.y_centres), np.asarray(g.dy),
                           p, 0)
    h = np.asarray(pr.gap(*g.meshgrid()))
    rate = np.asarray(f.rate)
    cap = np.asarray(W.worn_cap(pr))
    # a few cells: the fastest-wearing one, the 10th, the 40th and the 120th fastest (of the
    # wearing cells, from the crater to the far field), and the pressure peak (on the diamond)
    order = np.argsort(-rate, axis=None)
    cells = [np.unravel_index(int(order[k]), rate.shape) for k in (0, 9, 39, 119)]
    cells.append(np.unravel_index(int(np.argmax(p)), p.shape))
    checked = 0
    for j, i in cells:
        pp = max(p[j, i], 0.0)  # p+ (NoCavitation)
        z = min(max(h[j, i] - R_D, 0.0), h[j, i])
        # B.16 for a Newtonian film: Couette + Poiseuille, u1 = 0 at z = 0, u2 at z = h
        u = 2.67 * z / h[j, i] + gx[j, i] * (z * z - z * h[j, i]) / (2 * ETA)
        v = gy[j, i] * (z * z - z * h[j, i]) / (2 * ETA)
        slip = math.hypot(2.67 - u, v)  # B.33-B.35
        expected = _k_hand(pp, reading) * pp * slip if cap[j, i] > 0 else 0.0  # B.43-B.44
        # the film is the same; the hand calculation re-derives profile, slip and law in
        # float64 (arcsin vs the series / sqrt form): agreement to rounding, 1e-9 relative
        assert rate[j, i] == pytest.approx(expected, rel=1e-9, abs=1e-30), (j, i)
        checked += expected > 0
    assert checked >= 4  # the cells are not trivial zeros


def test_printed_reading_is_the_consistent_one_at_r_squared_over_a_micrometre():
    # B.38 as printed: sin theta = a_d (1 um) / r_d*^2 = a_d / r', r' = r_d*^2 / (1 um); the
    # calibration's map uses it (one set of transients serves both readings)
    p = np.logspace(-2, 6, 50)
    for r in (0.02e-6, 0.073e-6, 0.3e-6):
        a = W.MultiscaleWearLaw(H_STAR, r, R_D, "printed").specific_wear_rate(p)
        b = W.MultiscaleWearLaw(H_STAR, r * r / 1e-6, R_D, "consistent").specific_wear_rate(p)
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-14)

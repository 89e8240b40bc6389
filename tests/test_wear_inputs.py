"""Bad input to the wear transient, its fields and its measures is refused before computing
(one ``ValueError`` naming the parameter, its value and the valid range); an implausible film (a
peak pressure above the matrix's hardness) is flagged."""

import numpy as np
import pytest

import jaxwear as jw
from jaxwear._macro import wear as W

B = 187.5e-6  # b = L_D / 2, m
ETA = 0.0163  # Newtonian equivalent of the SF 32 % slurry (B.30), Pa s
LAW = W.MultiscaleWearLaw(attack_angle_law="printed")


def _problem(h_c0=80e-6):
    half = 6 * B
    grid = jw.Grid.graded(-half, half, -half, half, h_min=8e-6, growth=1.4, h_max=half / 5,
                          multiple=8)
    return jw.ReynoldsProblem(grid, jw.thesis_gap(h_c0=h_c0), jw.Newtonian(ETA), 0.0, 2.67)


@pytest.mark.parametrize("kwargs, message", [
    (dict(save_times=[0.0, float("nan"), 10.0]), r"save_times = .* must be finite"),
    (dict(dt0=float("nan")), r"dt0 = nan s must be finite"),
    (dict(dt0=0.0), r"dt0 = 0 s is out of range: valid range is \(0"),
    (dict(dt0=-1.0), r"dt0 = -1 s is out of range"),
    (dict(dt0=20.0), r"dt0 = 20 s is out of range: valid range is \(0, t1 = 10\] s"),
])
def test_transient_refuses_bad_times_before_computing(kwargs, message):
    # before: a NaN save time gave a "successful" result with no end state, dt0 = NaN burnt
    # the whole step budget (> 8 min on the slurry), dt0 = 0 ran all 256 steps and failed
    with pytest.raises(ValueError, match=message):
        W.solve_wear(_problem(), LAW, 10.0, **kwargs)


def test_wear_fields_refuses_a_negative_or_misshapen_worn_depth():
    pr = _problem()
    ny, nx = pr.grid.shape
    bad = np.zeros((ny, nx))
    bad[3, 4] = -1e-6  # before: a negative depth made the diamond's cells wear (92x the matrix)
    with pytest.raises(ValueError, match=r"worn = .* m is out of range: valid range is \[0"):
        W.wear_fields(pr, LAW, bad)
    with pytest.raises(ValueError, match=r"worn = nan m must be finite|worn = .* must be finite"):
        W.wear_fields(pr, LAW, np.full((ny, nx), np.nan))
    with pytest.raises(ValueError, match=rf"worn has shape \(1, {nx}\).*\({ny}, {nx}\)"):
        W.wear_fields(pr, LAW, np.zeros((1, nx)))  # before: broadcast over the rows


def test_clearance_outside_the_domain_is_refused():
    pr = _problem()
    w = np.zeros((2, *pr.grid.shape))
    room = float(0.0 - pr.grid.x_faces[0])  # the tip sits at x = 0; upstream is -x
    # at the edge it is read (the last half cell is the boundary cell's value), beyond it not
    h = W.clearance_height(pr.grid, pr.gap, w, 0.0, 2.67, room)
    assert np.allclose(np.asarray(h), 80e-6 - 0.8e-6, rtol=1e-12)
    with pytest.raises(ValueError, match=r"distance = 1 m is out of range.*\(0, 0\.001125\] m"):
        W.clearance_height(pr.grid, pr.gap, w, 0.0, 2.67, 1.0)


def test_a_film_above_the_hardness_is_flagged():
    # The thesis gap scaled to h_c0 = 0.1 um keeps its shape (delta_D = 0.01 h_c0, tan beta =
    # h_c0 / b), so the classical (linear) Reynolds pressure scales exactly as h_c0^-2: the
    # 17 GPa peak is the lubrication answer (800^2 = 640000 x the 80 um peak), not a solver
    # failure, but it is above the matrix's H* = 6.39 GPa, where the surfaces would yield.
    ref = jw.solve_reynolds(_problem(80e-6))
    thin = jw.solve_reynolds(_problem(0.1e-6))
    assert bool(thin.converged)
    # both solves to the film rtol 1e-10; the ratio within 1e-8 (CG's stopping noise)
    assert float(thin.peak_pressure) / float(ref.peak_pressure) == pytest.approx(640000.0,
                                                                                  rel=1e-8)
    assert float(thin.peak_pressure) > 6.39e9
    assert bool(thin.exceeds(6.39e9)) and not bool(ref.exceeds(6.39e9))


@pytest.mark.slow  # eager wear fields (velocity profiles op by op): ~50 s on the loaded machine
def test_wear_fields_flag_and_warn_above_the_hardness():
    with pytest.warns(RuntimeWarning, match="exceeds the wear law's hardness"):
        f = W.wear_fields(_problem(0.1e-6), LAW)  # outside jit: flag and warning
    assert bool(f.hardness_exceeded)
    assert float(np.max(np.asarray(f.pressure))) > 6.39e9
    assert not bool(W.wear_fields(_problem(80e-6), LAW).hardness_exceeded)

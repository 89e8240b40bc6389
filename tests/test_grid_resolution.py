"""Does the grid resolve the gap at the diamond tip? The tip cell against delta_D / tan(beta_D),
checked by hand on grids whose cells are known, and the warning that names the numbers."""

import warnings

import numpy as np
import pytest

import jaxwear as jw
from jaxwear._macro.geometry import (
    TIP_MAX_RATIO,
    InclinedSlider,
    PyramidDiamond,
    tip_resolution,
    warn_if_unresolved,
)

_B = 187.5e-6


def test_tip_length_scale_of_the_thesis_case():
    # B.25b: tan(beta_D) = h_c0 / (L_D / 2) = 80 / 187.5, delta_D = 0.01 h_c0 = 0.8 um, so
    # delta_D / tan(beta_D) = 0.01 L_D / 2 = 1.875 um (docs/reynolds_classical.md)
    grid = jw.Grid.uniform(-_B, _B, -_B, _B, 75, 75)
    r = tip_resolution(grid, jw.thesis_gap())
    assert r.length == pytest.approx([1.875e-6], rel=1e-12)


@pytest.mark.parametrize("n", [75, 200, 201])
def test_uniform_grid_cell_is_the_spacing_whether_the_tip_is_in_a_cell_or_on_a_face(n):
    # n odd: the tip is a cell centre; n even: it lies on a face (two cells on each axis, of
    # the same size). Either way the cell is 2 b / n.
    grid = jw.Grid.uniform(-_B, _B, -_B, _B, n, n)
    r = tip_resolution(grid, jw.thesis_gap())
    assert r.cell == pytest.approx([2 * _B / n], rel=1e-12)
    assert r.ratio == pytest.approx([2 * _B / n / 1.875e-6], rel=1e-12)
    # 375 um / 75 = 5 um = 2.67 l: not resolved; 1.875 um (n = 200) = 1.0 l: resolved
    assert r.resolved == (2 * _B / n <= TIP_MAX_RATIO * 1.875e-6)


def test_tip_on_a_face_between_unequal_cells_takes_the_larger_and_each_axis():
    # x faces at -3, -1, 0, 0.5, 2 um: the tip at x = 0 touches the 1 um and the 0.5 um cells;
    # y faces: the tip inside a 0.8 um cell. The larger side of the touching cells is 1 um.
    um = 1e-6
    grid = jw.Grid(np.array([-3, -1, 0, 0.5, 2]) * um, np.array([-2, -0.4, 0.4, 2]) * um)
    r = tip_resolution(grid, jw.thesis_gap())
    assert r.cell == pytest.approx([1.0 * um], rel=1e-12)
    # a tip off the origin, inside the x cell [0.5, 2] um and the y cell [0.4, 2] um
    d = PyramidDiamond(375e-6, 0.8e-6, h_c0=80e-6, x0=1.0 * um, y0=1.0 * um)
    r2 = tip_resolution(grid, jw.Gap(80e-6, d))
    assert r2.cell == pytest.approx([1.6 * um], rel=1e-12)


def test_several_diamonds_one_outside_the_grid_and_a_gap_without_tips():
    um = 1e-6
    grid = jw.Grid.uniform(-100 * um, 100 * um, -100 * um, 100 * um, 50, 50)  # 4 um cells
    inside = PyramidDiamond(375e-6, 8e-6, tan_beta=0.8)  # l = 10 um: resolved (0.4 l)
    sharp = PyramidDiamond(375e-6, 0.8e-6, tan_beta=0.8, x0=50 * um)  # l = 1 um: 4 l
    outside = PyramidDiamond(375e-6, 0.8e-6, tan_beta=0.8, x0=300 * um)
    r = tip_resolution(grid, jw.Gap(80e-6, (inside, sharp, outside)))
    assert r.length == pytest.approx([10e-6, 1e-6, 1e-6], rel=1e-12)
    assert r.ratio[:2] == pytest.approx([0.4, 4.0], rel=1e-12) and np.isnan(r.ratio[2])
    assert not r.resolved and "diamond 1's tip" in r.message()
    # the sharp tip alone removed: the one outside the grid is not judged
    assert tip_resolution(grid, jw.Gap(80e-6, (inside, outside))).resolved
    slider = InclinedSlider(20e-6, 10e-6, -100 * um, 100 * um)
    assert tip_resolution(grid, slider).cell.size == 0 and tip_resolution(grid, slider).resolved


def test_coarse_grid_warns_with_its_numbers_and_a_resolving_one_does_not():
    gap = jw.thesis_gap()
    coarse = jw.Grid.uniform(-_B, _B, -_B, _B, 75, 75)  # 5 um cells, 2.67 l
    with pytest.warns(RuntimeWarning, match=r"does not resolve the gap.*5 um, 2\.67x the tip "
                                            r"length scale .* = 1\.88 um"):
        r = warn_if_unresolved(coarse, gap)
    assert not r.resolved
    fine = jw.Grid.graded(-8 * _B, 8 * _B, -8 * _B, 8 * _B, h_min=1e-6, growth=1.15,
                          h_max=_B)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert warn_if_unresolved(fine, gap).resolved
    # the criterion's bound is a parameter; a bound <= 0 is refused, naming it
    assert tip_resolution(coarse, gap, max_ratio=3.0).resolved
    with pytest.raises(ValueError, match="max_ratio"):
        tip_resolution(coarse, gap, max_ratio=0.0)

"""The README's headline film numbers, pinned on the cheapest grid that reproduces them.

Thesis case (Tab. B-4 geometry, u1 = 0, u2 = 2.67 m/s, 3 mm x 3 mm domain) on the graded grid
k = 1 of the classical mesh study (80 x 80 cells, h_min = 1 um at the tip, growth 1.15):
`thesis_grid(1)` of `benchmarks/bench_reynolds_cavitation.py`, whose results table
(`benchmarks/results/reynolds_cavitation.md`, section 2) is the stored reference. The coarser
k = 0 grid (40 x 40) does not reproduce the claims: its Newtonian peak is 2.8 % low, its slurry
peak 1.7 % low and its JFO peak rises +24 % (Newtonian) and +27 % (slurry). The report's
48 x 48 grid gives the slurry's 11.35 kPa (11352 Pa) but a JFO rise of only +23.6 %.

All solves use one `NewtonSettings`, shared with `test_default_gradients.py`, and the tests of
both files run on one pytest-xdist worker (`xdist_group`), so each compiled solve is built once.
"""

import pytest

import jaxwear as jw

from _thesis_film import SETTINGS, SF32, thesis_grid

pytestmark = pytest.mark.xdist_group("thesis_film")

GRID = thesis_grid(1)
_CACHE = {}


def solve(fluid, cavitation):
    """(peak pressure Pa, p+ load N) of the thesis case on GRID, each solve done once."""
    key = (fluid, cavitation)
    if key not in _CACHE:
        rheology = jw.Newtonian(0.02) if fluid == "newtonian" else jw.Papanastasiou(*SF32)
        cav = jw.JFOCavitation() if cavitation == "jfo" else jw.NoCavitation()
        sol = jw.solve_reynolds(jw.ReynoldsProblem(GRID, jw.thesis_gap(), rheology, 0.0, 2.67),
                                cavitation=cav, settings=SETTINGS)
        assert bool(sol.converged)
        _CACHE[key] = (float(sol.peak_pressure), float(sol.load))
    return _CACHE[key]


def test_grid_is_the_benchmarked_one():
    assert GRID.shape == (80, 80)


def test_newtonian_peak_is_the_converged_59_4_kpa():
    peak, load = solve("newtonian", "flooded")
    # README "What has been checked", classical Reynolds: "the converged Newtonian peak is
    # 59.4 kPa" (docs/reynolds_classical.md section 7: Richardson value of the 160^2, 320^2
    # and 640^2 graded grids, 59 655, 59 463, 59 432 Pa). This grid gives it within 1 %
    # (0.19 %: the remaining discretisation error, the cell holding the peak moves).
    assert peak == pytest.approx(59.4e3, rel=0.01)
    # Same grid and solver as benchmarks/results/reynolds_cavitation.md section 2 (row k = 1,
    # Newtonian, NoCavitation: 59286.5 Pa, 8.1502e-04 N), solved there to 1e-10 relative
    # residual: the printed digits (6) are the tolerance.
    assert peak == pytest.approx(59286.5, rel=2e-6)
    assert load == pytest.approx(8.1502e-4, rel=1e-4)


def test_slurry_peak_is_the_converged_11_35_kpa():
    peak, load = solve("sf32", "flooded")
    # README, generalised Reynolds: "the SF 32 % slurry's peak is mesh-converged at 11.35 kPa"
    # (docs/reynolds_generalised.md: 11.35, 11.36, 11.35 kPa on the report's nested 48^2, 80^2,
    # 160^2 grids). Within 0.5 % here (0.12 %).
    assert peak == pytest.approx(11.35e3, rel=0.005)
    # benchmarks/results/reynolds_cavitation.md section 2, row k = 1, SF 32 %, NoCavitation.
    assert peak == pytest.approx(11363.6, rel=2e-5)
    assert load == pytest.approx(5.6138e-4, rel=1e-4)


def test_jfo_raises_the_newtonian_peak_22_percent_and_the_load_2_85_times():
    peak, load = solve("newtonian", "jfo")
    peak0, load0 = solve("newtonian", "flooded")
    # benchmarks/results/reynolds_cavitation.md section 2, row k = 1, Newtonian, JFOCavitation.
    assert peak == pytest.approx(72679.7, rel=2e-6)
    assert load == pytest.approx(2.3228e-3, rel=1e-4)
    # README, cavitation: "JFO raises the peak by 22 % (Newtonian, 72.9 vs 59.7 kPa on 160^2)
    # ... and the p+ load 2.85 times" (docs/cavitation.md, the thesis case). The ratios on
    # 40^2, 80^2, 160^2: peak 1.244, 1.226, 1.222; load 2.843, 2.850, 2.852. Here: the peak
    # within one percentage point of +22 %, the load ratio within 0.5 % of 2.85.
    assert abs(peak / peak0 - 1.22) < 0.01
    assert load / load0 == pytest.approx(2.85, rel=0.005)


def test_jfo_raises_the_slurry_peak_26_percent_and_the_load_3_0_times():
    peak, load = solve("sf32", "jfo")
    peak0, load0 = solve("sf32", "flooded")
    # benchmarks/results/reynolds_cavitation.md section 2, row k = 1, SF 32 %, JFOCavitation.
    assert peak == pytest.approx(14333.1, rel=2e-5)
    assert load == pytest.approx(1.7040e-3, rel=1e-4)
    # README: "... and 26 % (SF 32 %, 14.3 vs 11.4 kPa on 80^2) and the p+ load ... 3.0
    # times". Ratios on 40^2 and 80^2: peak 1.270, 1.261; load 3.025, 3.035. Here: the peak
    # within one percentage point of +26 %, the load ratio within 2 % of 3.0 (printed to two
    # digits).
    assert abs(peak / peak0 - 1.26) < 0.01
    assert load / load0 == pytest.approx(3.0, rel=0.02)

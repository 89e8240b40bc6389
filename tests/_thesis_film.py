"""The thesis case's film grids and solver settings shared by the headline and gradient tests."""

import jaxwear as jw

B = 187.5e-6  # b = L_D / 2 of Tab. B-4, m
HALF = 8 * B  # half-width of the 3 mm x 3 mm domain, m
# One setting for every solve of these tests, so that they share compiled solves.
SETTINGS = jw.NewtonSettings(rtol=1e-12)
SF32 = (61.01, 5.26, 0.48, 2.0)  # Tab. B-2 / B-6: tau_y Pa, C Pa s^n, n -, m s


def thesis_grid(k):
    """Level k of the graded sequence of docs/reynolds_classical.md section 7 and of
    `benchmarks/bench_reynolds_cavitation.py` (k = 0, 1, 2: 40^2, 80^2, 160^2 cells)."""
    return jw.Grid.graded(-HALF, HALF, -HALF, HALF, h_min=2e-6 / 2**k, growth=1 + 0.3 / 2**k,
                          h_max=HALF / 8 / 2**k, multiple=8)

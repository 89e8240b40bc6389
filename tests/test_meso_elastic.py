"""Compression test of the bonded matrix: effective modulus and Poisson ratio (plane strain)."""

import numpy as np
import pytest

import jaxwear as jw
from jaxwear._meso.engine.elastic import compression_test
from jaxwear._meso.engine.geometry import square_grid_microstructure


def test_square_grid_has_closed_form_modulus():
    # a column of blocks of side a on node pairs: the interface k0 in series with the grains'
    # spring k_e, k_s = k0 k_e / (k0 + k_e) per unit interface (tangential = normal): each
    # interface shortens by p / k_s per block height a, so M = E = k_s a and nu = 0 (no lateral
    # coupling); the solve is exact up to rounding of the linear system.
    a, k0, k_e = 2e-6, 1e18, 8.66e14
    r = compression_test(square_grid_microstructure(6, 4, a), k0, k_e=k_e)
    k_s = k0 * k_e / (k0 + k_e)
    np.testing.assert_allclose(r.series_stiffness, k_s, rtol=1e-12)
    np.testing.assert_allclose(r.youngs_modulus, k_s * a, rtol=1e-10)
    assert abs(r.poisson_ratio) < 1e-8


@pytest.mark.slow  # 30 s: microstructure generation and the stiffness of 180 dof
def test_voronoi_matrix_stress_recovery_and_constants():
    # a random Voronoi strip: the average stress recovered from the bond forces (the formula that
    # gives sigma_xx and so nu) returns sigma_yy = -p to rounding; with tangential = normal bond
    # stiffness the Poisson ratio is ~0 (the 2D lattice result nu = (1 - kt/kn) / (4 + kt/kn) is
    # 0 at kt = kn), and E / (k0 d_m) is the constant the scene checks use (1.06 over three strips,
    # spread 1.01-1.11: 10 %).
    micro = jw.generate_microstructure(
        1, length=40e-6, thickness=8e-6, ks_tolerance=0.1, node_spacing=0.25e-6
    )
    r = compression_test(micro, 1e18)
    np.testing.assert_allclose(r.stress_yy, -r.pressure, rtol=1e-8)
    assert abs(r.poisson_ratio) < 0.05
    np.testing.assert_allclose(r.coefficient, 1.06, rtol=0.1)

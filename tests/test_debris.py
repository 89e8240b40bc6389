"""Debris grains: Fourier-descriptor contours (Annex II), mass properties, sizes and packing."""

import math

import numpy as np
import pytest
from matplotlib.path import Path

from jaxwear import (
    BimodalSizes,
    FourierSpectrum,
    GaussianSizes,
    debris_contours,
    fourier_descriptors,
    generate_debris_layer,
    polygon_properties,
)


def _direct_descriptors(r):
    """Annex II, Eq. II.2-II.4, summed term by term (no FFT)."""
    N = r.size
    theta = 2 * np.pi * np.arange(N) / N
    r0 = r.mean()
    out = []
    for n in range(N // 2 + 1):
        A = np.sum(r * np.cos(n * theta)) / N
        B = np.sum(r * np.sin(n * theta)) / N
        out.append(math.hypot(A, B) / r0)
    return np.array(out)


def test_spectrum_shape_eq_c5_c6():
    sp = FourierSpectrum(d2=0.1, d3=0.07, d8=0.01, lambda1=-2.0, lambda2=-2.0, cutoff=32)
    D = sp.amplitudes()
    assert D.shape == (65,)
    assert D[0] == 1.0 and D[1] == 0.0 and D[2] == 0.1
    # Eq. C.6: 2^(lambda2 log2(n/3) + log2 D3) = D3 (n/3)^lambda2
    for n in range(3, 8):
        assert D[n] == pytest.approx(2 ** (-2 * math.log2(n / 3) + math.log2(0.07)), rel=1e-14)
    for n in range(8, 33):
        assert D[n] == pytest.approx(2 ** (-2 * math.log2(n / 8) + math.log2(0.01)), rel=1e-14)
    assert np.all(D[33:] == 0.0)


@pytest.mark.parametrize(
    "spectrum", [FourierSpectrum(), FourierSpectrum(d2=0.14, d3=0.05, d8=0.016, cutoff=63)]
)
def test_descriptors_measured_back(spectrum):
    d = np.array([4e-6, 10e-6, 25e-6])
    radii, verts = debris_contours(11, d, spectrum)
    assert radii.shape == (3, 128) and verts.shape == (3, 128, 2)
    target = spectrum.amplitudes()
    measured = fourier_descriptors(radii)
    # the contour is sampled exactly at the DFT nodes: only float64 rounding (~1e-16 relative)
    np.testing.assert_allclose(measured, np.broadcast_to(target, measured.shape), atol=1e-14)
    for g in range(3):
        np.testing.assert_allclose(_direct_descriptors(radii[g]), target, atol=1e-13)
    # the polygon really is the contour: radii recovered from the vertices
    np.testing.assert_allclose(np.hypot(verts[..., 0], verts[..., 1]), radii, rtol=1e-14)


def test_phases_random_and_reproducible():
    r1, _ = debris_contours(5, [10e-6, 10e-6])
    r2, _ = debris_contours(5, [10e-6, 10e-6])
    np.testing.assert_array_equal(r1, r2)
    assert not np.allclose(r1[0], r1[1])  # same spectrum, different phases


def test_circle_and_size_scaling():
    sp = FourierSpectrum(d2=0.0, d3=0.0, d8=0.0)
    radii, verts = debris_contours(0, [10e-6], sp)
    np.testing.assert_allclose(radii, radii[0, 0], rtol=1e-14)
    # a regular 128-gon of area pi d^2 / 4: circumradius R with (N/2) R^2 sin(2 pi/N) = pi d^2/4
    N = 128
    R = math.sqrt(0.25 * math.pi * 1e-10 / (0.5 * N * math.sin(2 * math.pi / N)))
    assert radii[0, 0] == pytest.approx(R, rel=1e-13)
    area, _, _ = polygon_properties(debris_contours(3, [3e-6, 12e-6])[1])
    np.testing.assert_allclose(area, 0.25 * np.pi * np.array([3e-6, 12e-6]) ** 2, rtol=1e-13)


def test_polygon_properties_closed_forms():
    a, b = 3e-6, 2e-6
    rect = np.array([[0, 0], [a, 0], [a, b], [0, b]]) + [5e-6, -1e-6]
    area, c, J = polygon_properties(rect)
    assert area == pytest.approx(a * b, rel=1e-14)
    np.testing.assert_allclose(c, [5e-6 + a / 2, -1e-6 + b / 2], rtol=1e-14)
    assert J == pytest.approx(a * b * (a * a + b * b) / 12, rel=1e-12)  # rectangle polar moment
    # regular N-gon of circumradius R (N triangles of apex angle a = 2 pi / N):
    # J = (N R^4 / 12) sin(a) (2 + cos(a)), which tends to the disk's pi R^4 / 2
    N, R = 2048, 1e-6
    th = 2 * np.pi * np.arange(N) / N
    _, c, J = polygon_properties(R * np.c_[np.cos(th), np.sin(th)])
    a = 2 * np.pi / N
    assert J == pytest.approx(N * R**4 / 12 * np.sin(a) * (2 + np.cos(a)), rel=1e-12)
    assert J == pytest.approx(np.pi * R**4 / 2, rel=1e-5)  # polygon -> circle: O(N^-2) = 1e-6
    np.testing.assert_allclose(c, 0.0, atol=1e-20)


def test_size_laws():
    rng = np.random.default_rng(0)
    g = GaussianSizes(10e-6, 2e-6).sample(rng, 40000)
    # 5 sigma / sqrt(n) sampling tolerance; truncation at 0.1 mean is 4.5 sigma away (negligible)
    assert g.mean() == pytest.approx(10e-6, abs=5 * 2e-6 / 200)
    assert g.std() == pytest.approx(2e-6, rel=0.03)
    assert g.min() >= 1e-6
    bi = BimodalSizes(fine_fraction=0.3).sample(rng, 40000)
    fine = bi < 8e-6
    assert fine.mean() == pytest.approx(0.3, abs=5 * math.sqrt(0.21 / 40000) + 1e-3)


def test_unphysical_spectrum_refused():
    with pytest.raises(ValueError, match="star-shaped"):
        debris_contours(0, [1e-5], FourierSpectrum(d2=0.6))
    with pytest.raises(ValueError, match="cutoff"):
        FourierSpectrum(cutoff=64)
    with pytest.raises(ValueError, match="d8"):
        FourierSpectrum(d8=-0.1)


@pytest.fixture(scope="module")
def layer():
    return generate_debris_layer(2, n_grains=60, length=100e-6, thickness=30e-6, bottom=-5e-6)


def test_packing_reaches_target_without_overlap(layer):
    rep = layer.report
    assert rep.n_placed == 60
    L, h, y0 = 100e-6, 30e-6, -5e-6
    area = np.asarray(layer.area)
    assert rep.solid_fraction == pytest.approx(area.sum() / (L * h), rel=1e-12)
    assert rep.solid_fraction == pytest.approx(0.5, rel=1e-12)  # all grains placed, sizes rescaled
    v = np.asarray(layer.vertices)
    assert v[..., 1].min() >= y0 - 1e-18 and v[..., 1].max() <= y0 + h + 1e-18
    # independent overlap check (matplotlib point-in-polygon): no vertex of a grain lies inside
    # another grain or its periodic images
    paths = [Path(p) for p in v]
    for i in range(len(v)):
        for j in range(len(v)):
            if i == j:
                continue
            for s in (-L, 0.0, L):
                assert not np.any(paths[j].contains_points(v[i] - [s, 0.0]))


def test_layer_mass_properties(layer):
    v = np.asarray(layer.vertices)
    area, c, J = polygon_properties(v)
    np.testing.assert_allclose(np.asarray(layer.position), c, rtol=1e-12, atol=1e-18)
    assert np.all((c[:, 0] >= 0.0) & (c[:, 0] < 100e-6))
    np.testing.assert_allclose(np.asarray(layer.polar_moment), J, rtol=1e-10)
    np.testing.assert_allclose(np.asarray(layer.vertices_body) + c[:, None, :], v, atol=1e-18)
    _, cb, _ = polygon_properties(np.asarray(layer.vertices_body))
    np.testing.assert_allclose(cb, 0.0, atol=1e-19)
    d = np.asarray(layer.diameter)
    assert layer.report.mean_diameter == pytest.approx(d.mean(), rel=1e-12)
    d10, d60 = np.percentile(d, [10, 60])
    assert layer.report.uniformity == pytest.approx(d60 / d10, rel=1e-12)


def test_packing_without_rescale_reports_shortfall():
    # 40 grains of 12 um cannot fit in a 60 x 15 um layer: some are dropped, SF reported < target
    with pytest.warns(RuntimeWarning, match="placed"):
        lay = generate_debris_layer(
            1,
            n_grains=40,
            length=60e-6,
            thickness=15e-6,
            target_solid_fraction=0.8,
            sizes=GaussianSizes(12e-6, 1e-6),
            rescale_to_target=False,
            max_attempts=200,
        )
    rep = lay.report
    assert rep.n_placed < 40 and rep.size_scale == 1.0
    assert rep.solid_fraction == pytest.approx(float(np.sum(lay.area)) / (60e-6 * 15e-6), rel=1e-12)
    assert rep.solid_fraction < 0.8

"""Debris grains: contours from Fourier descriptors and their packing into a layer
(thesis C.1.1.3, Eq. C.5-C.6, Tab. C-2, Annex II).

A grain contour is star-shaped about its centre O: N nodes at equal angles
``theta_i = 2 pi i / N`` (i = 0..N-1) and radii ``r_i``. Annex II defines the descriptors as
``D_n = sqrt(A_n^2 + B_n^2) / r_0`` with ``A_n = (1/N) sum r_i cos(n theta_i)``,
``B_n = (1/N) sum r_i sin(n theta_i)`` and ``r_0 = (1/N) sum r_i`` (Eq. II.2-II.4, where the
printed ``cos(i theta_i)`` means ``cos(n theta_i)``). Hence, for 1 <= n < N/2,

    r(theta) = r_0 [1 + 2 sum_n D_n cos(n theta - phi_n)]

(the factor 2 gathers the +n and -n terms of the DFT of a real signal), and the descriptors
measured back from the nodes with an FFT are exactly the ones put in. Host-side set-up
(numpy), reproducible from a seed; the results are plain arrays.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._validation import check_finite, check_nonnegative, check_positive, check_range

__all__ = [
    "BimodalSizes",
    "DebrisLayer",
    "FourierSpectrum",
    "GaussianSizes",
    "PackingReport",
    "debris_contours",
    "fourier_descriptors",
    "generate_debris_layer",
    "polygon_properties",
]


class FourierSpectrum(eqx.Module):
    """Target amplitude spectrum of the grain contours (Eq. C.5, C.6; Tab. C-2).

    ``D_0 = 1`` (normalisation), ``D_1 = 0`` (a shift of the centre, not a shape), `d2`
    (elongation), ``D_n = d3 (n/3)^lambda2`` for 3 <= n <= 7 (irregularity), ``D_n =
    d8 (n/8)^lambda1`` for 8 <= n <= `cutoff` (roughness) and 0 above the cut-off N_m.

    **Arguments**
    - `d2`, `d3`, `d8`: descriptors D_2, D_3, D_8 (-). Defaults: Tab. C-2 (0.1, 0.07, 0.01).
    - `lambda1`: log2-log2 decay of the roughness modes n >= 8 (-), default -2.
    - `lambda2`: decay of the irregularity modes 3..7 (-), default -2.
    - `cutoff`: N_m, the highest mode kept; at most ``n_nodes // 2 - 1``. Default 32 (Tab. C-2).
    - `n_nodes`: nodes per contour N (static), default 128.
    """

    d2: float = 0.1
    d3: float = 0.07
    d8: float = 0.01
    lambda1: float = -2.0
    lambda2: float = -2.0
    cutoff: int = eqx.field(static=True, default=32)
    n_nodes: int = eqx.field(static=True, default=128)

    def __check_init__(self):
        check_nonnegative("d2", self.d2, "-")
        check_nonnegative("d3", self.d3, "-")
        check_nonnegative("d8", self.d8, "-")
        check_range("lambda1", self.lambda1, -20.0, 20.0, unit="-")
        check_range("lambda2", self.lambda2, -20.0, 20.0, unit="-")
        check_range("n_nodes", self.n_nodes, 16, 1 << 16, unit="nodes")
        check_range("cutoff", self.cutoff, 2, self.n_nodes // 2 - 1, unit="mode")

    def amplitudes(self) -> np.ndarray:
        """D_n for n = 0 .. n_nodes // 2, shape (n_nodes // 2 + 1,), dimensionless."""
        n = np.arange(self.n_nodes // 2 + 1, dtype=float)
        d = np.zeros_like(n)
        d[0] = 1.0
        d[2] = self.d2
        mid = (n >= 3) & (n <= 7)
        d[mid] = self.d3 * (n[mid] / 3.0) ** self.lambda2
        hi = n >= 8
        d[hi] = self.d8 * (n[hi] / 8.0) ** self.lambda1
        d[n > self.cutoff] = 0.0
        return d


class GaussianSizes(eqx.Module):
    """Gaussian law of the equivalent diameter, truncated to ``d >= min_fraction * mean``.

    **Arguments**
    - `mean` (m), `std` (m): mean and standard deviation before truncation.
    - `min_fraction`: smallest diameter as a fraction of `mean` (-); draws below are redrawn.
    """

    mean: float = 10e-6
    std: float = 2.7e-6
    min_fraction: float = 0.1

    def __check_init__(self):
        check_positive("mean", self.mean, "m")
        check_nonnegative("std", self.std, "m")
        check_range(
            "min_fraction", self.min_fraction, 0.0, 1.0, unit="-", lo_open=True, hi_open=True
        )

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """`n` diameters (m)."""
        out = rng.normal(self.mean, self.std, n)
        bad = out < self.min_fraction * self.mean
        while np.any(bad):
            out[bad] = rng.normal(self.mean, self.std, int(bad.sum()))
            bad = out < self.min_fraction * self.mean
        return out


class BimodalSizes(eqx.Module):
    """Mixture of two truncated Gaussian laws of the equivalent diameter (Fig. B-2(b): modes
    near 2 um and 20 um).

    **Arguments**
    - `fine`, `coarse`: the two :class:`GaussianSizes`.
    - `fine_fraction`: probability (number fraction) of a draw from `fine` (-).
    """

    fine: GaussianSizes = GaussianSizes(2e-6, 0.6e-6)
    coarse: GaussianSizes = GaussianSizes(20e-6, 5e-6)
    fine_fraction: float = 0.5

    def __check_init__(self):
        check_range("fine_fraction", self.fine_fraction, 0.0, 1.0, unit="-")

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """`n` diameters (m)."""
        pick = rng.random(n) < self.fine_fraction
        return np.where(pick, self.fine.sample(rng, n), self.coarse.sample(rng, n))


# ---------------------------------------------------------------------------------------------
# contours
# ---------------------------------------------------------------------------------------------


def fourier_descriptors(radii) -> np.ndarray:
    """Fourier descriptors D_n of star-shaped contours (Annex II, Eq. II.2-II.4), by FFT.

    **Arguments**
    - `radii`: (..., N) radial distances r_i at the angles ``2 pi i / N`` (any length unit).

    **Returns** (..., N // 2 + 1) dimensionless ``D_n = |sum_i r_i exp(-i n theta_i)| / (N r_0)``.
    """
    r = np.asarray(radii, dtype=float)
    r0 = r.mean(axis=-1, keepdims=True)
    return np.abs(np.fft.rfft(r, axis=-1)) / (r.shape[-1] * r0)


def polygon_properties(vertices):
    """Area, centroid and polar second moment of area of simple polygons (per unit depth).

    **Arguments**
    - `vertices`: (..., N, 2) counter-clockwise polygon vertices (m).

    **Returns** `(area, centroid, polar_moment)`: area (...,) m^2; centroid (..., 2) m;
    polar second moment of area about the centroid (...,) m^4, ``J = int (x^2 + y^2) dA``
    (mass per unit depth ``rho * area``, moment of inertia per unit depth ``rho * J``).
    """
    v = np.asarray(vertices, dtype=float)
    x, y = v[..., 0], v[..., 1]
    xn, yn = np.roll(x, -1, axis=-1), np.roll(y, -1, axis=-1)
    cr = x * yn - xn * y
    area = 0.5 * cr.sum(-1)
    cx = ((x + xn) * cr).sum(-1) / (6 * area)
    cy = ((y + yn) * cr).sum(-1) / (6 * area)
    ixx = ((y * y + y * yn + yn * yn) * cr).sum(-1) / 12.0  # int y^2 dA about the origin
    iyy = ((x * x + x * xn + xn * xn) * cr).sum(-1) / 12.0
    polar = ixx + iyy - area * (cx * cx + cy * cy)
    return area, np.stack([cx, cy], axis=-1), polar


def debris_contours(seed, diameters, spectrum: FourierSpectrum = FourierSpectrum()):
    """Grain contours with the descriptor amplitudes of `spectrum` and random phases.

    Each grain gets phases ``phi_n`` uniform in [0, 2 pi) from ``numpy.random.default_rng(seed)``
    and is scaled so that its polygon's area is ``pi d^2 / 4``.

    **Arguments**
    - `seed`: seed or ``numpy.random.Generator``.
    - `diameters`: (n,) equivalent diameters (m).
    - `spectrum`: the :class:`FourierSpectrum`.

    **Returns** `(radii, vertices)`: radii (n, N) m at angles ``2 pi i / N``; vertices (n, N, 2) m
    about the centre O of the contour (counter-clockwise).
    Raises ``ValueError`` if the spectrum makes some radius <= 0 (contour not star-shaped).
    """
    d = np.atleast_1d(np.asarray(diameters, dtype=float))
    check_positive("diameters", d, "m")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    amp = spectrum.amplitudes()
    N = spectrum.n_nodes
    phases = rng.random((d.size, amp.size)) * 2 * np.pi
    coef = np.zeros((d.size, amp.size), dtype=complex)
    # rfft convention: r_i = (1/N) sum_k c_k e^{+i k theta_i}; c_n = N r0 D_n e^{-i phi_n} gives
    # r0 D_n [e^{i(n theta - phi)} + c.c.] = 2 r0 D_n cos(n theta - phi)
    coef[:, 0] = N
    coef[:, 1 : N // 2] = N * amp[None, 1 : N // 2] * np.exp(-1j * phases[:, 1 : N // 2])
    unit = np.fft.irfft(coef, n=N, axis=-1)  # r0 = 1
    if np.any(unit <= 0):
        raise ValueError(
            f"spectrum (d2={spectrum.d2}, d3={spectrum.d3}, d8={spectrum.d8}) gives a radius <= 0: "
            "the contour is not star-shaped; lower the descriptors"
        )
    theta = 2 * np.pi * np.arange(N) / N
    ring = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    area_unit, _, _ = polygon_properties(unit[..., None] * ring)
    scale = np.sqrt(0.25 * np.pi * d * d / area_unit)
    radii = unit * scale[:, None]
    return radii, radii[..., None] * ring


# ---------------------------------------------------------------------------------------------
# packing
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class PackingReport:
    """Outcome of a packing.

    - `target_solid_fraction`, `solid_fraction`: aimed and reached area fractions of the layer (-).
    - `n_requested`, `n_placed`: grains drawn and placed; the others found no free position.
    - `mean_diameter` (m), `cv`: of the placed grains' equivalent diameters.
    - `uniformity`: coefficient of uniformity C_u = d60 / d10 of the placed grains (-).
    - `size_scale`: factor applied to the drawn diameters to meet the target (1 if not rescaled).
    - `attempts`: candidate positions tried in all.
    """

    target_solid_fraction: float
    solid_fraction: float
    n_requested: int
    n_placed: int
    mean_diameter: float
    cv: float
    uniformity: float
    size_scale: float
    attempts: int


class DebrisLayer(eqx.Module):
    """Rigid debris grains packed in a layer ``0 <= x < length`` (periodic),
    ``bottom <= y <= bottom + thickness``.

    - `vertices` (n, N, 2) m: contour polygons in the layer frame (counter-clockwise).
    - `vertices_body` (n, N, 2) m: the same about each grain's centroid.
    - `radii` (n, N) m: r_i about the contour centre O (the descriptors' reference point).
    - `position` (n, 2) m: centroids; `area` (n,) m^2; `diameter` (n,) m, equivalent;
      `polar_moment` (n,) m^4 about the centroid (per unit depth).
    - `length`, `thickness`, `bottom` (m) and the :class:`PackingReport` `report` (static).
    """

    vertices: Float[Array, "n N 2"]
    vertices_body: Float[Array, "n N 2"]
    radii: Float[Array, "n N"]
    position: Float[Array, "n 2"]
    area: Float[Array, " n"]
    diameter: Float[Array, " n"]
    polar_moment: Float[Array, " n"]
    length: float = eqx.field(static=True)
    thickness: float = eqx.field(static=True)
    bottom: float = eqx.field(static=True)
    report: PackingReport = eqx.field(static=True)


def _segments_cross(p: np.ndarray, q: np.ndarray) -> bool:
    """True if some edge of closed polygon p properly intersects some edge of q."""
    a, b = p, np.roll(p, -1, axis=0)
    c, d = q, np.roll(q, -1, axis=0)

    def orient(u, v, w):
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (
            w[..., 0] - u[..., 0]
        )

    A, B = a[:, None, :], b[:, None, :]
    C, D = c[None, :, :], d[None, :, :]
    o1, o2 = orient(A, B, C), orient(A, B, D)
    o3, o4 = orient(C, D, A), orient(C, D, B)
    return bool(np.any((o1 * o2 <= 0) & (o3 * o4 <= 0)))


def _inside(point: np.ndarray, poly: np.ndarray) -> bool:
    x, y = point
    xs, ys = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(xs, -1), np.roll(ys, -1)
    cond = (ys > y) != (yn > y)
    xc = xs + (y - ys) * (xn - xs) / np.where(yn == ys, 1.0, yn - ys)
    return bool(np.sum(cond & (x < xc)) % 2)


def _overlap(p: np.ndarray, q: np.ndarray) -> bool:
    return _segments_cross(p, q) or _inside(p[0], q) or _inside(q[0], p)


def generate_debris_layer(
    seed: int,
    *,
    n_grains: int = 200,
    length: float = 200e-6,
    thickness: float = 50e-6,
    bottom: float = 0.0,
    target_solid_fraction: float = 0.5,
    sizes: GaussianSizes | BimodalSizes = GaussianSizes(),
    spectrum: FourierSpectrum = FourierSpectrum(),
    rescale_to_target: bool = True,
    max_attempts: int = 4000,
) -> DebrisLayer:
    """Draw debris grains and pack them into a layer by random sequential placement.

    `n_grains` diameters are drawn from `sizes`; with `rescale_to_target` they are multiplied
    by one common factor so that their total area is ``target_solid_fraction * length *
    thickness`` (the law's shape and CV are kept, its mean becomes an output, as in
    Tab. C-2). Contours come from `spectrum` with random phases. Grains are placed largest
    first, each at uniformly random positions (x periodic, the whole grain inside
    ``bottom <= y <= bottom + thickness``) until one does not overlap any placed grain
    (exact polygon test); a grain with no free position after `max_attempts` tries is dropped,
    with a ``RuntimeWarning``. The reached solid fraction is reported. Centroids lie in
    ``[0, length)``; a polygon near x = 0 or x = length reaches past it (periodic image).

    **Arguments**
    - `seed`: seed of ``numpy.random.default_rng``.
    - `n_grains`: grains drawn.
    - `length` (m): layer length, the x period; `thickness` (m): h_TB; `bottom` (m): lower edge.
    - `target_solid_fraction`: SF_t, grain area over layer area (-).
    - `sizes`: :class:`GaussianSizes` or :class:`BimodalSizes` (equivalent diameters, m).
    - `spectrum`: :class:`FourierSpectrum`.
    - `rescale_to_target`: scale the sizes to the target (True) or keep the drawn ones.
    - `max_attempts`: candidate positions per grain.

    **Returns** a :class:`DebrisLayer` (its `report` gives the solid fraction reached).
    """
    check_range("n_grains", n_grains, 1, 1e6, unit="grains")
    check_positive("length", length, "m")
    check_positive("thickness", thickness, "m")
    check_finite("bottom", bottom, "m")
    y0 = float(bottom)
    check_range("target_solid_fraction", target_solid_fraction, 0.0, 0.9, unit="-", lo_open=True)
    check_range("max_attempts", max_attempts, 1, 1e8, unit="attempts")
    rng = np.random.default_rng(seed)
    d = np.sort(sizes.sample(rng, int(n_grains)))[::-1]
    layer_area = length * thickness
    scale = 1.0
    if rescale_to_target:
        scale = math.sqrt(target_solid_fraction * layer_area / np.sum(0.25 * np.pi * d * d))
        d = d * scale
    radii, body = debris_contours(rng, d, spectrum)
    r_out = radii.max(axis=1)
    r_in = radii.min(axis=1) * math.cos(math.pi / spectrum.n_nodes)
    placed: list[int] = []
    centres: list[np.ndarray] = []
    attempts = 0
    batch = 64
    for g in range(d.size):
        lo_y, hi_y = y0 - body[g, :, 1].min(), y0 + thickness - body[g, :, 1].max()
        if hi_y < lo_y:
            continue
        done = False
        tried = 0
        while tried < max_attempts and not done:
            k = min(batch, max_attempts - tried)
            cand = np.c_[rng.random(k) * length, lo_y + rng.random(k) * (hi_y - lo_y)]
            tried += k
            if not placed:
                pos, done = cand[0], True
                attempts += 1
                break
            C = np.array(centres)
            dx = cand[:, None, 0] - C[None, :, 0]
            dx -= length * np.round(dx / length)
            dist = np.hypot(dx, cand[:, None, 1] - C[None, :, 1])
            ro = r_out[placed][None, :] + r_out[g]
            ri = r_in[placed][None, :] + r_in[g]
            for c in range(k):
                attempts += 1
                if np.any(dist[c] < ri[0]):
                    continue
                near = np.nonzero(dist[c] < ro[0])[0]
                ok = True
                for j in near:
                    other = placed[j]
                    shift = C[j] + [length * np.round((cand[c, 0] - C[j, 0]) / length), 0.0]
                    if _overlap(body[g] + cand[c], body[other] + shift):
                        ok = False
                        break
                if ok:
                    pos, done = cand[c], True
                    break
        if done:
            placed.append(g)
            centres.append(pos)
    idx = np.array(placed, dtype=int)
    if idx.size < d.size:
        warnings.warn(
            f"generate_debris_layer placed {idx.size} of {d.size} grains (no free position after "
            f"max_attempts = {max_attempts}); the reached solid fraction is in "
            "report.solid_fraction",
            RuntimeWarning,
            stacklevel=2,
        )
    centre = np.array(centres).reshape(-1, 2)
    area, centroid_b, polar = polygon_properties(body[idx])
    position = centre + centroid_b
    wrap = np.floor(position[:, 0] / length) * length  # centroids into [0, length)
    position[:, 0] -= wrap
    vertices = body[idx] + (centre - np.c_[wrap, np.zeros_like(wrap)])[:, None, :]
    vertices_body = body[idx] - centroid_b[:, None, :]
    dp = np.sqrt(4 * area / np.pi)
    sf = float(area.sum() / layer_area)
    d10, d60 = np.percentile(dp, [10, 60]) if dp.size else (np.nan, np.nan)
    report = PackingReport(
        target_solid_fraction=float(target_solid_fraction),
        solid_fraction=sf,
        n_requested=int(n_grains),
        n_placed=int(idx.size),
        mean_diameter=float(dp.mean()) if dp.size else math.nan,
        cv=float(dp.std() / dp.mean()) if dp.size else math.nan,
        uniformity=float(d60 / d10),
        size_scale=float(scale),
        attempts=int(attempts),
    )
    f64 = lambda a: jnp.asarray(a, dtype=jnp.float64)  # noqa: E731
    return DebrisLayer(
        vertices=f64(vertices),
        vertices_body=f64(vertices_body),
        radii=f64(radii[idx]),
        position=f64(position),
        area=f64(area),
        diameter=f64(dp),
        polar_moment=f64(polar),
        length=float(length),
        thickness=float(thickness),
        bottom=float(bottom),
        report=report,
    )

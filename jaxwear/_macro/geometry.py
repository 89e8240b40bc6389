"""Film thickness around protruding square-pyramid diamonds (thesis B.2.3, B.24–B.28).

The segment surface is the matrix, flat at the clearance ``h_c0`` above the workpiece and worn
down by ``w(x, y) >= 0``, pierced by diamonds. Diamond k is a square pyramid whose tip stands
``delta_D`` above the workpiece; in its own axes (rotated by ``angle`` about its centre)

    h_D,k(x, y) = (|x'| + |y'|) tan(beta_D)          (B.25)

and the gap is the lower of the two surfaces,

    h(x, y) = min(h_c0 + w(x, y), min_k [h_D,k(x, y) + delta_D,k])          (B.24).

With the thesis's choice ``tan(beta_D) = h_c0 / (L_D / 2)`` (B.25b) the pyramid meets the
unworn matrix on the square ``|x'| + |y'| = b (1 - delta_D/h_c0)``, ``b = L_D / 2``: ``L_D`` is
the vertex-to-vertex extent of the exposed diamond along its own axes (a vertex points into
the sliding direction when ``angle = 0``, as in Fig. B-13). Lengths scale with b (B.26–B.28).

Face coefficients. ``h`` is known in closed form, so the finite-volume face coefficients
(``mean(h^3)`` and ``mean(h)`` over a face) are computed by sampling ``h`` itself at Gauss–
Legendre points along each face (:func:`face_gaps`), never by interpolating cell values. ``h`` is
piecewise linear with kinks on the pyramid edges and on the diamond/matrix border; within a face
segment where ``h`` is smooth the n-point rule is exact for ``h^3`` (degree 3 <= 2n - 1 for
n >= 2), and on the few faces a kink crosses the error is that of integrating a function with
a slope jump, O(|jump of dh/ds| * ds^2) per face. These faces lie on lines (a set of measure
zero), so the global error keeps the second order of the scheme; cell-centre or harmonic
averages instead mix the thin tip gap with the thick matrix gap and are only first order there.
"""

from __future__ import annotations

import abc
import dataclasses
import warnings
from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._validation import check_nonnegative, check_positive
from .grid import Grid

__all__ = [
    "AbstractGap",
    "PyramidDiamond",
    "Gap",
    "InclinedSlider",
    "FaceGaps",
    "face_gaps",
    "dimensionless_gap",
    "thesis_gap",
    "TipResolution",
    "tip_resolution",
    "warn_if_unresolved",
    "TIP_MAX_RATIO",
]


def _arr(v):
    return jnp.asarray(v, dtype=jnp.float64)


class AbstractGap(eqx.Module):
    """A film thickness: ``gap(x, y, worn) -> h`` (m) at points ``(x, y)`` (m, broadcastable
    shapes), with the worn depth of the matrix `worn` (m, >= 0, broadcastable; None for none).
    Subclasses: :class:`Gap` (the thesis's diamond segment), :class:`InclinedSlider`; any module
    with this call can be a ``ReynoldsProblem``'s gap."""

    @abc.abstractmethod
    def __call__(self, x, y, worn=None) -> Array:
        """Gap h at `(x, y)`, m."""


class PyramidDiamond(eqx.Module):
    """A square-pyramid diamond protruding from the matrix (B.25).

    **Arguments:**

    - `L_D`: vertex-to-vertex extent of the exposed pyramid at the unworn matrix plane along
      the diamond's own axes, m (> 0); b = L_D / 2.
    - `delta_D`: gap between the diamond tip and the workpiece, m (> 0).
    - `tan_beta`: slope of the pyramid faces, tan(beta_D), dimensionless (> 0). Give either
      this or `h_c0`.
    - `h_c0`: clearance of the tip below the matrix plane, m; sets `tan_beta = h_c0 / (L_D/2)`
      (B.25b).
    - `x0, y0`: position of the tip, m.
    - `angle`: in-plane orientation, rad (0: a pyramid vertex points along +x).
    """

    x0: Array
    y0: Array
    L_D: Array
    tan_beta: Array
    angle: Array
    delta_D: Array

    def __init__(self, L_D, delta_D, *, tan_beta=None, h_c0=None, x0=0.0, y0=0.0, angle=0.0):
        check_positive("L_D", L_D, "m")
        check_positive("delta_D", delta_D, "m")
        if (tan_beta is None) == (h_c0 is None):
            raise ValueError("give exactly one of tan_beta (dimensionless) or h_c0 (m)")
        if tan_beta is None:
            check_positive("h_c0", h_c0, "m")
            tan_beta = _arr(h_c0) / (0.5 * _arr(L_D))
        else:
            check_positive("tan_beta", tan_beta, "")
        self.x0, self.y0 = _arr(x0), _arr(y0)
        self.L_D, self.tan_beta = _arr(L_D), _arr(tan_beta)
        self.angle, self.delta_D = _arr(angle), _arr(delta_D)

    @property
    def b(self) -> Array:
        """Half extent b = L_D / 2, m (the length scale of B.26)."""
        return 0.5 * self.L_D

    def local_coordinates(self, x, y):
        """Coordinates `(x', y')` in the diamond's axes, m."""
        c, s = jnp.cos(self.angle), jnp.sin(self.angle)
        dx, dy = x - self.x0, y - self.y0
        return c * dx + s * dy, -s * dx + c * dy

    def surface(self, x, y) -> Array:
        """Height of the diamond surface above the workpiece, `h_D + delta_D`, m."""
        xl, yl = self.local_coordinates(x, y)
        return (jnp.abs(xl) + jnp.abs(yl)) * self.tan_beta + self.delta_D


class Gap(AbstractGap):
    """Film thickness `h = min(h_c0 + w, min_k h_D,k + delta_D,k)` (B.24), m.

    **Arguments:**

    - `h_c0`: clearance of the unworn matrix above the workpiece, m (> 0).
    - `diamonds`: a :class:`PyramidDiamond` or a sequence of them (several allowed).

    The worn depth `w` of the matrix (m, >= 0, a field that evolves) is passed to each call.
    """

    h_c0: Array
    diamonds: tuple[PyramidDiamond, ...]

    def __init__(self, h_c0, diamonds: PyramidDiamond | Sequence[PyramidDiamond] = ()):
        check_positive("h_c0", h_c0, "m")
        if isinstance(diamonds, PyramidDiamond):
            diamonds = (diamonds,)
        self.h_c0 = _arr(h_c0)
        self.diamonds = tuple(diamonds)

    def matrix(self, x, y, worn=None) -> Array:
        """Gap to the matrix surface `h_c0 + w`, m (broadcast to the shape of x, y)."""
        base = jnp.broadcast_to(self.h_c0, jnp.broadcast_shapes(jnp.shape(x), jnp.shape(y)))
        return base if worn is None else base + worn

    def __call__(self, x, y, worn=None) -> Array:
        """Gap h at points `(x, y)` (m, any broadcastable shapes); `worn` (m) broadcasts too."""
        h = self.matrix(x, y, worn)
        for d in self.diamonds:
            h = jnp.minimum(h, d.surface(x, y))
        return h


class InclinedSlider(AbstractGap):
    """A plane slider, `h` linear in x from `h_in` at `x_in` to `h_out` at `x_out` (m).

    Used for validation against the closed-form infinitely wide slider; `worn` adds to h.
    """

    h_in: Array
    h_out: Array
    x_in: Array
    x_out: Array

    def __init__(self, h_in, h_out, x_in, x_out):
        check_positive("h_in", h_in, "m")
        check_positive("h_out", h_out, "m")
        self.h_in, self.h_out, self.x_in, self.x_out = map(_arr, (h_in, h_out, x_in, x_out))

    def __call__(self, x, y, worn=None) -> Array:
        t = (x - self.x_in) / (self.x_out - self.x_in)
        h = self.h_in + (self.h_out - self.h_in) * t + 0.0 * y
        return h if worn is None else h + worn


def dimensionless_gap(X, Y, delta_ratio) -> Array:
    """The thesis's dimensionless gap (B.28): `min(1, |X| + |Y| + delta_D/h_c0)`.

    `X = x/b`, `Y = y/b`; the result is `h / h_c0`.
    """
    return jnp.minimum(1.0, jnp.abs(X) + jnp.abs(Y) + delta_ratio)


def thesis_gap(h_c0=80e-6, delta_ratio=0.01, L_D=375e-6) -> Gap:
    """The single centred diamond of Tab. B-4: `h_c0 = 80 um`, `delta_D/h_c0 = 0.01`,
    `L_D = 375 um`, `tan(beta_D) = h_c0/(L_D/2)`. Arguments in m (ratio dimensionless)."""
    check_positive("delta_ratio", delta_ratio, "")
    return Gap(h_c0, PyramidDiamond(L_D, _arr(delta_ratio) * _arr(h_c0), h_c0=h_c0))


class FaceGaps(eqx.Module):
    """Gap sampled at Gauss–Legendre points along every face, and at cell centres (m).

    - `hx`: shape `(n_quad, ny, nx + 1)`, on the x-faces (faces normal to x).
    - `hy`: shape `(n_quad, ny + 1, nx)`, on the y-faces.
    - `weights`: shape `(n_quad,)`, summing to 1 (mean over a face = weighted sum).
    - `h`: shape `(ny, nx)`, at cell centres.
    """

    hx: Float[Array, "q ny nxp1"]
    hy: Float[Array, "q nyp1 nx"]
    weights: Float[Array, " q"]
    h: Float[Array, "ny nx"]

    def mean_x(self, f):
        """Face mean of values `f` sampled like `hx` (shape `(n_quad, ny, nx+1)`)."""
        return jnp.tensordot(self.weights, f, axes=1)

    def mean_y(self, f):
        """Face mean of values `f` sampled like `hy` (shape `(n_quad, ny+1, nx)`)."""
        return jnp.tensordot(self.weights, f, axes=1)


def gauss_points(n_quad: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre points on [0, 1] and weights summing to 1."""
    t, w = np.polynomial.legendre.leggauss(int(n_quad))
    return 0.5 * (t + 1.0), 0.5 * w


def interpolate_cells(grid: Grid, values, xq, yq) -> Array:
    """Bilinear interpolation of a cell field `(ny, nx)` at points `(xq, yq)` (m).

    Beyond the outermost cell centres the nearest value is kept (constant extrapolation).
    """
    xc, yc = grid.x_centres, grid.y_centres

    def locate(c, q):
        n = c.shape[0]
        if n == 1:
            return jnp.zeros(q.shape, dtype=int), jnp.zeros(q.shape)
        i = jnp.clip(jnp.searchsorted(c, q) - 1, 0, n - 2)
        t = jnp.clip((q - c[i]) / (c[i + 1] - c[i]), 0.0, 1.0)
        return i, t

    ix, tx = locate(xc, xq)
    iy, ty = locate(yc, yq)
    ix1 = jnp.minimum(ix + 1, grid.nx - 1)
    iy1 = jnp.minimum(iy + 1, grid.ny - 1)
    v00, v01 = values[iy, ix], values[iy, ix1]
    v10, v11 = values[iy1, ix], values[iy1, ix1]
    return (1 - ty) * ((1 - tx) * v00 + tx * v01) + ty * ((1 - tx) * v10 + tx * v11)


def face_gaps(gap, grid: Grid, worn_cells=None, n_quad: int = 3) -> FaceGaps:
    """Sample the gap along every face at `n_quad` Gauss–Legendre points (see module notes).

    **Arguments:**

    - `gap`: a :class:`Gap` (or any module `gap(x, y, worn=None) -> h` in m).
    - `grid`: the :class:`~jaxwear._macro.grid.Grid`.
    - `worn_cells`: worn depth of the matrix per cell, shape `(ny, nx)`, m (>= 0), or None.
      At face points it is interpolated bilinearly from the cell centres, then the min of
      B.24 is taken pointwise, so the diamond/matrix border stays sharp.
    - `n_quad`: Gauss points per face (static), >= 1.

    **Returns:** a :class:`FaceGaps`.
    """
    if int(n_quad) != n_quad or n_quad < 1:
        raise ValueError(f"n_quad = {n_quad} must be a positive integer (Gauss points per face)")
    if worn_cells is not None:
        if jnp.shape(worn_cells) != grid.shape:
            raise ValueError(f"worn_cells must have shape (ny, nx) = {grid.shape}, got "
                             f"{jnp.shape(worn_cells)}")
        check_nonnegative("worn_cells", worn_cells, "m")
    return _face_gaps(gap, grid, worn_cells, int(n_quad))


@eqx.filter_jit
def _face_gaps(gap, grid: Grid, worn_cells, n_quad: int) -> FaceGaps:
    t, w = gauss_points(n_quad)
    t = jnp.asarray(t)[:, None, None]
    # x-faces: x = x_faces[i], y = y_faces[j] + t dy[j]
    xq_x = jnp.broadcast_to(grid.x_faces[None, None, :], (n_quad, grid.ny, grid.nx + 1))
    yq_x = jnp.broadcast_to(
        grid.y_faces[None, :-1, None] + t * grid.dy[None, :, None], xq_x.shape
    )
    # y-faces: y = y_faces[j], x = x_faces[i] + t dx[i]
    yq_y = jnp.broadcast_to(grid.y_faces[None, :, None], (n_quad, grid.ny + 1, grid.nx))
    xq_y = jnp.broadcast_to(
        grid.x_faces[None, None, :-1] + t * grid.dx[None, None, :], yq_y.shape
    )
    xc, yc = grid.meshgrid()
    if worn_cells is None:
        wx = wy = wc = None
    else:
        wc = jnp.asarray(worn_cells)
        wx = interpolate_cells(grid, wc, xq_x, yq_x)
        wy = interpolate_cells(grid, wc, xq_y, yq_y)
    return FaceGaps(
        hx=gap(xq_x, yq_x, wx),
        hy=gap(xq_y, yq_y, wy),
        weights=jnp.asarray(w),
        h=gap(xc, yc, wc),
    )


# ---------------------------------------------------------------------------------------------
# Does the grid resolve the gap at the tips?
# ---------------------------------------------------------------------------------------------

#: the largest tip cell, in tip length scales, that counts as resolving the gap (see
#: :func:`tip_resolution`): up to 1.4 l the Newtonian peak is within 5 % of its limit, from
#: 1.9 l on more than 10 % below it (benchmarks/results/grid_resolution.md)
TIP_MAX_RATIO = 1.5


@dataclasses.dataclass(frozen=True)
class TipResolution:
    """How well a grid resolves the gap at each diamond tip (see :func:`tip_resolution`).

    - `cell (n,)`: the largest side of the cells that touch each tip, m (NaN for a tip
      outside the grid).
    - `length (n,)`: each tip's length scale `delta_D / tan(beta_D)`, m: the distance from the
      tip over which the gap doubles.
    - `ratio (n,)`: `cell / length`. `max_ratio`: the largest ratio that counts as resolved.
    """

    cell: np.ndarray
    length: np.ndarray
    max_ratio: float

    @property
    def ratio(self) -> np.ndarray:
        return self.cell / self.length

    @property
    def resolved(self) -> bool:
        """True when every tip inside the grid has ``ratio <= max_ratio``."""
        r = self.ratio
        return bool(np.all(~np.isfinite(r) | (r <= self.max_ratio)))

    def message(self) -> str:
        """One line: which tips are not resolved, their cell, length scale and ratio."""
        bad = [(k, c, ln) for k, (c, ln) in enumerate(zip(self.cell, self.length, strict=True))
               if np.isfinite(c) and c > self.max_ratio * ln]
        if not bad:
            return "the grid resolves the gap at every diamond tip"
        k, c, ln = bad[0]
        more = f" (and {len(bad) - 1} more tips)" if len(bad) > 1 else ""
        return (f"the grid does not resolve the gap at diamond {k}'s tip{more}: its cells there "
                f"are {c * 1e6:.3g} um, {c / ln:.2f}x the tip length scale delta_D / tan(beta_D)"
                f" = {ln * 1e6:.3g} um (resolved: <= {self.max_ratio:g}x); the film's peak "
                "pressure is low there (benchmarks/results/grid_resolution.md); refine h_min")


def tip_resolution(grid: Grid, gap, *, max_ratio: float = TIP_MAX_RATIO) -> TipResolution:
    """The size of the grid's cells at each diamond tip against the tip's length scale.

    Around a tip the gap is `delta_D + (|x'| + |y'|) tan(beta_D)` (B.25): it doubles within
    `l = delta_D / tan(beta_D)` of the tip (1.875 um on the thesis case), and the film's pressure
    peaks within a few `l`. A cell larger than `l` averages the thin tip gap with a gap several
    times thicker, and the peak pressure falls (Newtonian film, graded grids: within 5 % of its
    limit for cells up to 1.4 `l`, 12 % low at 1.9 `l`, 17 % at 2.2 `l`, 29 % at 3 `l`; the
    load of p+ moves by < 1 % throughout; benchmarks/results/grid_resolution.md). The
    criterion is the largest side of the cells whose closure contains the tip, over `l`; it is a
    property of the grid and the diamond only (the diamond does not wear, so it holds for the
    whole wear transient). The Newtonian film is the most demanding: a shear-thinning slurry's
    peak is flatter and converges on coarser grids.

    **Arguments:** `grid`; `gap`: a :class:`Gap` (any other gap has no tips: empty result);
    `max_ratio`: the largest `cell / l` counted as resolved (> 0; default ``TIP_MAX_RATIO``).

    **Returns:** :class:`TipResolution` (host numbers).
    """
    check_positive("max_ratio", max_ratio, "")
    xf, yf = np.asarray(grid.x_faces), np.asarray(grid.y_faces)
    cells, lengths = [], []
    for d in getattr(gap, "diamonds", ()):
        x0, y0 = float(d.x0), float(d.y0)
        lengths.append(float(d.delta_D) / float(d.tan_beta))
        ix = np.nonzero((xf[:-1] <= x0) & (x0 <= xf[1:]))[0]
        iy = np.nonzero((yf[:-1] <= y0) & (y0 <= yf[1:]))[0]
        if ix.size == 0 or iy.size == 0:
            cells.append(np.nan)  # the tip lies outside the grid
            continue
        cells.append(max(float(np.max(np.diff(xf)[ix])), float(np.max(np.diff(yf)[iy]))))
    return TipResolution(np.asarray(cells, float), np.asarray(lengths, float), float(max_ratio))


def warn_if_unresolved(grid: Grid, gap, *, max_ratio: float = TIP_MAX_RATIO,
                       stacklevel: int = 2) -> TipResolution:
    """:func:`tip_resolution`, with a ``RuntimeWarning`` (its one-line message) when a tip is
    not resolved. A flag, not a refusal: a coarse grid is a legitimate choice for a quick look
    (and the slurry's films are less sensitive than the Newtonian criterion)."""
    res = tip_resolution(grid, gap, max_ratio=max_ratio)
    if not res.resolved:
        warnings.warn(res.message(), RuntimeWarning, stacklevel=stacklevel + 1)
    return res

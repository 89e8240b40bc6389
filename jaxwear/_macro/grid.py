"""Tensor-product grids for cell-centred finite volumes.

A :class:`Grid` is two sorted arrays of face coordinates (metres). Cell ``(j, i)`` (row ``j``
along y, column ``i`` along x) is ``[x_faces[i], x_faces[i+1]] x [y_faces[j], y_faces[j+1]]``;
fields on cells are arrays of shape ``(ny, nx)``. The numbers of cells are static (they follow
from the array shapes), the coordinates are ordinary arrays, so moving a face does not recompile.

Graded grids concentrate cells around focus coordinates (a diamond tip, a pyramid edge) with a
spacing that grows linearly with the distance to the nearest focus,

    s(d) = min(h_max, h_min + (growth - 1) d),

which keeps the ratio of neighbouring cells below ``growth`` everywhere. The faces are placed at
equal increments of the cell-count density ``integral dx / s(x)``: the grid is the image of a
uniform one under a smooth (C^0 in s, C^1 in x) map, so halving ``h_min``, ``growth - 1`` and
``h_max`` together refines the *same* map — what a convergence study on graded grids needs.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._validation import check_finite, check_positive, check_range

__all__ = ["Grid", "graded_faces"]


class Grid(eqx.Module):
    """A tensor-product, cell-centred finite-volume grid.

    **Arguments:**

    - `x_faces`: strictly increasing face coordinates along x, shape `(nx + 1,)`, m.
    - `y_faces`: strictly increasing face coordinates along y, shape `(ny + 1,)`, m.

    The boundary of the domain is the outermost faces (Dirichlet p = 0 there in the
    Reynolds solvers). Use :meth:`Grid.uniform` or :meth:`Grid.graded` to build one.
    """

    x_faces: Float[Array, " nxp1"]
    y_faces: Float[Array, " nyp1"]

    def __init__(self, x_faces, y_faces):
        for name, f in (("x_faces", x_faces), ("y_faces", y_faces)):
            if np.ndim(f) != 1 or np.shape(f)[0] < 2:
                raise ValueError(f"{name} must be a 1D array of at least 2 face coordinates (m)")
            check_finite(name, f, "m")
            try:
                arr = np.asarray(f, dtype=float)
            except Exception:  # a tracer: cannot check monotonicity on the host
                arr = None
            if arr is not None and not np.all(np.diff(arr) > 0):
                raise ValueError(f"{name} must be strictly increasing (m)")
        self.x_faces = jnp.asarray(x_faces, dtype=jnp.float64)
        self.y_faces = jnp.asarray(y_faces, dtype=jnp.float64)

    # -- sizes (static: from the shapes) -------------------------------------------------------
    @property
    def nx(self) -> int:
        """Number of cells along x."""
        return self.x_faces.shape[0] - 1

    @property
    def ny(self) -> int:
        """Number of cells along y."""
        return self.y_faces.shape[0] - 1

    @property
    def shape(self) -> tuple[int, int]:
        """`(ny, nx)`, the shape of a cell field."""
        return (self.ny, self.nx)

    # -- geometry ------------------------------------------------------------------------------
    @property
    def x_centres(self) -> Float[Array, " nx"]:
        """Cell-centre x coordinates, shape `(nx,)`, m."""
        return 0.5 * (self.x_faces[1:] + self.x_faces[:-1])

    @property
    def y_centres(self) -> Float[Array, " ny"]:
        """Cell-centre y coordinates, shape `(ny,)`, m."""
        return 0.5 * (self.y_faces[1:] + self.y_faces[:-1])

    @property
    def dx(self) -> Float[Array, " nx"]:
        """Cell widths along x, shape `(nx,)`, m."""
        return jnp.diff(self.x_faces)

    @property
    def dy(self) -> Float[Array, " ny"]:
        """Cell widths along y, shape `(ny,)`, m."""
        return jnp.diff(self.y_faces)

    @property
    def cell_area(self) -> Float[Array, "ny nx"]:
        """Cell areas, shape `(ny, nx)`, m^2."""
        return self.dy[:, None] * self.dx[None, :]

    @property
    def x_dist(self) -> Float[Array, " nxp1"]:
        """Normal distance across each x-face, shape `(nx + 1,)`, m.

        Centre-to-centre for interior faces, centre-to-face (half a cell) on the two boundaries.
        """
        xc = self.x_centres
        inner = jnp.diff(xc)
        return jnp.concatenate([xc[:1] - self.x_faces[:1], inner, self.x_faces[-1:] - xc[-1:]])

    @property
    def y_dist(self) -> Float[Array, " nyp1"]:
        """Normal distance across each y-face, shape `(ny + 1,)`, m (as :attr:`x_dist`)."""
        yc = self.y_centres
        inner = jnp.diff(yc)
        return jnp.concatenate([yc[:1] - self.y_faces[:1], inner, self.y_faces[-1:] - yc[-1:]])

    def meshgrid(self) -> tuple[Float[Array, "ny nx"], Float[Array, "ny nx"]]:
        """Cell-centre coordinates `(X, Y)`, each of shape `(ny, nx)`, m."""
        return jnp.meshgrid(self.x_centres, self.y_centres, indexing="xy")

    # -- constructors ----------------------------------------------------------------------------
    @classmethod
    def uniform(cls, x_min, x_max, y_min, y_max, nx: int, ny: int) -> Grid:
        """A uniform grid of `nx` x `ny` cells on `[x_min, x_max] x [y_min, y_max]` (m).

        For the multigrid solver, `nx` and `ny` should be divisible by a power of two
        (each factor 2 gives one more level).
        """
        _check_box(x_min, x_max, y_min, y_max)
        for name, n in (("nx", nx), ("ny", ny)):
            if int(n) != n or n < 1:
                raise ValueError(f"{name} = {n} must be a positive integer (number of cells)")
        return cls(np.linspace(x_min, x_max, int(nx) + 1), np.linspace(y_min, y_max, int(ny) + 1))

    @classmethod
    def graded(
        cls,
        x_min,
        x_max,
        y_min,
        y_max,
        *,
        h_min: float,
        growth: float = 1.1,
        h_max: float | None = None,
        x_focus: Sequence[float] = (0.0,),
        y_focus: Sequence[float] = (0.0,),
        multiple: int = 16,
    ) -> Grid:
        """A tensor-product grid stretched around focus coordinates.

        Along x, the cell size at distance d from the nearest of `x_focus` is
        `min(h_max, h_min + (growth - 1) d)`; likewise along y with `y_focus`. Focus points of
        the plane (diamond tips) are given by their coordinates on each axis; lines such as
        the base corners of a pyramid by adding their x or y coordinate.

        **Arguments:**

        - `x_min, x_max, y_min, y_max`: the domain, m.
        - `h_min`: cell size at a focus, m (> 0).
        - `growth`: largest ratio of neighbouring cell sizes, in (1, 2].
        - `h_max`: largest cell size, m (default: a tenth of the larger side).
        - `x_focus, y_focus`: focus coordinates, m (inside the domain).
        - `multiple`: the numbers of cells are rounded up to a multiple of this (multigrid
          levels: `multiple = 2^k` allows k coarsenings).

        **Returns:** a :class:`Grid`.
        """
        _check_box(x_min, x_max, y_min, y_max)
        check_positive("h_min", h_min, "m")
        check_range("growth", growth, 1.0, 2.0, unit="", lo_open=True)
        if h_max is None:
            h_max = 0.1 * max(x_max - x_min, y_max - y_min)
        check_range("h_max", h_max, h_min, np.inf, unit="m")
        if int(multiple) != multiple or multiple < 1:
            raise ValueError(f"multiple = {multiple} must be a positive integer")
        xf = graded_faces(x_min, x_max, x_focus, h_min, growth, h_max, int(multiple))
        yf = graded_faces(y_min, y_max, y_focus, h_min, growth, h_max, int(multiple))
        return cls(xf, yf)


def _check_box(x_min, x_max, y_min, y_max) -> None:
    for name, v in (("x_min", x_min), ("x_max", x_max), ("y_min", y_min), ("y_max", y_max)):
        check_finite(name, v, "m")
    if not x_max > x_min:
        raise ValueError(f"x_max = {x_max} m must be larger than x_min = {x_min} m")
    if not y_max > y_min:
        raise ValueError(f"y_max = {y_max} m must be larger than y_min = {y_min} m")


def graded_faces(lo, hi, focus, h_min, growth, h_max, multiple=1) -> np.ndarray:
    """Face coordinates (numpy, m) of a 1D grid graded around `focus` (see :meth:`Grid.graded`).

    The density 1/s(x) is integrated on a sampling that resolves each focus (spacing
    h_min/50 there), the number of cells is rounded up to a multiple of `multiple`, and the
    faces are placed at equal increments of the integrated density.
    """
    focus = np.atleast_1d(np.asarray(focus, dtype=float))
    for f in focus:
        if not lo <= f <= hi:
            raise ValueError(f"focus coordinate {f} m lies outside the domain [{lo}, {hi}] m")
    length = hi - lo
    pts = [np.linspace(lo, hi, 20001)]
    for f in focus:
        off = np.geomspace(h_min / 50.0, length, 4000)
        pts += [f - off, f + off, np.array([f])]
    x = np.unique(np.clip(np.concatenate(pts), lo, hi))
    d = np.min(np.abs(x[:, None] - focus[None, :]), axis=1)
    s = np.minimum(h_max, h_min + (growth - 1.0) * d)
    rho = 1.0 / s
    phi = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(x))])
    n = int(np.ceil(phi[-1] / multiple - 1e-9)) * multiple
    n = max(n, multiple)
    faces = np.interp(np.linspace(0.0, phi[-1], n + 1), phi, x)
    faces[0], faces[-1] = lo, hi
    return faces

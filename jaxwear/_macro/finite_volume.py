"""Cell-centred finite-volume operators on a :class:`~jaxwear._macro.grid.Grid` (p = 0 on the
boundary).

Conventions (shared by the classical and the generalised Reynolds solvers):

- a cell field has shape `(ny, nx)`; x-face fields `(ny, nx + 1)` (face i is the left face of
  cell i); y-face fields `(ny + 1, nx)`;
- the normal gradient on a face is the two-point difference of the neighbouring cell values
  over the centre-to-centre distance, and on a boundary face the difference to the boundary
  value 0 over the half cell; the tangential gradient on a face is the mean of the cell-centred
  tangential gradients of the two neighbouring cells, and exactly 0 on a boundary face (p = 0
  along the whole boundary);
- a *flux per unit width* q (m^2/s) times the face length is a face flux (m^3/s);
  :func:`divergence` sums the outward face fluxes of each cell (m^3/s);
- a *face conductance* K (m^3/(Pa s)) is the face flux per unit pressure difference across the
  face: K = k * face length / normal distance with k = h^3/(12 eta) the film conductivity
  (also m^3/(Pa s)); :func:`conductances` converts k into K and :func:`apply_diffusion` applies
  the symmetric positive definite operator `A p = sum over faces of K (p_P - p_neighbour)`,
  which is minus the cell integral of div(k grad p).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._numerics.stencil import (
    diffusion_diagonal,
    diffusion_matrix_scipy,
    jumps_x,
    jumps_y,
    stencil_apply,
)
from .grid import Grid

__all__ = [
    "FaceGradients",
    "face_gradients",
    "divergence",
    "conductances",
    "apply_diffusion",
    "diffusion_diagonal",
    "diffusion_matrix_scipy",
    "classical_conductances",
    "couette_flux",
    "couette_rhs",
]


class FaceGradients(eqx.Module):
    """Pressure gradient components on the faces, Pa/m.

    - `xface_gx`, `xface_gy`: on the x-faces, shape `(ny, nx + 1)` (normal, tangential).
    - `yface_gx`, `yface_gy`: on the y-faces, shape `(ny + 1, nx)` (tangential, normal).
    """

    xface_gx: Float[Array, "ny nxp1"]
    xface_gy: Float[Array, "ny nxp1"]
    yface_gx: Float[Array, "nyp1 nx"]
    yface_gy: Float[Array, "nyp1 nx"]


def _cell_gradient(faces, centres, widths, p, axis):
    """Cell-centred derivative along `axis` from linearly interpolated face values (0 on the
    boundary faces); second order on smoothly graded grids."""
    pm = jnp.moveaxis(p, axis, -1)
    if centres.shape[0] > 1:
        t = (faces[1:-1] - centres[:-1]) / (centres[1:] - centres[:-1])
        inner = pm[..., :-1] + t * (pm[..., 1:] - pm[..., :-1])
    else:
        inner = pm[..., :0]
    zero = jnp.zeros(pm.shape[:-1] + (1,), pm.dtype)
    pf = jnp.concatenate([zero, inner, zero], axis=-1)
    g = (pf[..., 1:] - pf[..., :-1]) / widths
    return jnp.moveaxis(g, -1, axis)


def _face_average(gc, axis):
    """Mean of the two neighbouring cell values on each face along `axis`; 0 on boundaries."""
    gm = jnp.moveaxis(gc, axis, -1)
    zero = jnp.zeros(gm.shape[:-1] + (1,), gm.dtype)
    out = jnp.concatenate([zero, 0.5 * (gm[..., 1:] + gm[..., :-1]), zero], axis=-1)
    return jnp.moveaxis(out, -1, axis)


@jax.jit
def face_gradients(grid: Grid, p: Float[Array, "ny nx"]) -> FaceGradients:
    """Pressure gradient on every face (see the module conventions).

    **Arguments:**

    - `grid`: the grid.
    - `p`: cell-centred pressure, shape `(ny, nx)`, Pa (p = 0 on the boundary is implied).

    **Returns:** :class:`FaceGradients`, Pa/m.
    """
    gx_n = jumps_x(p) / grid.x_dist[None, :]
    gy_n = jumps_y(p) / grid.y_dist[:, None]
    gx_cell = _cell_gradient(grid.x_faces, grid.x_centres, grid.dx, p, axis=1)
    gy_cell = _cell_gradient(grid.y_faces, grid.y_centres, grid.dy, p, axis=0)
    return FaceGradients(
        xface_gx=gx_n,
        xface_gy=_face_average(gy_cell, axis=1),
        yface_gx=_face_average(gx_cell, axis=0),
        yface_gy=gy_n,
    )


@jax.jit
def divergence(grid: Grid, qx_xfaces, qy_yfaces) -> Float[Array, "ny nx"]:
    """Net outward flux of each cell (m^3/s).

    **Arguments:**

    - `grid`: the grid.
    - `qx_xfaces`: x-component of the flux per unit width on the x-faces, `(ny, nx + 1)`, m^2/s.
    - `qy_yfaces`: y-component on the y-faces, `(ny + 1, nx)`, m^2/s.

    **Returns:** `(ny, nx)`, m^3/s: the finite-volume residual of div q = 0.
    """
    fx = qx_xfaces * grid.dy[:, None]
    fy = qy_yfaces * grid.dx[None, :]
    return (fx[:, 1:] - fx[:, :-1]) + (fy[1:, :] - fy[:-1, :])


@jax.jit
def conductances(grid: Grid, kx_xfaces, ky_yfaces):
    """Face conductances `K = k * face length / normal distance`, m^3/(Pa s).

    **Arguments:**

    - `kx_xfaces`: film conductivity on the x-faces (e.g. mean(h^3)/(12 eta)), `(ny, nx + 1)`,
      m^3/(Pa s); `ky_yfaces` likewise on the y-faces, `(ny + 1, nx)`.

    **Returns:** `(Kx, Ky)` with the same shapes, m^3/(Pa s).
    """
    Kx = kx_xfaces * grid.dy[:, None] / grid.x_dist[None, :]
    Ky = ky_yfaces * grid.dx[None, :] / grid.y_dist[:, None]
    return Kx, Ky


@jax.jit
def apply_diffusion(grid: Grid, Kx, Ky, p) -> Float[Array, "ny nx"]:
    """Matrix-free SPD diffusion operator `A p` (m^3/s), p = 0 on the boundary.

    `(A p)_P = sum over the faces of P of K_f (p_P - p_neighbour)` with `p_neighbour = 0` beyond
    a boundary face: minus the cell integral of div(k grad p). The stencil itself is
    :func:`jaxwear._numerics.stencil.stencil_apply`.

    **Arguments:**

    - `grid`: the grid (used for shapes only).
    - `Kx`: x-face conductances `(ny, nx + 1)`, `Ky`: y-face conductances `(ny + 1, nx)`,
      m^3/(Pa s), positive.
    - `p`: `(ny, nx)`, Pa.
    """
    del grid
    return stencil_apply(Kx, Ky, p)


def classical_conductances(grid: Grid, fg, eta):
    """Classical face conductances ``(Kx, Ky)`` (m^3/(Pa s)) of a Newtonian film: the film
    conductivity ``mean_f(h^3) / (12 eta)`` over the Gauss points of each face (`fg`, a
    :class:`~jaxwear._macro.geometry.FaceGaps`, m; `eta` in Pa s) through
    :func:`conductances`."""
    return conductances(
        grid, fg.mean_x(fg.hx**3) / (12.0 * eta), fg.mean_y(fg.hy**3) / (12.0 * eta)
    )


def couette_flux(fg, u1, u2):
    """Couette flux per unit width on the x-faces, ``(u1 + u2)/2 mean_f(h)``, m^2/s,
    ``(ny, nx + 1)`` (`fg` the face gaps, m; `u1`, `u2` in m/s)."""
    return 0.5 * (u1 + u2) * fg.mean_x(fg.hx)


def couette_rhs(grid: Grid, fg, u1, u2):
    """Right-hand side ``b = -divergence(Couette flux)`` of the classical system, m^3/s,
    ``(ny, nx)``; also the reference ``b_ref`` of the generalised and JFO convergence tests."""
    return -divergence(grid, couette_flux(fg, u1, u2), jnp.zeros(fg.hy.shape[1:], fg.hx.dtype))

"""The five-point conductance stencil on a tensor-product lattice of cells (p = 0 beyond the
boundary): the operator that the multigrid preconditioner coarsens and relaxes, and that the
finite volumes of the Reynolds solvers assemble (:mod:`jaxwear._macro.finite_volume`).

A cell field has shape `(ny, nx)`; x-face fields `(ny, nx + 1)` (face i is the left face of
cell i), y-face fields `(ny + 1, nx)`. With positive face conductances `Kx`, `Ky`
(m^3/(Pa s)) the operator is `(A p)_P = sum over the faces of P of K_f (p_P - p_neighbour)`
with `p_neighbour = 0` beyond a boundary face: symmetric positive definite. Only the
conductances and the field enter (no coordinates), so coarse levels reuse it as it is.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

__all__ = ["jumps_x", "jumps_y", "stencil_apply", "diffusion_diagonal", "diffusion_matrix_scipy"]


def jumps_x(p):
    """p_right - p_left on every x-face (boundary value 0), shape (ny, nx+1)."""
    pp = jnp.pad(p, ((0, 0), (1, 1)))
    return pp[:, 1:] - pp[:, :-1]


def jumps_y(p):
    """p_upper - p_lower on every y-face (boundary value 0), shape (ny+1, nx)."""
    pp = jnp.pad(p, ((1, 1), (0, 0)))
    return pp[1:, :] - pp[:-1, :]


@jax.jit
def stencil_apply(Kx, Ky, p) -> Float[Array, "ny nx"]:
    """Matrix-free SPD operator `A p` (m^3/s), p = 0 on the boundary.

    **Arguments:**

    - `Kx`: x-face conductances `(ny, nx + 1)`, `Ky`: y-face conductances `(ny + 1, nx)`,
      m^3/(Pa s), positive.
    - `p`: `(ny, nx)`, Pa.

    **Returns:** `(ny, nx)`, m^3/s.
    """
    fx = -Kx * jumps_x(p)
    fy = -Ky * jumps_y(p)
    return (fx[:, 1:] - fx[:, :-1]) + (fy[1:, :] - fy[:-1, :])


def diffusion_diagonal(Kx, Ky):
    """Diagonal of :func:`stencil_apply`, `(ny, nx)`, m^3/(Pa s)."""
    return Kx[:, 1:] + Kx[:, :-1] + Ky[1:, :] + Ky[:-1, :]


def diffusion_matrix_scipy(Kx, Ky):
    """The matrix of :func:`stencil_apply` as a `scipy.sparse` CSR matrix (host, numpy).

    Unknowns are numbered row-major, `k = j * nx + i`. Used as the reference discretisation
    for `scipy.sparse.linalg.spsolve`.
    """
    import scipy.sparse as sp

    Kx, Ky = np.asarray(Kx), np.asarray(Ky)
    ny, nx = Kx.shape[0], Ky.shape[1]
    n = nx * ny
    idx = np.arange(n).reshape(ny, nx)
    diag = (Kx[:, 1:] + Kx[:, :-1] + Ky[1:, :] + Ky[:-1, :]).ravel()
    rows, cols, vals = [idx.ravel()], [idx.ravel()], [diag]
    kxi = Kx[:, 1:-1]  # interior x-faces between (j, i-1) and (j, i)
    rows += [idx[:, :-1].ravel(), idx[:, 1:].ravel()]
    cols += [idx[:, 1:].ravel(), idx[:, :-1].ravel()]
    vals += [-kxi.ravel(), -kxi.ravel()]
    kyi = Ky[1:-1, :]
    rows += [idx[:-1, :].ravel(), idx[1:, :].ravel()]
    cols += [idx[1:, :].ravel(), idx[:-1, :].ravel()]
    vals += [-kyi.ravel(), -kyi.ravel()]
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )

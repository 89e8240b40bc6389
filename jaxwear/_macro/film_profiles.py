"""Velocity and stress profiles across a solved film (thesis B.16): ``u(z)``, ``v(z)`` by
quadrature of ``du/dz = phi(|tau|) tau_x``, ``dv/dz = phi(|tau|) tau_y`` from the workpiece,
with the stresses of :func:`~jaxwear._macro.film.film_state`.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from .film import FilmQuadrature, FilmState, _fluidity, _nodes, _safe_norm
from .film_inverse import film_rheology

__all__ = ["velocity_at", "film_profiles"]


def _velocity(rheology, tau_x0, tau_y0, gx, gy, u1, z, quadrature):
    """u(z), v(z) by quadrature of du/dz = phi tau_x on [0, z] (cut at z_m as the film is)."""
    xi_np, wi_np = quadrature.unit_rule()
    xi = jnp.asarray(xi_np)
    wi = jnp.asarray(wi_np)
    zz, ww = _nodes(z, gx, gy, tau_x0, tau_y0, xi, wi, quadrature.split)
    tx = gx[..., None] * zz + tau_x0[..., None]
    ty = gy[..., None] * zz + tau_y0[..., None]
    phi = _fluidity(rheology, _safe_norm(tx, ty))
    u = u1 + jnp.sum(ww * phi * tx, axis=-1)
    v = jnp.sum(ww * phi * ty, axis=-1)
    return u, v


def velocity_at(
    rheology: Any,
    state: FilmState,
    h: ArrayLike,
    gx: ArrayLike,
    gy: ArrayLike,
    u1: ArrayLike,
    z: ArrayLike,
    quadrature: FilmQuadrature = FilmQuadrature(),
) -> tuple[Array, Array]:
    """Fluid velocity ``(u(z), v(z))`` (m/s) at height `z` (m, ``0 <= z <= h``) in a solved film.

    B.16: ``u(z) = u1 + int_0^z phi tau_x dz'``, ``v(z) = int_0^z phi tau_y dz'``, by Gauss-Legendre
    on ``[0, z]`` with the points of `quadrature`. `state` is `film_state`'s result for the same
    `h`, `gx`, `gy`, `u1`; `z` broadcasts with `h` (e.g. ``h - R_d`` for the wear law, B.33).
    """
    h, gx, gy, z = jnp.broadcast_arrays(
        jnp.asarray(h, float), jnp.asarray(gx, float), jnp.asarray(gy, float), jnp.asarray(z, float)
    )
    z = jnp.clip(z, 0.0, h)
    rheology = film_rheology(rheology, quadrature.table_points)
    tx0 = jnp.broadcast_to(state.tau_x0, h.shape)
    ty0 = jnp.broadcast_to(state.tau_y0, h.shape)
    return _velocity(rheology, tx0, ty0, gx, gy, jnp.asarray(u1, float), z, quadrature)


def film_profiles(
    rheology: Any,
    state: FilmState,
    h: ArrayLike,
    gx: ArrayLike,
    gy: ArrayLike,
    u1: ArrayLike,
    n_heights: int = 33,
    quadrature: FilmQuadrature = FilmQuadrature(),
) -> dict[str, Array]:
    """Profiles across a solved film at ``n_heights`` equally spaced heights from 0 to h.

    **Returns:** a dict of arrays of shape ``shape + (n_heights,)``: ``z`` (m), ``u``, ``v`` (m/s),
    ``tau`` = ``|tau|`` (Pa), ``shear_rate`` (1/s) and ``viscosity`` (Pa s, apparent, ``1/phi``).
    """
    h, gx, gy = jnp.broadcast_arrays(
        jnp.asarray(h, float), jnp.asarray(gx, float), jnp.asarray(gy, float)
    )
    rheology = film_rheology(rheology, quadrature.table_points)
    frac = jnp.linspace(0.0, 1.0, n_heights)
    z = h[..., None] * frac
    tx = gx[..., None] * z + state.tau_x0[..., None]
    ty = gy[..., None] * z + state.tau_y0[..., None]
    tau = _safe_norm(tx, ty)
    phi = _fluidity(rheology, tau)

    def ex(a):
        return jnp.broadcast_to(a[..., None], z.shape)

    u, v = _velocity(
        rheology,
        ex(state.tau_x0),
        ex(state.tau_y0),
        ex(gx),
        ex(gy),
        jnp.asarray(u1, float),
        z,
        quadrature,
    )
    return {
        "z": z,
        "u": u,
        "v": v,
        "tau": tau,
        "shear_rate": tau * phi,
        "viscosity": 1.0 / phi,
    }

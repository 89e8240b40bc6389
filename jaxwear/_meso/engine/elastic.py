"""Numerical compression test of the bonded matrix: effective Young's modulus and Poisson ratio.

The matrix of rigid grains on node-pair springs is linear for small displacements (intact bonds,
gaps below ``delta_lim``), so the static compression test is one linear solve: the stiffness
``K = -dF/du`` of the free grains' (x, y, theta) is obtained with ``jax.jacfwd`` of the engine's
own bond forces at the reference configuration, and ``K u = f`` is solved for a uniform pressure
``p`` on the free surface. The strip is periodic in x and held by the base, so the test is
oedometric (plane strain, ``eps_xx = 0``):

- ``eps_yy`` = tributary-weighted mean vertical displacement of the surface / h_m;
- ``sigma_yy = -p``; ``sigma_xx = -(1 / (L h_m)) sum_c f_x l_x`` over the bond node pairs (the
  average stress of a granular assembly, ``f`` the force on body b of the pair, ``l`` the
  branch vector from a's centroid to b's, or from the base point to the grain's centroid);
- plane strain: ``sigma_xx / sigma_yy = nu / (1 - nu)`` and ``sigma_yy / eps_yy = M =
  E (1 - nu) / ((1 + nu)(1 - 2 nu))``.

Each node pair acts with its series stiffness ``k_s = k0 / (1 + k0 / k_e)`` (the interface in
series with the grain's spring, :class:`jaxwear.CZMParams`), normal and tangential alike, so
``E = c k_s d_m`` with one constant ``c`` of the packing.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..microstructure import Microstructure
from .model import LawSet, build_meso_model
from .state import initial_state
from .step import _bond_forces

__all__ = ["ElasticConstants", "compression_test"]


@dataclasses.dataclass(frozen=True)
class ElasticConstants:
    """Outcome of :func:`compression_test` (plane strain, SI).

    `youngs_modulus` Pa, `poisson_ratio` -, `oedometric_modulus` M Pa, `k0` Pa/m,
    `k_e` Pa/m (inf: no spring), `series_stiffness` ``k_s = k0 / (1 + k0 / k_e)`` Pa/m,
    `mean_diameter` m, `coefficient` = ``E / (k_s d_m)`` (-), `strain` eps_yy (-) under
    `pressure` Pa,
    `stress_yy` Pa: sigma_yy recovered from the bond forces and loads (equals ``-pressure``
    when the stress recovery that gives sigma_xx is right).
    """

    youngs_modulus: float
    poisson_ratio: float
    oedometric_modulus: float
    k0: float
    k_e: float
    series_stiffness: float
    mean_diameter: float
    coefficient: float
    strain: float
    pressure: float
    stress_yy: float


def _surface_edges(micro: Microstructure):
    """Per grain: length (m) and mean x (m) of its edges on the free surface."""
    v = np.asarray(micro.vertices)
    nv = np.asarray(micro.n_vertices)
    h = micro.thickness
    tol = 1e-9 * max(micro.length, h)
    length = np.zeros(micro.n_grains)
    xmid = np.zeros(micro.n_grains)
    for i in range(micro.n_grains):
        p = v[i, : nv[i]]
        q = np.roll(p, -1, axis=0)
        on = (np.abs(p[:, 1] - h) < tol) & (np.abs(q[:, 1] - h) < tol)
        ln = np.linalg.norm(q - p, axis=1) * on
        length[i] = ln.sum()
        xmid[i] = (0.5 * (p[:, 0] + q[:, 0]) * ln).sum() / max(ln.sum(), 1e-300)
    return length, xmid


def compression_test(
    micro: Microstructure, k0: float = 1e18, *, k_e: float = math.inf, pressure: float = 1e6
) -> ElasticConstants:
    """Effective elastic constants of the bonded matrix by a static oedometric compression.

    **Arguments:**

    - `micro`: the :class:`jaxwear.Microstructure` (periodic in x, bonded to the base).
    - `k0`: bond (interface) stiffness per unit interface, Pa/m.
    - `k_e`: stiffness of the grains' elastic spring in series, Pa/m (default inf: none).
    - `pressure`: pressure on the free surface, Pa (small: the response is linear).

    **Returns:** :class:`ElasticConstants`.
    """
    from ..contact.czm import CZMParams

    # a strength that keeps every bond in its elastic range (p_lim >> pressure)
    p_lim = max(1e-3 * k0 * 2e-9, 1e3 * pressure)
    laws = LawSet(
        bond=CZMParams(k0=k0, p_lim=p_lim, delta_res=2.5 * p_lim / k0, dD_f_n=0.0, k_e=k_e)
    )
    k_s = float(laws.bond.series_stiffness)
    model = build_meso_model(micro, None, laws=laws, dt=1.0)
    state = initial_state(model)
    n = micro.n_grains
    ref = state.position

    def force(u):
        s = eqx.tree_at(lambda s: (s.position, s.angle), state, (ref + u[:, :2], u[:, 2]))
        f, ra, rb, base, bi, _ = _bond_forces(model, s)
        F = jnp.zeros((n, 2)).at[model.bond_a].add(f)
        T = jnp.zeros(n).at[model.bond_a].add(ra[:, 0] * f[:, 1] - ra[:, 1] * f[:, 0])
        fb = jnp.where(base[:, None], 0.0, -f)
        F = F.at[bi].add(fb)
        T = T.at[bi].add(rb[:, 0] * fb[:, 1] - rb[:, 1] * fb[:, 0])
        return jnp.concatenate([F, T[:, None]], axis=1).reshape(-1)

    u0 = jnp.zeros((n, 3))
    Kmat = -jax.jit(jax.jacfwd(lambda x: force(x.reshape(n, 3))))(u0.reshape(-1))
    ls, xs = _surface_edges(micro)
    c = np.asarray(micro.centroid)
    fext = np.zeros((n, 3))
    fext[:, 1] = -pressure * ls
    fext[:, 2] = (xs - c[:, 0]) * (-pressure * ls)
    u = np.linalg.solve(np.asarray(Kmat), fext.reshape(-1)).reshape(n, 3)
    uy_surf = u[:, 1] + u[:, 2] * (xs - c[:, 0])
    eps = float(np.sum(uy_surf * ls) / np.sum(ls) / micro.thickness)
    # average horizontal stress from the bond forces of the linear solution (the forces' first
    # order in u about the unloaded reference, with its branch vectors: the same linear theory
    # as the solve, so that sigma_yy comes back to rounding however soft the pairs are)
    def bond_force(x):
        s = eqx.tree_at(lambda s: (s.position, s.angle), state, (ref + x[:, :2], x[:, 2]))
        return _bond_forces(model, s)[0]

    f = np.asarray(jax.jvp(bond_force, (u0,), (jnp.asarray(u),))[1])
    _, _, _, base, bi, _ = _bond_forces(model, state)
    a_idx = np.asarray(model.bond_a)
    pos = np.asarray(state.position)
    shift = np.asarray(model.bond_shift)
    base = np.asarray(base)
    cb = pos[np.asarray(bi)] + np.c_[shift, 0 * shift]
    Pbase = np.asarray(model.bond_rb)
    area = micro.length * micro.thickness

    def love(i):  # -(1/A) sum f_i l_i over the node pairs and the surface loads
        br = np.where(base, pos[a_idx, i] - Pbase[:, i], cb[:, i] - pos[a_idx, i])
        return -float(np.sum(np.where(base, f[:, i] * br, -f[:, i] * br))) / area

    sxx = love(0)
    # the same average for sigma_yy, with the surface loads (branch centroid -> surface), must
    # give back -p: a check of the stress recovery
    syy_check = love(1) + float(np.sum(fext[:, 1] * (micro.thickness - pos[:, 1]))) / area
    syy = -pressure
    r = sxx / syy
    nu = r / (1 + r)
    M = syy / eps
    E = M * (1 + nu) * (1 - 2 * nu) / (1 - nu)
    dm = float(np.mean(np.asarray(micro.diameter)))
    return ElasticConstants(
        youngs_modulus=E,
        poisson_ratio=nu,
        oedometric_modulus=M,
        k0=float(k0),
        k_e=float(k_e),
        series_stiffness=k_s,
        mean_diameter=dm,
        coefficient=E / (k_s * dm),
        strain=eps,
        pressure=float(pressure),
        stress_yy=syy_check,
    )

"""Film integrals of a generalised-Newtonian thin film (Dowson; thesis B.16-B.22).

Across the film, ``z = 0`` is the workpiece (moving at ``u1`` along x) and ``z = h`` the segment
(moving at ``u2``). With a pressure gradient ``(gx, gy)`` the momentum balance (B.8) makes the shear
stress linear in z::

    tau_x(z) = gx z + a_x ,    tau_y(z) = gy z + a_y

where ``(a_x, a_y)`` is the stress at the workpiece. The shear rate is the inverse flow curve at
``|tau|``: ``du/dz = phi(|tau|) tau_x``, ``dv/dz = phi(|tau|) tau_y`` with the fluidity
``phi = 1/eta``. The no-slip conditions fix ``(a_x, a_y)``::

    R_x = int_0^h phi tau_x dz - (u2 - u1) = a_x F0 + gx F1 - (u2 - u1) = 0
    R_y = int_0^h phi tau_y dz             = a_y F0 + gy F1           = 0

with ``Fk = int_0^h z^k phi dz``. So ``a_x = (u2 - u1)/F0 - gx F1/F0``, ``a_y = -gy F1/F0`` - the
DESIGN.md §2 form - but ``F0`` and ``F1`` depend on ``(a_x, a_y)`` through ``phi``: a 2-vector root
problem at every film point. ``R`` is the gradient of a strictly convex function of ``(a_x, a_y)``
(the film's complementary dissipation minus ``(u2 - u1) a_x``), so its Jacobian is symmetric
positive definite and Newton's direction is a descent direction of ``|R|^2``; jaxwear solves it with
Newton and a backtracking line search on ``|R|^2``, all film points at once, from the superposition
guess (exact Couette stress of the flow curve plus the exact Poiseuille wall stress ``-g h/2``, both
exact in their own limits) or a warm start. Gradients come from the implicit function theorem
(``jax.lax.custom_root``; the tangent system is block-diagonal with one 2x2 block per film point and
is solved in closed form), never by differentiating the iterations.

The flux per unit width (B.20)::

    q_x = h u2 - (u2 - u1) F1/F0 - gx S ,   q_y = -gy S ,
    S = F2 - F1^2/F0 = int (z - F1/F0)^2 phi dz

``S`` is computed in the centred form on the right, which has no cancellation. A Newtonian fluid
gives ``S = h^3/(12 eta)`` and ``F1/F0 = h/2``: the classical flux, to rounding, as soon as the
quadrature has two or more points.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._numerics.newton import backtracking
from .film_inverse import film_rheology

__all__ = [
    "FilmQuadrature",
    "FilmState",
    "film_state",
    "film_flux",
]


class _FilmNewtonState(eqx.Module):
    """Loop state of the pointwise Newton solve for the wall stresses."""

    k: Any  # steps taken
    a: tuple[Array, Array]  # wall stresses (tau_x0, tau_y0), Pa
    r: tuple[Array, Array]  # their residual, m/s
    scale: Array  # residual scale of each point
    done: Array  # points converged
    jac: Any  # dR/da at a (m/(Pa s)), or None (the reference path evaluates it in the step)


def _fluidity(rheology: Any, t: Array) -> Array:
    """Fluidity ``1/eta(|tau|)`` (1/(Pa s)) of a rheology prepared by `film_rheology`."""
    return rheology.fluidity(t)


def _safe_norm(x: Array, y: Array) -> Array:
    """``sqrt(x^2 + y^2)`` with a finite (zero) gradient at the origin (double-where)."""
    s = x * x + y * y
    pos = s > 0.0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, s, 1.0)), 0.0)


class FilmQuadrature(eqx.Module):
    """Gauss-Legendre quadrature across the film, and the per-point stress solve's settings.

    **Arguments:**

    - `n_points`: Gauss-Legendre points per panel (static, default 6). Two points integrate a
      Newtonian film exactly; a yield-stress or strongly shear-thinning film has a cusp or a plug
      where the stress changes sign, so more are used.
    - `n_panels`: equal panels per part of the film (static, default 1).
    - `split`: cut the film at the height of the smallest ``|tau|`` and integrate both parts
      separately (static, default True): the cusp/plug is then at a panel end. The rule has
      ``n_points * n_panels * (2 if split else 1)`` points in all.
    - `max_steps`: maximum Newton steps of the per-point stress solve (static).
    - `rtol`: relative tolerance of that solve (static); the residual (m/s) is compared with
      ``|u2 - u1| + int |tau| phi dz``.
    - `tangents`: how the Reynolds solves get the derivatives of a face film's flux with
      respect to its pressure gradient (static): ``"linearise"`` (default: one film solve,
      linearised once, its tangent map applied to ``gx`` and ``gy``) or ``"per_direction"``
      (one forward derivative, hence one film solve, per direction; the reference).
    - `newton`: the per-point Newton step (static): ``"fused"`` (default: each line-search
      trial evaluates the residual with its 2x2 Jacobian, so an accepted trial brings the
      next step's Jacobian, one film evaluation per step) or ``"reference"`` (the Jacobian
      evaluated at the start of every step, the trials without it: two evaluations per step).
      Both take the same iterates.
    - `table_points`: stresses of the tabulated inverse of a Papanastasiou flow curve
      (:mod:`jaxwear._macro.film_inverse`; static, default 16385, >= 2). The table sets where
      the Newton polish of each inversion starts, not the converged fluidity.

    The options and what each saved are measured in docs/reynolds_generalised.md ("Speed of
    the slurry solve: profile and designs").
    """

    n_points: int = eqx.field(static=True, default=6)
    n_panels: int = eqx.field(static=True, default=1)
    split: bool = eqx.field(static=True, default=True)
    max_steps: int = eqx.field(static=True, default=60)
    rtol: float = eqx.field(static=True, default=1e-12)
    tangents: str = eqx.field(static=True, default="linearise")
    newton: str = eqx.field(static=True, default="fused")
    table_points: int = eqx.field(static=True, default=16385)

    def __check_init__(self):
        if self.table_points < 2:
            raise ValueError(
                f"FilmQuadrature.table_points = {self.table_points} must be >= 2 (default 16385)"
            )
        if self.newton not in ("fused", "reference"):
            raise ValueError(
                f"FilmQuadrature.newton = {self.newton!r}; valid: 'fused' (default) or 'reference'"
            )
        if self.tangents not in ("linearise", "per_direction"):
            raise ValueError(
                f"FilmQuadrature.tangents = {self.tangents!r}; valid: 'linearise' (default) or "
                "'per_direction'"
            )
        if self.n_points < 1 or self.n_panels < 1:
            raise ValueError(
                f"FilmQuadrature needs n_points >= 1 and n_panels >= 1, got n_points = "
                f"{self.n_points}, n_panels = {self.n_panels}"
            )

    def unit_rule(self) -> tuple[np.ndarray, np.ndarray]:
        """Nodes and weights on [0, 1] (numpy, shape ``(n_points * n_panels,)``)."""
        x, w = np.polynomial.legendre.leggauss(self.n_points)
        x = 0.5 * (x + 1.0)
        w = 0.5 * w
        k = np.arange(self.n_panels)[:, None]
        nodes = (k + x[None, :]) / self.n_panels
        weights = np.broadcast_to(w[None, :] / self.n_panels, nodes.shape)
        return nodes.reshape(-1), weights.reshape(-1)


class FilmState(eqx.Module):
    """The solved film at each point (all arrays share the broadcast shape of the inputs).

    - `tau_x0`, `tau_y0`: shear stress at the workpiece ``z = 0`` (Pa).
    - `F0` (m/(Pa s)), `F1` (m^2/(Pa s)), `S` = ``F2 - F1^2/F0`` (m^3/(Pa s)): film integrals.
    - `qx`, `qy`: flux per unit width (m^2/s).
    - `residual`: relative residual of the stress solve (-), `converged`: bool.
    """

    tau_x0: Array
    tau_y0: Array
    F0: Array
    F1: Array
    S: Array
    qx: Array
    qy: Array
    residual: Array
    converged: Array

    @property
    def z_zero(self) -> Array:
        """``F1/F0`` (m): the height where the pressure-driven part of the stress vanishes."""
        return self.F1 / self.F0

    @property
    def F2(self) -> Array:
        """``F2 = S + F1^2/F0`` (m^3/(Pa s))."""
        return self.S + self.F1**2 / self.F0


def _nodes(h, gx, gy, ax, ay, xi, wi, split):
    """Quadrature nodes ``z`` and weights (m) across the film, shape ``h.shape + (N,)``.

    With ``split`` the film is cut at ``z_m``, the height of the smallest ``|tau|`` (where the
    stress changes sign in 1D): the integrand ``phi(|tau(z)|)`` has a cusp or a plug there
    (``|tau|^(1/n - 1)``, yield plateau), which Gauss-Legendre resolves far better at a panel end
    than inside a panel. The cut moves with the unknowns; the integral does not depend on it.
    """
    if not split:
        return h[..., None] * xi, h[..., None] * wi
    g2 = gx * gx + gy * gy
    pos = g2 > 0
    zm = jnp.where(pos, -(gx * ax + gy * ay) / jnp.where(pos, g2, 1.0), 0.0)
    zm = jnp.clip(zm, 0.0, h)
    lo = zm[..., None] * xi
    hi = zm[..., None] + (h - zm)[..., None] * xi
    z = jnp.concatenate([lo, hi], axis=-1)
    w = jnp.concatenate([zm[..., None] * wi, (h - zm)[..., None] * wi], axis=-1)
    return z, w


def _evaluate(rheology, h, gx, gy, du, a, xi, wi, split, jacobian=False):
    """Residual ``R`` (m/s), the velocity scale ``|du| + int |tau| phi`` and, optionally, the
    per-point 2x2 Jacobian ``dR/da`` (m/(Pa s)) at fixed nodes."""
    ax, ay = a
    z, w = _nodes(h, gx, gy, jax.lax.stop_gradient(ax), jax.lax.stop_gradient(ay), xi, wi, split)
    tx = gx[..., None] * z + ax[..., None]
    ty = gy[..., None] * z + ay[..., None]
    t = _safe_norm(tx, ty)
    if jacobian:
        phi, dphi = jax.jvp(lambda s: _fluidity(rheology, s), (t,), (jnp.ones_like(t),))
    else:
        phi = _fluidity(rheology, t)
    F0 = jnp.sum(w * phi, axis=-1)
    F1 = jnp.sum(w * z * phi, axis=-1)
    r = (ax * F0 + gx * F1 - du, ay * F0 + gy * F1)
    scale = jnp.abs(du) + jnp.sum(w * t * phi, axis=-1)
    if not jacobian:
        return r, scale
    pos = t > 0
    c = jnp.where(pos, dphi / jnp.where(pos, t, 1.0), 0.0)
    jxx = F0 + jnp.sum(w * c * tx * tx, axis=-1)
    jyy = F0 + jnp.sum(w * c * ty * ty, axis=-1)
    jxy = jnp.sum(w * c * tx * ty, axis=-1)
    return r, scale, ((jxx, jxy), (jxy, jyy))


def _moments(rheology, h, gx, gy, ax, ay, xi, wi, split):
    """F0, F1, the centred ``S = int (z - F1/F0)^2 phi dz`` and the velocity scale."""
    z, w = _nodes(h, gx, gy, ax, ay, xi, wi, split)
    tx = gx[..., None] * z + ax[..., None]
    ty = gy[..., None] * z + ay[..., None]
    t = _safe_norm(tx, ty)
    phi = _fluidity(rheology, t)
    F0 = jnp.sum(w * phi, axis=-1)
    F1 = jnp.sum(w * z * phi, axis=-1)
    zbar = F1 / F0
    S = jnp.sum(w * (z - zbar[..., None]) ** 2 * phi, axis=-1)
    V = jnp.sum(w * t * phi, axis=-1)
    return F0, F1, S, V


def _solve2(j, r):
    """Solve the per-point 2x2 systems ``j x = r``; ``j = ((jxx, jxy), (jyx, jyy))``."""
    (jxx, jxy), (jyx, jyy) = j
    rx, ry = r
    det = jxx * jyy - jxy * jyx
    det = jnp.where(det == 0.0, jnp.finfo(det.dtype).tiny, det)
    return ((jyy * rx - jxy * ry) / det, (jxx * ry - jyx * rx) / det)


def _jacobian_blocks(lin, shape, dtype):
    """Columns of a block-diagonal (one 2x2 block per point) linear map ``lin``."""
    one = jnp.ones(shape, dtype)
    zero = jnp.zeros(shape, dtype)
    cx = lin((one, zero))
    cy = lin((zero, one))
    return ((cx[0], cy[0]), (cx[1], cy[1]))


def _initial_guess(rheology, h, gx, gy, du):
    """Superposition guess: Couette stress of the flow curve plus the Poiseuille wall stress."""
    rate = jnp.abs(du) / h
    tau_c = jnp.sign(du) * rheology.stress(rate)
    return (tau_c - 0.5 * gx * h, -0.5 * gy * h)


def _solve_stresses(rheology, h, gx, gy, du, a0, xi, wi, quadrature):
    """The wall stresses ``(tau_x0, tau_y0)`` (Pa) that solve the no-slip conditions at every
    point: pointwise Newton with an analytic 2x2 Jacobian and backtracking on ``|R|^2``, from
    `a0` (no custom derivative: `film_state` wraps it in ``jax.lax.custom_root``)."""
    split = quadrature.split
    rtol = quadrature.rtol

    # The fused step (default) evaluates the residual and its Jacobian together at every
    # trial, so the accepted trial brings the next step's Jacobian: one film evaluation per
    # Newton step. The reference path evaluates the Jacobian at the start of each step and
    # the trials without it (two evaluations per step); both take the same iterates.
    fused = quadrature.newton == "fused"

    def cond(st: _FilmNewtonState):
        return (st.k < quadrature.max_steps) & ~jnp.all(st.done)

    def body(st: _FilmNewtonState):
        a, done = st.a, st.done
        if fused:
            r, jac = st.r, st.jac
        else:
            r, _, jac = _evaluate(rheology, h, gx, gy, du, a, xi, wi, split, jacobian=True)
        d = _solve2(jac, r)
        d = (-d[0], -d[1])
        m0 = r[0] ** 2 + r[1] ** 2

        # Backtracking, point by point (Armijo on |R|^2, whose slope along the Newton step
        # is -2|R|^2); a point without an accepted trial keeps its iterate.
        def evaluate(t):
            trial = (a[0] + t * d[0], a[1] + t * d[1])
            if fused:
                rt, sc_t, jac_t = _evaluate(
                    rheology, h, gx, gy, du, trial, xi, wi, split, jacobian=True
                )
                return rt[0] ** 2 + rt[1] ** 2, (trial, rt, sc_t, jac_t)
            rt, sc_t = _evaluate(rheology, h, gx, gy, du, trial, xi, wi, split)
            return rt[0] ** 2 + rt[1] ** 2, (trial, rt, sc_t)

        keep = (a, r, jnp.ones(h.shape, h.dtype)) + ((jac,) if fused else ())
        ls = backtracking(evaluate, m0, keep, max_trials=50, accepted=done)
        new = jax.tree_util.tree_map(lambda q, p: jnp.where(ls.accepted, q, p), ls.out, keep)
        a_new, r_new, sc_new = new[:3]
        rel = jnp.sqrt(r_new[0] ** 2 + r_new[1] ** 2) / jnp.where(sc_new > 0, sc_new, 1.0)
        step = jnp.sqrt((a_new[0] - a[0]) ** 2 + (a_new[1] - a[1]) ** 2)
        size = jnp.sqrt(a_new[0] ** 2 + a_new[1] ** 2)
        done_new = done | (rel <= rtol) | (step <= 1e-15 * size)
        return _FilmNewtonState(
            k=st.k + 1,
            a=a_new,
            r=r_new,
            scale=sc_new,
            done=done_new,
            jac=new[3] if fused else None,
        )

    if fused:
        r0, sc0, jac0 = _evaluate(rheology, h, gx, gy, du, a0, xi, wi, split, jacobian=True)
    else:
        r0, sc0 = _evaluate(rheology, h, gx, gy, du, a0, xi, wi, split)
        jac0 = None
    rel0 = jnp.sqrt(r0[0] ** 2 + r0[1] ** 2) / jnp.where(sc0 > 0, sc0, 1.0)
    done0 = rel0 <= rtol
    init = _FilmNewtonState(k=0, a=a0, r=r0, scale=sc0, done=done0, jac=jac0)
    return jax.lax.while_loop(cond, body, init).a


def _film_inputs(rheology, h, gx, gy, u1, u2, quadrature):
    """What every film evaluation starts from: the film's rheology (tabulated per
    `quadrature`), `h`, `gx`, `gy` broadcast together, the wall speed difference ``u2 - u1``
    at their shape (m/s), and the unit quadrature rule ``(xi, wi)``."""
    rheology = film_rheology(rheology, quadrature.table_points)
    h, gx, gy = jnp.broadcast_arrays(
        jnp.asarray(h, float), jnp.asarray(gx, float), jnp.asarray(gy, float)
    )
    du = jnp.broadcast_to(jnp.asarray(u2, float) - jnp.asarray(u1, float), h.shape)
    xi_np, wi_np = quadrature.unit_rule()
    return rheology, h, gx, gy, du, jnp.asarray(xi_np), jnp.asarray(wi_np)


def film_state(
    rheology: Any,
    h: Float[ArrayLike, "*shape"],
    gx: Float[ArrayLike, "*shape"],
    gy: Float[ArrayLike, "*shape"],
    u1: Float[ArrayLike, ""],
    u2: Float[ArrayLike, ""],
    quadrature: FilmQuadrature = FilmQuadrature(),
    guess: tuple[Float[Array, "*shape"], Float[Array, "*shape"]] | None = None,
) -> FilmState:
    """Solve the film at every point: wall stress, film integrals and flux.

    **Arguments:**

    - `rheology`: a rheology with ``fluidity(|tau|)`` (1/(Pa s)) and ``stress(shear_rate)`` (Pa).
    - `h`: film thickness (m), any shape; `gx`, `gy`: pressure gradient (Pa/m), broadcast with
      `h`; `u1`, `u2`: x-velocity of the workpiece (z = 0) and of the segment (z = h) (m/s).
    - `quadrature`: the `FilmQuadrature` across the film.
    - `guess`: optional warm start ``(tau_x0, tau_y0)`` (Pa), e.g. the previous Newton iterate.

    **Returns:** a `FilmState` (shapes: the broadcast shape of `h`, `gx`, `gy`).
    """
    rheology, h, gx, gy, du, xi, wi = _film_inputs(rheology, h, gx, gy, u1, u2, quadrature)
    u2b = jnp.broadcast_to(jnp.asarray(u2, float), h.shape)
    split = quadrature.split
    if guess is None:
        guess = _initial_guess(rheology, h, gx, gy, du)
    guess = tuple(
        jax.lax.stop_gradient(jnp.broadcast_to(jnp.asarray(g, float), h.shape)) for g in guess
    )
    rtol = quadrature.rtol

    def f(a):
        z, w = _nodes(h, gx, gy, a[0], a[1], xi, wi, split)
        tx = gx[..., None] * z + a[0][..., None]
        ty = gy[..., None] * z + a[1][..., None]
        phi = _fluidity(rheology, _safe_norm(tx, ty))
        F0 = jnp.sum(w * phi, axis=-1)
        F1 = jnp.sum(w * z * phi, axis=-1)
        return (a[0] * F0 + gx * F1 - du, a[1] * F0 + gy * F1)

    def solve(fun, a0):
        del fun  # the same residual, evaluated with its analytic Jacobian
        return _solve_stresses(rheology, h, gx, gy, du, a0, xi, wi, quadrature)

    def tangent_solve(lin, y):
        jac = _jacobian_blocks(lin, h.shape, h.dtype)
        return _solve2(jac, y)

    ax, ay = jax.lax.custom_root(f, guess, solve, tangent_solve)
    F0, F1, S, V = _moments(rheology, h, gx, gy, ax, ay, xi, wi, split)
    rx = ax * F0 + gx * F1 - du
    ry = ay * F0 + gy * F1
    scale = jnp.abs(du) + V
    rel = jax.lax.stop_gradient(jnp.sqrt(rx**2 + ry**2) / jnp.where(scale > 0, scale, 1.0))
    converged = jnp.isfinite(rel) & (rel <= jnp.maximum(1e3 * rtol, 1e-9))
    zbar = F1 / F0
    qx = h * u2b - du * zbar - gx * S
    qy = -gy * S
    return FilmState(ax, ay, F0, F1, S, qx, qy, rel, converged)


def film_flux(
    rheology: Any,
    h: ArrayLike,
    gx: ArrayLike,
    gy: ArrayLike,
    u1: ArrayLike,
    u2: ArrayLike,
    quadrature: FilmQuadrature = FilmQuadrature(),
) -> tuple[Array, Array]:
    """Flux per unit width ``(q_x, q_y)`` (m^2/s) of the film; arguments as `film_state`."""
    st = film_state(rheology, h, gx, gy, u1, u2, quadrature)
    return st.qx, st.qy


class FilmBlocks(eqx.Module):
    """The film at given wall stresses (not solved), with its derivatives in closed form.

    Evaluated at fixed quadrature nodes (those of the given stresses) from the fluidity and its
    derivative at each node, ``K_ij = phi delta_ij + (phi'(|tau|)/|tau|) tau_i tau_j``
    (the derivative of the shear-rate vector ``phi tau`` with respect to the stress vector):

    - `r`: no-slip residuals ``(R_x, R_y)`` (m/s), ``R_i = int phi tau_i dz - (u2 - u1) [i = x]``;
      `scale`: ``|u2 - u1| + int |tau| phi dz`` (m/s).
    - `q`: flux ``(q_x, q_y)`` (m^2/s), ``q_i = h u1 [i = x] + int (h - z) phi tau_i dz`` (equal to
      the centred form of `film_state` where ``R = 0``).
    - `dr_da[i][j] = int K_ij dz` (m/(Pa s)), `dr_dg[i][j] = int z K_ij dz` (m^2/(Pa s)),
      `dq_da[i][j] = int (h - z) K_ij dz` (m^2/(Pa s)), `dq_dg[i][j] = int (h - z) z K_ij dz`
      (m^3/(Pa s)): derivatives with respect to the wall stresses ``a = (tau_x0, tau_y0)`` and the
      pressure gradient ``g = (gx, gy)``.

    The derivatives are those of the discrete quadrature: with the split (``FilmQuadrature.
    split``) the nodes move with the cut height ``z_m(a, g)``, and that motion is added
    (:func:`_moving_cut`; without it the tangents of the SF 32 % film are off by up to 7e-4
    relative, the integrand's derivative being sharper than the integrand at the yield
    transition). At a solved film the implicit flux tangent is ``dq/dg - dq/da (dr/da)^-1
    dr/dg`` (:func:`condense`), equal to the forward derivative through `film_state`'s
    ``custom_root`` to ~1e-12 relative, with no derivative of the solve itself.
    """

    r: tuple[Array, Array]
    scale: Array
    q: tuple[Array, Array]
    dr_da: tuple[tuple[Array, Array], tuple[Array, Array]]
    dr_dg: tuple[tuple[Array, Array], tuple[Array, Array]]
    dq_da: tuple[tuple[Array, Array], tuple[Array, Array]]
    dq_dg: tuple[tuple[Array, Array], tuple[Array, Array]]

    @property
    def relative_residual(self) -> Array:
        """``|R| / scale`` (-) at every point."""
        return jnp.sqrt(self.r[0] ** 2 + self.r[1] ** 2) / jnp.where(
            self.scale > 0, self.scale, 1.0
        )


def film_blocks(
    rheology: Any,
    h: Float[ArrayLike, "*shape"],
    gx: Float[ArrayLike, "*shape"],
    gy: Float[ArrayLike, "*shape"],
    u1: Float[ArrayLike, ""],
    u2: Float[ArrayLike, ""],
    stresses: tuple[Float[Array, "*shape"], Float[Array, "*shape"]],
    quadrature: FilmQuadrature = FilmQuadrature(),
    solve: bool = False,
    compact: bool = False,
) -> tuple[tuple[Array, Array], FilmBlocks]:
    """The film at the wall `stresses` ``(tau_x0, tau_y0)`` (Pa): residual, flux and their
    derivatives in closed form (:class:`FilmBlocks`), one evaluation of the fluidity and its
    derivative at the quadrature nodes. Not differentiable (the Reynolds Newton iterations use
    it; their gradients are implicit, through `film_state`).

    With `solve` (static), the stresses are first solved for (the pointwise Newton of
    `film_state`, started from `stresses`). With `compact` (static; needs the split), the part
    of a film beyond its cut is evaluated only where the cut lies inside the film: where the
    stress keeps its sign across the film (near-Couette flow, ~3/4 of the face points of the
    thesis case) the cut is clipped to a wall, that part is empty and contributes exactly zero,
    so skipping it changes nothing but the cost (the points with a cut are gathered, in chunks
    of a quarter of the points, and their sums scattered back). Other arguments as `film_state`.

    **Returns:** ``(stresses, blocks)``: the stresses evaluated (solved ones with `solve`) and
    the :class:`FilmBlocks` there.
    """
    rheology, h, gx, gy, du, xi, wi = _film_inputs(rheology, h, gx, gy, u1, u2, quadrature)
    u1b = jnp.broadcast_to(jnp.asarray(u1, float), h.shape)
    ax, ay = (jnp.broadcast_to(jnp.asarray(s, float), h.shape) for s in stresses)
    if solve:
        ax, ay = _solve_stresses(rheology, h, gx, gy, du, (ax, ay), xi, wi, quadrature)
    if compact and quadrature.split:
        return (ax, ay), _blocks_compact(rheology, h, gx, gy, du, u1b, ax, ay, xi, wi)
    z, w = _nodes(h, gx, gy, ax, ay, xi, wi, quadrature.split)
    tx = gx[..., None] * z + ax[..., None]
    ty = gy[..., None] * z + ay[..., None]
    t = _safe_norm(tx, ty)
    phi, dphi = jax.jvp(lambda s: _fluidity(rheology, s), (t,), (jnp.ones_like(t),))
    pos = t > 0
    c = jnp.where(pos, dphi / jnp.where(pos, t, 1.0), 0.0)
    kxx = phi + c * tx * tx
    kxy = c * tx * ty
    kyy = phi + c * ty * ty
    wz = w * z
    wl = w * (h[..., None] - z)
    wlz = wl * z

    def block(weight):
        sxx = jnp.sum(weight * kxx, axis=-1)
        sxy = jnp.sum(weight * kxy, axis=-1)
        syy = jnp.sum(weight * kyy, axis=-1)
        return ((sxx, sxy), (sxy, syy))

    r = (jnp.sum(w * phi * tx, axis=-1) - du, jnp.sum(w * phi * ty, axis=-1))
    scale = jnp.abs(du) + jnp.sum(w * t * phi, axis=-1)
    q = (h * u1b + jnp.sum(wl * phi * tx, axis=-1), jnp.sum(wl * phi * ty, axis=-1))
    A, B, C, D = block(w), block(wz), block(wl), block(wlz)
    if quadrature.split:
        A, B, C, D = _moving_cut(h, gx, gy, ax, ay, z, w, xi, wi, phi, kxx, kxy, kyy, tx, ty,
                                 (A, B, C, D))
    return (ax, ay), FilmBlocks(r, scale, q, A, B, C, D)


def _moving_cut(h, gx, gy, ax, ay, z, w, xi, wi, phi, kxx, kxy, kyy, tx, ty, blocks):
    """Add to the fixed-node derivatives the motion of the split height ``z_m = -(g . a) /
    |g|^2`` (the nodes and weights of both parts move with it), so that the blocks are the exact
    derivatives of the discrete quadrature: ``dQ/dz_m = sum (dw/dz_m f + w dz/dz_m f')`` with
    ``f' = df/dz`` at fixed (a, g), times ``dz_m/da``, ``dz_m/dg`` (zero where the cut is clipped
    to a wall)."""
    g2 = gx * gx + gy * gy
    pos = g2 > 0
    g2s = jnp.where(pos, g2, 1.0)
    zm_raw = -(gx * ax + gy * ay) / g2s
    active = pos & (zm_raw > 0.0) & (zm_raw < h)
    zm = jnp.clip(zm_raw, 0.0, h)
    dzdm = jnp.concatenate([xi, 1.0 - xi])  # dz/dz_m of the lower, upper nodes
    dwdm = jnp.concatenate([wi, -wi])  # dw/dz_m
    hz = h[..., None] - z
    kg = (kxx * gx[..., None] + kxy * gy[..., None], kxy * gx[..., None] + kyy * gy[..., None])
    ft = (phi * tx, phi * ty)
    m_r = tuple(jnp.sum(dwdm * ft[i] + w * dzdm * kg[i], axis=-1) for i in range(2))
    m_q = tuple(
        jnp.sum(dwdm * hz * ft[i] + w * dzdm * (hz * kg[i] - ft[i]), axis=-1) for i in range(2)
    )
    da = (jnp.where(active, -gx / g2s, 0.0), jnp.where(active, -gy / g2s, 0.0))
    dg = (
        jnp.where(active, -(ax + 2.0 * zm * gx) / g2s, 0.0),
        jnp.where(active, -(ay + 2.0 * zm * gy) / g2s, 0.0),
    )
    A, B, C, D = blocks

    def add(M, m, d):
        return tuple(tuple(M[i][j] + m[i] * d[j] for j in range(2)) for i in range(2))

    return add(A, m_r, da), add(B, m_r, dg), add(C, m_q, da), add(D, m_q, dg)


def _panel_sums(rheology, h, gx, gy, ax, ay, z0, length, xi, wi, lower):
    """The integrals of :class:`FilmBlocks` over one part ``[z0, z0 + length]`` of the film
    (`lower`: the part below the cut, whose length is the cut height; else the part above it),
    with their derivatives with respect to the cut height (``m_r``, ``m_q``)."""
    z = z0[..., None] + length[..., None] * xi
    w = length[..., None] * wi
    dzdm = xi if lower else 1.0 - xi
    dwdm = wi if lower else -wi
    tx = gx[..., None] * z + ax[..., None]
    ty = gy[..., None] * z + ay[..., None]
    t = _safe_norm(tx, ty)
    phi, dphi = jax.jvp(lambda s: _fluidity(rheology, s), (t,), (jnp.ones_like(t),))
    pos = t > 0
    c = jnp.where(pos, dphi / jnp.where(pos, t, 1.0), 0.0)
    kxx = phi + c * tx * tx
    kxy = c * tx * ty
    kyy = phi + c * ty * ty
    hz = h[..., None] - z
    ft = (phi * tx, phi * ty)
    kg = (kxx * gx[..., None] + kxy * gy[..., None], kxy * gx[..., None] + kyy * gy[..., None])
    out = []
    for weight in (w, w * z, w * hz, w * hz * z):
        out += [jnp.sum(weight * k, axis=-1) for k in (kxx, kxy, kyy)]
    out += [jnp.sum(w * ft[0], axis=-1), jnp.sum(w * ft[1], axis=-1)]
    out += [jnp.sum(w * t * phi, axis=-1)]
    out += [jnp.sum(w * hz * ft[0], axis=-1), jnp.sum(w * hz * ft[1], axis=-1)]
    out += [jnp.sum(dwdm * ft[i] + w * dzdm * kg[i], axis=-1) for i in range(2)]
    out += [jnp.sum(dwdm * hz * ft[i] + w * dzdm * (hz * kg[i] - ft[i]), axis=-1)
            for i in range(2)]
    return jnp.stack(out)


def _blocks_compact(rheology, h, gx, gy, du, u1b, ax, ay, xi, wi):
    """:class:`FilmBlocks` with the part above the cut evaluated only where the cut lies inside
    the film (`film_blocks` with ``compact``)."""
    shape = h.shape
    h, gx, gy, ax, ay, du, u1b = (a.reshape(-1) for a in (h, gx, gy, ax, ay, du, u1b))
    n = h.shape[0]
    g2 = gx * gx + gy * gy
    pos = g2 > 0
    g2s = jnp.where(pos, g2, 1.0)
    zm_raw = jnp.where(pos, -(gx * ax + gy * ay) / g2s, 0.0)
    active = pos & (zm_raw > 0.0) & (zm_raw < h)
    zm = jnp.clip(zm_raw, 0.0, h)
    # Below the cut for every point (the whole film where the cut is clipped to a wall).
    zl = jnp.where(active, zm, h)
    sums = _panel_sums(rheology, h, gx, gy, ax, ay, jnp.zeros_like(h), zl, xi, wi, True)
    # Above the cut only where it is inside, in chunks of k points.
    k = max(-(-n // 4), 1)
    chunks = -(-n // k)
    count = jnp.sum(active)
    idx = jnp.nonzero(active, size=chunks * k, fill_value=0)[0]

    def cond(c):
        return c[0] * k < count

    def body(c):
        i, acc = c
        sel = jax.lax.dynamic_slice(idx, (i * k,), (k,))
        valid = (i * k + jnp.arange(k)) < count
        part = _panel_sums(
            rheology, h[sel], gx[sel], gy[sel], ax[sel], ay[sel], zm[sel], h[sel] - zm[sel],
            xi, wi, False
        )
        part = jnp.where(valid[None, :], part, 0.0)
        return i + 1, acc.at[:, sel].add(part)

    sums = jax.lax.while_loop(cond, body, (jnp.asarray(0), sums))[1]
    sums = sums.reshape((sums.shape[0],) + shape)
    h, gx, gy, ax, ay, du, u1b, zm = (a.reshape(shape) for a in (h, gx, gy, ax, ay, du, u1b, zm))
    active = active.reshape(shape)
    g2s = g2s.reshape(shape)
    blk = [((sums[3 * j], sums[3 * j + 1]), (sums[3 * j + 1], sums[3 * j + 2])) for j in range(4)]
    r = (sums[12] - du, sums[13])
    scale = jnp.abs(du) + sums[14]
    q = (h * u1b + sums[15], sums[16])
    m_r = (sums[17], sums[18])
    m_q = (sums[19], sums[20])
    da = (jnp.where(active, -gx / g2s, 0.0), jnp.where(active, -gy / g2s, 0.0))
    dg = (
        jnp.where(active, -(ax + 2.0 * zm * gx) / g2s, 0.0),
        jnp.where(active, -(ay + 2.0 * zm * gy) / g2s, 0.0),
    )

    def add(M, m, d):
        return tuple(tuple(M[i][j] + m[i] * d[j] for j in range(2)) for i in range(2))

    A, B, C, D = blk
    return FilmBlocks(r, scale, q, add(A, m_r, da), add(B, m_r, dg), add(C, m_q, da),
                      add(D, m_q, dg))


def condense(blocks: FilmBlocks):
    """Eliminate the wall stresses from the linearised film, point by point.

    With ``A = dr/da``, ``B = dr/dg``, ``C = dq/da``, ``D = dq/dg`` of `blocks`, the Newton
    correction of the stresses for a change ``dg`` of the pressure gradient is ``da = -A^-1 (R +
    B dg)``, and the flux changes by ``T dg + e`` with ``T = D - C A^-1 B`` (the implicit flux
    tangent, m^3/(Pa s)) and ``e = -C A^-1 R`` (m^2/s).

    **Returns:** ``(T, e, s, AB)``: `T[i][j]` = dq_i/dg_j, `e[i]`, ``s = A^-1 R`` (Pa) and
    ``AB = A^-1 B`` (columns per g direction: `AB[i][j]` = (A^-1 B)_ij, m), so that
    ``da = -(s + AB dg)``.
    """
    A = blocks.dr_da
    B = blocks.dr_dg
    C = blocks.dq_da
    D = blocks.dq_dg
    s = _solve2(A, blocks.r)
    c0 = _solve2(A, (B[0][0], B[1][0]))  # A^-1 B[:, 0]
    c1 = _solve2(A, (B[0][1], B[1][1]))  # A^-1 B[:, 1]
    AB = ((c0[0], c1[0]), (c0[1], c1[1]))
    T = tuple(
        tuple(D[i][j] - C[i][0] * AB[0][j] - C[i][1] * AB[1][j] for j in range(2))
        for i in range(2)
    )
    e = tuple(-(C[i][0] * s[0] + C[i][1] * s[1]) for i in range(2))
    return T, e, s, AB

"""Compact Levenberg–Marquardt for small dense least-squares problems (a few parameters).

Minimises ``F(theta) = 0.5 sum(r(theta)^2) / n_eff`` given ``r`` and its Jacobian ``J``
(forward mode: one pass per parameter, cheap for the 2–4 parameters of a flow curve). Each
step solves the damped normal equations

    (J^T J + mu diag(D)) delta = -J^T r,

``D`` the running maximum of ``diag(J^T J)`` (Moré's scaling: invariant to the units of the
parameters), floored at ``1e-30 max(D)`` so a parameter that the data do not see (a zero
Jacobian column) gets a zero step instead of a singular system. The damping follows Nielsen's
rule (Madsen, Nielsen & Tingleff, *Methods for non-linear least squares problems*, 2004,
Alg. 3.16): ``mu0 = tau max diag(J^T J)``; an accepted step (gain ratio ``rho > 0``) scales
``mu`` by ``max(1/3, 1 - (2 rho - 1)^3)``, a rejected one by ``nu`` (doubled at each
consecutive rejection). Near the optimum ``mu -> 0`` and the step is Gauss–Newton's:
quadratic convergence on small-residual problems, a few iterations on flow curves.

The loop is a ``lax.while_loop`` (jit- and vmap-able: under ``vmap`` it runs until every
member has stopped). It stops when ``||J^T r|| / n_eff < max(gtol, floor)`` (the gradient
norm of ``F``; ``floor`` the gradient change of a one-ulp move of the parameters,
:func:`gradient_floor`, so a tolerance below what float64 resolves still terminates),
when the residual or the iterate becomes non-finite, after ``max_steps`` steps, or when it
stalls: the proposed step no longer changes ``theta`` in floating point while the gradient is
still above ``gtol`` (then no further step can help). Near the optimum the decrease that a step
predicts can fall below the rounding of ``F`` (the gain ratio is then noise); such a step is
accepted when it lowers the gradient norm, which is what the stopping test measures.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, Bool, Float, Int

__all__ = ["gradient_floor", "levenberg_marquardt", "residual_and_jacobian"]

_EPS = float(jnp.finfo(jnp.float64).eps)


class _LMState(eqx.Module):
    """Loop state: iterate, residual and Jacobian there, damping, step count, stop flags."""

    theta: Float[Array, " P"]
    r: Float[Array, " N"]
    jac: Float[Array, "N P"]
    d: Float[Array, " P"]  # running maximum of diag(J^T J)
    mu: Float[Array, ""]
    nu: Float[Array, ""]
    step: Int[Array, ""]
    stalled: Bool[Array, ""]


def _spd_solve(a: Float[Array, "P P"], b: Float[Array, " P"]) -> Float[Array, " P"]:
    """``a^-1 b`` for a small symmetric positive-definite ``a``: Cholesky unrolled over the
    (static) size, so the solve fuses into a few element-wise kernels instead of LAPACK calls
    (a LAPACK call per step dominated a flow-curve fit's run time, measured). Sizes above 8
    use ``jnp.linalg.solve``."""
    p = a.shape[0]
    if p > 8:
        return jnp.linalg.solve(a, b)
    low = [[None] * p for _ in range(p)]
    for i in range(p):
        for j in range(i + 1):
            s = a[i, j] - sum((low[i][k] * low[j][k] for k in range(j)), start=0.0)
            low[i][j] = jnp.sqrt(s) if i == j else s / low[j][j]
    z = [None] * p
    for i in range(p):
        z[i] = (b[i] - sum((low[i][k] * z[k] for k in range(i)), start=0.0)) / low[i][i]
    x = [None] * p
    for i in reversed(range(p)):
        x[i] = (z[i] - sum((low[k][i] * x[k] for k in range(i + 1, p)), start=0.0)) / low[i][i]
    return jnp.stack(x)


def gradient_floor(theta: Float[Array, " P"], jac: Float[Array, "N P"], n_eff) -> Float[Array, ""]:
    """Rounding floor of ``||J^T r|| / n_eff`` near ``theta``: the gradient change that a one-ulp
    move of each parameter makes, ``4 || |J^T J| eps |theta| || / n_eff``. Below it the gradient
    is floating-point noise, so a stopping test asks for ``max(gtol, floor)``."""
    ulp = _EPS * jnp.abs(theta)
    return 4.0 * jnp.linalg.norm(jnp.abs(jac.T @ jac) @ ulp) / n_eff


def residual_and_jacobian(fn):
    """``theta -> (fn(theta), d fn / d theta)`` by forward mode (one pass per parameter)."""

    def rj(theta):
        jac, r = jax.jacfwd(lambda t: (fn(t), fn(t)), has_aux=True)(theta)
        return r, jac

    return rj


def levenberg_marquardt(
    fn: Callable[[Array], Array],
    theta0: Float[Array, " P"],
    *,
    n_eff: Float[Array, ""],
    gtol: Float[Array, ""],
    max_steps: int,
    tau: float = 1e-6,
) -> tuple[
    Float[Array, " P"], Float[Array, " N"], Float[Array, "N P"], Int[Array, ""], Bool[Array, ""]
]:
    """Minimise ``0.5 sum(fn(theta)^2) / n_eff`` from ``theta0`` (see module doc).

    **Arguments:** ``fn``: ``theta (P,) -> residuals (N,)``, pure; ``theta0``: start;
    ``n_eff``: number of genuine residuals (normalises the objective); ``gtol``: stop when
    ``||J^T r|| / n_eff < gtol``; ``max_steps``: step cap (accepted or rejected); ``tau``:
    initial damping relative to ``max diag(J^T J)``.

    **Returns:** ``(theta, r, J, steps, stalled)``: the last accepted iterate, its residual and
    Jacobian, the number of steps taken, and whether the loop stopped because it stalled.
    """
    rj = residual_and_jacobian(fn)
    r0, j0 = rj(theta0)
    d0 = jnp.sum(j0**2, axis=0)
    mu0 = tau * jnp.max(d0)
    mu0 = jnp.where(jnp.isfinite(mu0) & (mu0 > 0), mu0, 1.0)

    def gnorm(r, jac):
        return jnp.linalg.norm(jac.T @ r) / n_eff

    def cond(s: _LMState):
        finite = jnp.all(jnp.isfinite(s.r)) & jnp.all(jnp.isfinite(s.jac))
        tol = jnp.maximum(gtol, gradient_floor(s.theta, s.jac, n_eff))
        return (s.step < max_steps) & finite & ~s.stalled & (gnorm(s.r, s.jac) >= tol)

    def body(s: _LMState):
        a = s.jac.T @ s.jac
        g = s.jac.T @ s.r
        d = jnp.maximum(s.d, jnp.diag(a))
        d = jnp.maximum(d, 1e-30 * jnp.max(d))
        delta = _spd_solve(a + s.mu * jnp.diag(d), -g)
        theta_new = s.theta + delta
        r_new, jac_new = rj(theta_new)
        f_old = 0.5 * jnp.sum(s.r**2)
        f_new = 0.5 * jnp.sum(r_new**2)
        predicted = 0.5 * jnp.dot(delta, s.mu * d * delta - g)
        rho = (f_old - f_new) / jnp.where(predicted > 0, predicted, 1.0)
        # Near the optimum the predicted decrease falls below the rounding of F and rho is
        # noise: a step is then judged by the gradient it leads to instead.
        in_noise = predicted <= 64 * _EPS * f_old
        better_gradient = gnorm(r_new, jac_new) < gnorm(s.r, s.jac)
        finite = jnp.isfinite(f_new) & jnp.all(jnp.isfinite(jac_new))
        ok = finite & (predicted > 0) & ((rho > 0) | (in_noise & better_gradient))
        stalled = jnp.all(theta_new == s.theta) | ~jnp.all(jnp.isfinite(delta))
        rho = jnp.where(in_noise, 1.0, jnp.clip(rho, 0.0, 1.0))  # a step in the noise is a good one
        mu_ok = s.mu * jnp.maximum(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
        return _LMState(
            theta=jnp.where(ok, theta_new, s.theta),
            r=jnp.where(ok, r_new, s.r),
            jac=jnp.where(ok, jac_new, s.jac),
            d=d,
            mu=jnp.where(ok, mu_ok, s.mu * s.nu),
            nu=jnp.where(ok, 2.0, 2.0 * s.nu),
            step=s.step + 1,
            stalled=stalled & ~ok,
        )

    init = _LMState(
        theta=theta0,
        r=r0,
        jac=j0,
        d=d0,
        mu=mu0,
        nu=jnp.asarray(2.0),
        step=jnp.asarray(0),
        stalled=jnp.asarray(False),
    )
    final = lax.while_loop(cond, body, init)
    return final.theta, final.r, final.jac, final.step, final.stalled

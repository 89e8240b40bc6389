"""Preconditioned conjugate gradients (``lax.while_loop``), the linear solver of the classical
Reynolds equation and of every flooded start."""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, Bool, Float, Int

__all__ = ["PCGResult", "pcg"]


class PCGResult(eqx.Module):
    """Result of :func:`pcg`: `x`, `iterations`, `residual` (relative, 2-norm), `converged`."""

    x: Array
    iterations: Int[Array, ""]
    residual: Float[Array, ""]
    converged: Bool[Array, ""]


class _CGState(eqx.Module):
    x: Array
    r: Array
    d: Array
    rz: Float[Array, ""]
    k: Int[Array, ""]


def pcg(
    matvec: Callable, b: Array, precond: Callable, *, rtol: float = 1e-10, atol: float = 0.0,
    max_iter: int = 200, x0: Array | None = None,
) -> PCGResult:
    """Preconditioned conjugate gradients for a symmetric positive definite `matvec`.

    **Arguments:** `matvec` (``x -> A x``), `b` (right-hand side, any shape), `precond`
    (``r -> M^-1 r``, SPD), `rtol`, `atol`, `max_iter`, `x0` (initial guess, default 0).

    Stops when ``||b - A x||_2 <= max(rtol ||b||_2, atol)`` (the recursively updated residual;
    callers re-check the true residual) or after `max_iter` iterations.

    **Returns:** :class:`PCGResult`.
    """
    x = jnp.zeros_like(b) if x0 is None else x0
    r = b - matvec(x) if x0 is not None else b
    bnorm = jnp.linalg.norm(b)
    tol = jnp.maximum(rtol * bnorm, atol)

    # the preconditioner appears once in the loop body (and nowhere else), which halves the
    # size of the compiled program: the first iteration starts from d = 0, beta = 0
    def cond(st: _CGState):
        return (jnp.linalg.norm(st.r) > tol) & (st.k < max_iter)

    def body(st: _CGState):
        z = precond(st.r)
        rz = jnp.vdot(st.r, z)
        k = st.k
        beta = jnp.where(k > 0, rz / jnp.where(k > 0, st.rz, 1.0), 0.0)
        d = z + beta * st.d
        Ad = matvec(d)
        alpha = rz / jnp.vdot(d, Ad)
        return _CGState(x=st.x + alpha * d, r=st.r - alpha * Ad, d=d, rz=rz, k=k + 1)

    init = _CGState(x=x, r=r, d=jnp.zeros_like(b), rz=jnp.ones((), b.dtype), k=jnp.asarray(0))
    st = lax.while_loop(cond, body, init)
    rel = jnp.linalg.norm(st.r) / jnp.where(bnorm > 0, bnorm, 1.0)
    return PCGResult(x=st.x, iterations=st.k, residual=rel,
                     converged=jnp.linalg.norm(st.r) <= tol)



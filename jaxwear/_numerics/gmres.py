"""Right-preconditioned restarted GMRES (``lax.while_loop``), the Krylov solver of every Newton
step of the generalised and the JFO Reynolds solves and of their adjoints.

Stops as soon as ``||b - A x||_2 <= rtol ||b||_2`` (checked after every Arnoldi step through the
Givens-rotated least-squares residual, and confirmed with a true residual at the end of each
restart cycle), or after `max_steps` Arnoldi steps in all. Classical Gram-Schmidt applied twice.

Written here rather than taken from lineax, whose GMRES checks convergence once per restart
cycle (docs/reynolds_generalised.md: what that cost on these systems).
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

__all__ = ["GMRESResult", "gmres"]


class GMRESResult(eqx.Module):
    """Result of :func:`gmres`: `x` (the shape of `b`), `steps` (Arnoldi steps, i.e. operator
    applications besides one per restart cycle), `residual` (true ``||b - A x|| / ||b||`` at the
    end of the last cycle), `converged` (``residual <= rtol``)."""

    x: Array
    steps: Int[Array, ""]
    residual: Float[Array, ""]
    converged: Array


class _ArnoldiState(eqx.Module):
    j: Int[Array, ""]  # Arnoldi steps of this cycle
    V: Float[Array, "mp1 n"]  # Krylov basis
    H: Float[Array, "mp1 m"]  # rotated Hessenberg matrix
    cs: Float[Array, " m"]  # Givens cosines
    sn: Float[Array, " m"]  # Givens sines
    g: Float[Array, " mp1"]  # rotated right-hand side: |g[j]| is the residual norm
    total: Int[Array, ""]  # Arnoldi steps of all cycles


class _RestartState(eqx.Module):
    x: Float[Array, " n"]
    r: Float[Array, " n"]
    beta: Float[Array, ""]  # ||r||
    total: Int[Array, ""]
    cycles: Int[Array, ""]


def gmres(
    matvec: Callable, b: Array, precond: Callable, *, rtol, restart: int = 40,
    max_steps: int = 200,
) -> GMRESResult:
    """Solve ``matvec(x) = b`` from ``x = 0`` by right-preconditioned restarted GMRES.

    **Arguments:** `matvec` (linear, same shape in and out as `b`), `b`, `precond` (``v -> M^-1
    v``, linear), `rtol` (relative tolerance, may be traced), `restart` (Krylov dimension of a
    cycle, static), `max_steps` (most Arnoldi steps in all, static).

    **Returns:** :class:`GMRESResult`.
    """
    shape = b.shape
    n = b.size
    m = min(restart, n)
    bf = b.reshape(-1)
    dtype = bf.dtype
    A = lambda v: matvec(v.reshape(shape)).reshape(-1)  # noqa: E731
    M = lambda v: precond(v.reshape(shape)).reshape(-1)  # noqa: E731
    bnorm = jnp.linalg.norm(bf)
    tol = rtol * bnorm

    def cycle(x, r, beta, total):
        V = jnp.zeros((m + 1, n), dtype).at[0].set(r / jnp.where(beta > 0, beta, 1.0))
        H = jnp.zeros((m + 1, m), dtype)
        cs = jnp.zeros((m,), dtype)
        sn = jnp.zeros((m,), dtype)
        g = jnp.zeros((m + 1,), dtype).at[0].set(beta)

        def cond(st: _ArnoldiState):
            return (st.j < m) & (jnp.abs(st.g[st.j]) > tol) & (st.total < max_steps)

        def body(st: _ArnoldiState):
            j, V, cs, sn, g = st.j, st.V, st.cs, st.sn, st.g
            w = A(M(V[j]))
            mask = (jnp.arange(m + 1) <= j).astype(dtype)
            h = (V @ w) * mask  # classical Gram-Schmidt, applied twice
            w = w - h @ V
            h2 = (V @ w) * mask
            w = w - h2 @ V
            h = h + h2
            hn = jnp.linalg.norm(w)
            V = V.at[j + 1].set(w / jnp.where(hn > 0, hn, 1.0))
            col = h.at[j + 1].set(hn)

            def rot(i, c):
                a, bb = c[i], c[i + 1]
                rotated = c.at[i].set(cs[i] * a + sn[i] * bb).at[i + 1].set(-sn[i] * a + cs[i] * bb)
                return jnp.where(i < j, rotated, c)

            col = jax.lax.fori_loop(0, m, rot, col)
            a, bb = col[j], col[j + 1]
            den = jnp.sqrt(a * a + bb * bb)
            safe = jnp.where(den > 0, den, 1.0)
            c_j = jnp.where(den > 0, a / safe, 1.0)
            s_j = jnp.where(den > 0, bb / safe, 0.0)
            col = col.at[j].set(den).at[j + 1].set(0.0)
            cs = cs.at[j].set(c_j)
            sn = sn.at[j].set(s_j)
            gj = g[j]
            g = g.at[j].set(c_j * gj).at[j + 1].set(-s_j * gj)
            H = st.H.at[:, j].set(col)
            return _ArnoldiState(j=j + 1, V=V, H=H, cs=cs, sn=sn, g=g, total=st.total + 1)

        st = jax.lax.while_loop(
            cond, body, _ArnoldiState(j=jnp.asarray(0), V=V, H=H, cs=cs, sn=sn, g=g, total=total))
        act = jnp.arange(m) < st.j
        R = jnp.where(act[:, None] & act[None, :], st.H[:m, :m], jnp.eye(m, dtype=dtype))
        y = jax.scipy.linalg.solve_triangular(R, jnp.where(act, st.g[:m], 0.0), lower=False)
        x = x + M(y @ st.V[:m])
        r = bf - A(x)
        return x, r, st.total

    def outer_cond(st: _RestartState):
        return (st.beta > tol) & (st.total < max_steps) & (st.cycles < max_steps)

    def outer_body(st: _RestartState):
        x, r, total = cycle(st.x, st.r, st.beta, st.total)
        return _RestartState(x=x, r=r, beta=jnp.linalg.norm(r), total=total,
                             cycles=st.cycles + 1)

    init = _RestartState(x=jnp.zeros_like(bf), r=bf, beta=bnorm, total=jnp.asarray(0),
                         cycles=jnp.asarray(0))
    st = jax.lax.while_loop(outer_cond, outer_body, init)
    rel = st.beta / jnp.where(bnorm > 0, bnorm, 1.0)
    return GMRESResult(x=st.x.reshape(shape), steps=st.total, residual=rel,
                       converged=jnp.isfinite(rel) & (st.beta <= tol))

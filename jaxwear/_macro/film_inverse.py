"""Fast inverse of the Papanastasiou flow curve for the film integrals (:mod:`jaxwear._macro.film`).

The film solve evaluates the fluidity at ~10^7 points per Newton step, where a bracketed Newton
iteration per point from scratch is too slow. :class:`_TabulatedPapanastasiou` tabulates log g
and its slope d log g / d log|tau| against log|tau| on a uniform grid (the rheology's own
inverse at `points` stresses from 1e-12 to 1e12 Pa, built once per film solve), interpolates by
cubic Hermite in log-log, polishes with Newton steps on log g kept inside the table's bracket
(bisection where a sharp yield transition, m = 1000 s, defeats Newton) until
|log F(g) - log|tau|| <= 1e-13, and ends with one Newton step in g that carries the
derivatives: at the root the derivative of a Newton step with respect to
(|tau|, tau_y, C, n, m) is the implicit-function derivative exactly. Beyond the table the
log-log line through the end slope starts the polish.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._rheology import FLUIDITY_STRESS_FLOOR, Papanastasiou

__all__ = ["film_rheology"]


_TAB_RANGE = (np.log(1e-12), np.log(1e12))
_POLISH_MAX = 40


def _tab_log_tau(n: int) -> np.ndarray:
    """The table's uniform grid of log |tau| (log Pa), `n` points."""
    return np.linspace(_TAB_RANGE[0], _TAB_RANGE[1], n)


class _PolishState(eqx.Module):
    """Loop state of the Newton-bisection polish of the tabulated inverse."""

    k: Any  # steps taken
    log_g: Array  # iterate, log of the shear rate
    lo: Array  # bracket of log g
    hi: Array
    res: Array  # log F(g) - log |tau|
    slope: Array  # d log F / d log g


class _TabulatedPapanastasiou(eqx.Module):
    """A Papanastasiou law with a tabulated inverse (see the module doc); same flow curve."""

    law: Papanastasiou
    log_g: Array
    slope: Array

    @classmethod
    def build(cls, law: Papanastasiou, points: int = 16385) -> _TabulatedPapanastasiou:
        sg = jax.lax.stop_gradient
        tau_y, C, n, m = sg(law.tau_y), sg(law.C), sg(law.n), sg(law.m)
        g = sg(law.shear_rate(jnp.exp(jnp.asarray(_tab_log_tau(points)))))
        pw = C * g**n
        F = pw - tau_y * jnp.expm1(-m * g)
        dlog = (n * pw + tau_y * m * g * jnp.exp(-m * g)) / F
        return cls(law, jnp.log(g), 1.0 / dlog)

    def stress(self, shear_rate):
        return self.law.stress(shear_rate)

    def fluidity(self, t: Array) -> Array:
        law = self.law
        tau_y, C, n, m = law.tau_y, law.C, law.n, law.m
        t = jnp.abs(jnp.asarray(t, float))
        ym = tau_y * m
        held = (n > 1) & (ym <= 0)
        te = jnp.where(held, jnp.maximum(t, FLUIDITY_STRESS_FLOOR), t)
        pos = te > 0
        ts = jnp.where(pos, te, 1.0)

        sg = jax.lax.stop_gradient
        lt = jnp.log(sg(ts))
        last = self.log_g.shape[0] - 1
        step = (_TAB_RANGE[1] - _TAB_RANGE[0]) / last
        u = (lt - _TAB_RANGE[0]) / step
        i = jnp.clip(jnp.floor(u), 0, last - 1).astype(int)
        x = u - i
        y0, y1 = self.log_g[i], self.log_g[i + 1]
        m0, m1 = self.slope[i] * step, self.slope[i + 1] * step
        inside = (u >= 0) & (u <= last)
        x2, x3 = x * x, x * x * x
        herm = (
            (2 * x3 - 3 * x2 + 1) * y0
            + (x3 - 2 * x2 + x) * m0
            + (-2 * x3 + 3 * x2) * y1
            + (x3 - x2) * m1
        )
        lin_end = jnp.where(u < 0, y0 + (u - i) * m0, y1 + (u - i - 1) * m1)
        s = jnp.where(inside, herm, lin_end)
        lo = jnp.where(u >= 0, y0, -jnp.inf)
        hi = jnp.where(u <= last, y1, jnp.inf)
        tyc, Cc, nc, mc = sg(tau_y), sg(C), sg(n), sg(m)

        def residual(s):
            g = jnp.exp(s)
            pw = Cc * jnp.exp(nc * s)
            F = pw - tyc * jnp.expm1(-mc * g)
            dF = (nc * pw + tyc * mc * g * jnp.exp(-mc * g)) / F
            return jnp.log(F) - lt, dF

        def cond(st: _PolishState):
            return (st.k < _POLISH_MAX) & jnp.any(jnp.abs(st.res) > 1e-13)

        def body(st: _PolishState):
            s, res = st.log_g, st.res
            lo = jnp.where(res < 0, s, st.lo)
            hi = jnp.where(res >= 0, s, st.hi)
            newton = s - res / st.slope
            finite = jnp.isfinite(lo) & jnp.isfinite(hi)
            bad = finite & ~((newton >= lo) & (newton <= hi))
            s_new = jnp.where(bad, 0.5 * (lo + hi), newton)
            s_new = jnp.where(jnp.abs(res) > 1e-15, s_new, s)
            res_new, dF_new = residual(s_new)
            return _PolishState(k=st.k + 1, log_g=s_new, lo=lo, hi=hi, res=res_new, slope=dF_new)

        res, dF = residual(s)
        # one step always (Hermite start: ~1e-10)
        state = body(_PolishState(k=0, log_g=s, lo=lo, hi=hi, res=res, slope=dF))
        s = jax.lax.while_loop(cond, body, state).log_g
        g0 = sg(jnp.exp(s))
        gn = g0**n
        F = C * gn - tau_y * jnp.expm1(-m * g0)
        dF = n * C * gn / g0 + tau_y * m * jnp.exp(-m * g0)
        g = g0 - (F - ts) / dF
        val = g / ts
        zero_limit = jnp.where(
            n < 1, 0.0, jnp.where(n == 1, 1.0 / (C + ym), 1.0 / jnp.where(ym > 0, ym, 1.0))
        )
        return jnp.where(pos, val, zero_limit)


def film_rheology(rheology: Any, table_points: int = 16385) -> Any:
    """The rheology as the film integrals evaluate it (a tabulated inverse of `table_points`
    stresses for Papanastasiou)."""
    if isinstance(rheology, Papanastasiou):
        return _TabulatedPapanastasiou.build(rheology, table_points)
    return rheology

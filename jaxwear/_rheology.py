"""Slurry rheology, the constitutive law of the film at run time: the flow curves and their
inverse (their calibration from rheometer data is in ``_calibration``).

Models (thesis B.1.1, B.2.2; shear rate ``g`` in 1/s, shear stress ``tau`` in Pa):

- :class:`Newtonian`        ``tau = eta g``
- :class:`PowerLaw`         ``tau = C |g|^n sign(g)``                         (Ostwald–de Waele)
- :class:`Bingham`          ``tau = (tau_y + eta0 |g|) sign(g)``, ideal yield plateau
- :class:`HerschelBulkley`  ``tau = (tau_y + C |g|^n) sign(g)``  (B.3), ideal yield plateau
- :class:`Papanastasiou`    ``tau = (C |g|^n + tau_y (1 - exp(-m |g|))) sign(g)``  (HBP, B.23;
  the thesis's B.30 prints ``1 - e^{m|g|}``: the regularisation is ``1 - exp(-m|g|)``)

Every model gives the forward flow curve (:meth:`~AbstractRheology.stress`, odd in the shear
rate), the apparent viscosity, the inverse flow curve (:meth:`~AbstractRheology.shear_rate`,
shear-rate magnitude from stress magnitude) and the fluidity ``1/eta`` as a function of the
stress magnitude, which is what the generalised Reynolds film integrals need.

The inverse of the Papanastasiou law has no closed form: it is a safeguarded Newton iteration
on ``log g`` inside an analytic bracket (``lax.while_loop``), and its derivatives with respect to
the stress and to every parameter come from the implicit function theorem (``jax.custom_jvp``),
never from differentiating the iterations.
"""

from __future__ import annotations

import abc
import math
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, ArrayLike, Float

from ._validation import check_nonnegative, check_positive, is_concrete

__all__ = [
    "AbstractRheology",
    "Newtonian",
    "PowerLaw",
    "Bingham",
    "HerschelBulkley",
    "Papanastasiou",
    "FLUIDITY_STRESS_FLOOR",
]

#: Stress magnitude (Pa) below which the fluidity of a model whose fluidity diverges at zero
#: stress (shear-thickening power law, n > 1, without yield term) is held constant.
FLUIDITY_STRESS_FLOOR = 1e-12

_NEWTON_MAX_STEPS = 200


def _f(x: ArrayLike) -> Array:
    return jnp.asarray(x, dtype=float)


def _safe(x: Array, ok: Array, fill: float = 1.0) -> Array:
    """First half of the double-``where``: replace entries where ``ok`` is False by ``fill``."""
    return jnp.where(ok, x, fill)


# ---------------------------------------------------------------------------------------------
# Base class
# ---------------------------------------------------------------------------------------------


class AbstractRheology(eqx.Module):
    """A generalised-Newtonian flow curve ``tau(g)``, monotone non-decreasing in ``|g|``.

    Subclasses are final; their parameters are float arrays (pytree leaves), so changing a value
    never recompiles and every parameter can be differentiated or ``vmap``-ed over.
    """

    is_newtonian: ClassVar[bool] = False

    @abc.abstractmethod
    def stress(self, shear_rate: ArrayLike) -> Float[Array, "..."]:
        """Shear stress from shear rate, odd in the shear rate.

        **Arguments:** ``shear_rate``: shear rate, 1/s, any shape.

        **Returns:** shear stress, Pa, same shape (same sign as ``shear_rate``).
        """

    @abc.abstractmethod
    def viscosity(self, shear_rate: ArrayLike) -> Float[Array, "..."]:
        """Apparent viscosity ``tau / |g|``.

        **Arguments:** ``shear_rate``: shear rate, 1/s, any shape (only ``|g|`` matters).

        **Returns:** viscosity, Pa s, same shape. At ``g = 0`` the limit ``g -> 0`` is returned
        (``inf`` where it diverges: yield stress, or ``n < 1``); the gradient there is 0.
        """

    @abc.abstractmethod
    def shear_rate(self, stress: ArrayLike) -> Float[Array, "..."]:
        """Inverse flow curve: shear-rate magnitude from the stress magnitude.

        **Arguments:** ``stress``: shear stress, Pa, any shape (only ``|tau|`` matters).

        **Returns:** ``|g| >= 0``, 1/s, same shape (0 on an ideal yield plateau).
        """

    @abc.abstractmethod
    def fluidity(self, stress: ArrayLike) -> Float[Array, "..."]:
        """Fluidity ``1/eta = shear_rate(tau) / |tau|`` as a function of the stress.

        **Arguments:** ``stress``: shear stress, Pa, any shape (only ``|tau|`` matters).

        **Returns:** fluidity, 1/(Pa s), same shape; finite with a finite, NaN-free gradient
        everywhere, including ``tau = 0`` (see each model for the value used there).
        """

    @property
    @abc.abstractmethod
    def consistency(self) -> Float[Array, ""]:
        """Consistency ``C`` of the power-law part (Pa s^n; the viscosity for Newtonian/Bingham)."""

    @property
    @abc.abstractmethod
    def flow_index(self) -> Float[Array, ""]:
        """Flow index ``n`` of the power-law part (1 for Newtonian and Bingham)."""


# ---------------------------------------------------------------------------------------------
# Shared closed forms (Herschel–Bulkley family with an ideal yield plateau)
# ---------------------------------------------------------------------------------------------


def _hb_stress_mag(g: Array, tau_y: Array, C: Array, n: Array) -> Array:
    pos = g > 0
    gs = _safe(g, pos)
    return jnp.where(pos, tau_y + C * gs**n, 0.0)


def _hb_viscosity(g: Array, tau_y: Array, C: Array, n: Array) -> Array:
    g = jnp.abs(g)
    pos = g > 0
    gs = _safe(g, pos)
    eta = tau_y / gs + C * gs ** (n - 1.0)
    zero_limit = jnp.where(
        tau_y > 0, jnp.inf, jnp.where(n < 1, jnp.inf, jnp.where(n == 1, C, 0.0))
    )
    return jnp.where(pos, eta, zero_limit)


def _hb_inverse(t: Array, tau_y: Array, C: Array, n: Array) -> Array:
    excess = t - tau_y
    pos = excess > 0
    es = _safe(excess, pos)
    return jnp.where(pos, (es / C) ** (1.0 / n), 0.0)


def _power_fluidity(t: Array, C: Array, n: Array) -> Array:
    """``|tau|^(1/n - 1) C^(-1/n)``: limit 0 (n < 1), 1/C (n = 1); n > 1 held below the floor."""
    te = jnp.where(n > 1, jnp.maximum(t, FLUIDITY_STRESS_FLOOR), t)
    pos = te > 0
    ts = _safe(te, pos)
    val = jnp.exp((1.0 / n - 1.0) * jnp.log(ts) - jnp.log(C) / n)
    return jnp.where(pos, val, jnp.where(n < 1, 0.0, 1.0 / C))


def _hb_fluidity(t: Array, tau_y: Array, C: Array, n: Array) -> Array:
    yielded = t > tau_y
    ts = _safe(t, yielded)
    val = _hb_inverse(ts, tau_y, C, n) / ts
    # tau_y = 0: the plateau vanishes and the law is a power law (fluidity limits of that).
    return jnp.where(tau_y > 0, jnp.where(yielded, val, 0.0), _power_fluidity(t, C, n))


def _odd(g: Array, mag: Array) -> Array:
    return jnp.sign(g) * mag


# ---------------------------------------------------------------------------------------------
# Papanastasiou (HBP): forward law and implicit inverse
# ---------------------------------------------------------------------------------------------


def _hbp_stress_mag(g: Array, tau_y: Array, C: Array, n: Array, m: Array) -> Array:
    pos = g > 0
    gs = _safe(g, pos)
    return jnp.where(pos, C * gs**n - tau_y * jnp.expm1(-m * gs), 0.0)


def _hbp_residual(s, t, tau_y, C, n, m):
    """phi(s) = log(F(e^s)/t) and dphi/ds, with F the HBP stress magnitude."""
    g = jnp.exp(s)
    pw = C * jnp.exp(n * s)
    yl = -tau_y * jnp.expm1(-m * g)
    F = pw + yl
    phi = jnp.log(F / t)
    dphi = (n * pw + tau_y * m * g * jnp.exp(-m * g)) / F
    return phi, dphi


def _hbp_bracket(t, tau_y, C, n, m):
    """Analytic bounds [a, b] on s = log g for the root of F(g) = t (t > 0)."""
    log_t = jnp.log(t)
    log_C = jnp.log(C)
    log2 = math.log(2.0)
    # upper: C g^n <= t; and, below the yield stress, tau_y (1 - exp(-m g)) <= t.
    b = (log_t - log_C) / n
    below = t < tau_y
    ratio = jnp.where(below, t / _safe(tau_y, tau_y > 0), 0.5)
    b2 = jnp.log(-jnp.log1p(-ratio)) - jnp.log(m)
    b = jnp.where(below, jnp.minimum(b, b2), b)
    # lower: C g^n <= t/2 and tau_y m g <= t/2 imply F(g) <= t.
    ym = tau_y * m
    a1 = (log_t - log2 - log_C) / n
    a2 = jnp.where(ym > 0, log_t - log2 - jnp.log(_safe(ym, ym > 0)), jnp.inf)
    a = jnp.minimum(a1, a2)
    # above the yield stress, C g^n >= t - tau_y.
    above = t > tau_y
    ex = _safe(t - tau_y, above)
    a3 = (jnp.log(ex) - log_C) / n
    a = jnp.where(above, jnp.maximum(a, a3), a)
    widen = 1e-10 * (1.0 + jnp.abs(a) + jnp.abs(b))
    return a - widen, b + widen


class _InverseState(eqx.Module):
    """Loop state of the safeguarded Newton inverse of the Papanastasiou law (elementwise)."""

    log_g: Array  # iterate s = log g
    lo: Array  # bracket [lo, hi] of s
    hi: Array
    dx_old: Array  # previous step (rtsafe's bisection test)
    phi: Array  # residual at s
    dphi: Array  # its derivative
    it: Array  # steps taken
    done: Array  # converged entries


def _hbp_solve(t, tau_y, C, n, m):
    """Safeguarded Newton (rtsafe) on s = log g; elementwise over broadcast arrays, t > 0."""
    a, b = _hbp_bracket(t, tau_y, C, n, m)
    s0 = 0.5 * (a + b)
    phi0, dphi0 = _hbp_residual(s0, t, tau_y, C, n, m)
    a = jnp.where(phi0 < 0, s0, a)
    b = jnp.where(phi0 >= 0, s0, b)

    def cond(st: _InverseState):
        return (st.it < _NEWTON_MAX_STEPS) & ~jnp.all(st.done)

    def body(st: _InverseState):
        s, a, b, dx_old, phi, dphi, it, done = (st.log_g, st.lo, st.hi, st.dx_old, st.phi,
                                                st.dphi, st.it, st.done)
        dphi_s = jnp.where(dphi > 0, dphi, 1.0)
        newton = s - phi / dphi_s
        bisect = (
            (dphi <= 0)
            | (newton <= a)
            | (newton >= b)
            | (jnp.abs(2.0 * phi) > jnp.abs(dx_old * dphi))
        )
        s_new = jnp.where(bisect, 0.5 * (a + b), newton)
        dx = s_new - s
        phi_new, dphi_new = _hbp_residual(s_new, t, tau_y, C, n, m)
        a_new = jnp.where(phi_new < 0, s_new, a)
        b_new = jnp.where(phi_new >= 0, s_new, b)
        scale = 1.0 + jnp.abs(s_new)
        conv = (
            (jnp.abs(phi_new) <= 2e-15)
            | (jnp.abs(dx) <= 1e-10)
            | ((b_new - a_new) <= 4e-16 * scale)
        )
        keep = done
        return _InverseState(
            log_g=jnp.where(keep, s, s_new),
            lo=jnp.where(keep, a, a_new),
            hi=jnp.where(keep, b, b_new),
            dx_old=jnp.where(keep, dx_old, dx),
            phi=jnp.where(keep, phi, phi_new),
            dphi=jnp.where(keep, dphi, dphi_new),
            it=it + 1,
            done=done | conv,
        )

    done0 = jnp.abs(phi0) <= 2e-15
    state = _InverseState(log_g=s0, lo=a, hi=b, dx_old=b - a, phi=phi0, dphi=dphi0,
                          it=jnp.asarray(0), done=done0)
    final = lax.while_loop(cond, body, state)
    s, done = final.log_g, final.done
    s = eqx.error_if(
        s, ~done, "Papanastasiou inverse flow curve: Newton iteration did not converge"
    )
    # One Newton step in g itself: log-space iterates resolve g only to ~|s| ulp(1) relative.
    g = jnp.exp(s)
    F = C * g**n - tau_y * jnp.expm1(-m * g)
    dF = n * C * g**n / g + tau_y * m * jnp.exp(-m * g)
    g_pol = g - (F - t) / dF
    ok = (dF > 0) & (g_pol > 0) & jnp.isfinite(g_pol)
    return jnp.where(ok, g_pol, g)


@jax.custom_jvp
def _hbp_inverse(t, tau_y, C, n, m):
    """|g| with F(|g|) = t, elementwise; t >= 0 (0 maps to 0)."""
    pos = t > 0
    g = _hbp_solve(_safe(t, pos), tau_y, C, n, m)
    return jnp.where(pos, g, 0.0)


@_hbp_inverse.defjvp
def _hbp_inverse_jvp(primals, tangents):
    t, tau_y, C, n, m = primals
    dt, dtau_y, dC, dn, dm = tangents
    g = _hbp_inverse(t, tau_y, C, n, m)
    pos = g > 0
    gs = _safe(g, pos)
    e = jnp.exp(-m * gs)
    gn = gs**n
    dFdg = n * C * gn / gs + tau_y * m * e
    dF = (-jnp.expm1(-m * gs)) * dtau_y + gn * dC + C * gn * jnp.log(gs) * dn + tau_y * gs * e * dm
    dg_pos = (dt - dF) / dFdg
    # t = 0: dg/dt = 1/F'(0) -> 0 (n < 1), 1/(C + tau_y m) (n = 1), 1/(tau_y m) (n > 1);
    # it diverges for n > 1 without yield term, where 0 is used (documented, NaN-free).
    ym = tau_y * m
    slope0 = jnp.where(
        n < 1,
        0.0,
        jnp.where(n == 1, 1.0 / (C + ym), jnp.where(ym > 0, 1.0 / _safe(ym, ym > 0), 0.0)),
    )
    dg = jnp.where(pos, dg_pos, slope0 * dt)
    return g, dg


def _hbp_viscosity(g, tau_y, C, n, m):
    g = jnp.abs(g)
    pos = g > 0
    gs = _safe(g, pos)
    eta = C * gs ** (n - 1.0) - tau_y * jnp.expm1(-m * gs) / gs
    ym = tau_y * m
    zero_limit = jnp.where(n < 1, jnp.inf, jnp.where(n == 1, C + ym, ym))
    return jnp.where(pos, eta, zero_limit)


def _hbp_fluidity(t, tau_y, C, n, m):
    ym = tau_y * m
    # Only the divergent case (n > 1, no yield term) is held below the floor.
    te = jnp.where((n > 1) & (ym <= 0), jnp.maximum(t, FLUIDITY_STRESS_FLOOR), t)
    pos = te > 0
    ts = _safe(te, pos)
    val = _hbp_inverse(ts, tau_y, C, n, m) / ts
    zero_limit = jnp.where(
        n < 1, 0.0, jnp.where(n == 1, 1.0 / (C + ym), 1.0 / _safe(ym, ym > 0))
    )
    return jnp.where(pos, val, zero_limit)


def _bcast(*xs):
    return jnp.broadcast_arrays(*[_f(x) for x in xs])


# ---------------------------------------------------------------------------------------------
# Concrete models
# ---------------------------------------------------------------------------------------------


class Newtonian(AbstractRheology):
    """Newtonian fluid ``tau = eta g``.

    **Arguments:** ``eta``: dynamic viscosity, Pa s (> 0).

    Fluidity is ``1/eta`` everywhere.
    """

    eta: Float[Array, ""] = eqx.field(converter=_f)
    is_newtonian: ClassVar[bool] = True

    def __check_init__(self):
        if is_concrete(self.eta):
            check_positive("eta", self.eta, "Pa s")

    def stress(self, shear_rate):
        return self.eta * _f(shear_rate)

    def viscosity(self, shear_rate):
        return self.eta * jnp.ones_like(_f(shear_rate))

    def shear_rate(self, stress):
        return jnp.abs(_f(stress)) / self.eta

    def fluidity(self, stress):
        return jnp.ones_like(_f(stress)) / self.eta

    @property
    def consistency(self):
        return self.eta

    @property
    def flow_index(self):
        return jnp.ones_like(self.eta)


class PowerLaw(AbstractRheology):
    """Ostwald–de Waele power law ``tau = C |g|^n sign(g)``.

    **Arguments:** ``C``: consistency, Pa s^n (> 0); ``n``: flow index, - (> 0).

    Fluidity ``|tau|^(1/n - 1) / C^(1/n)``; at ``tau = 0`` its limit: 0 for ``n < 1``,
    ``1/C`` for ``n = 1``. For ``n > 1`` it diverges at zero stress: it is held at its value at
    ``|tau| = FLUIDITY_STRESS_FLOOR`` (1e-12 Pa) below that stress (gradient 0 there).
    """

    C: Float[Array, ""] = eqx.field(converter=_f)
    n: Float[Array, ""] = eqx.field(converter=_f)

    def __check_init__(self):
        if is_concrete((self.C, self.n)):
            check_positive("C", self.C, "Pa s^n")
            check_positive("n", self.n)

    def stress(self, shear_rate):
        g = _f(shear_rate)
        return _odd(g, _hb_stress_mag(jnp.abs(g), 0.0, self.C, self.n))

    def viscosity(self, shear_rate):
        return _hb_viscosity(_f(shear_rate), 0.0 * self.C, self.C, self.n)

    def shear_rate(self, stress):
        return _hb_inverse(jnp.abs(_f(stress)), 0.0, self.C, self.n)

    def fluidity(self, stress):
        return _power_fluidity(jnp.abs(_f(stress)), self.C, self.n)

    @property
    def consistency(self):
        return self.C

    @property
    def flow_index(self):
        return self.n


class Bingham(AbstractRheology):
    """Bingham plastic ``tau = (tau_y + eta0 |g|) sign(g)`` with an ideal yield plateau.

    **Arguments:** ``tau_y``: yield stress, Pa (>= 0); ``eta0``: plastic viscosity, Pa s (> 0).

    The inverse is 0 for ``|tau| <= tau_y``; fluidity ``(|tau| - tau_y)_+ / (eta0 |tau|)``,
    0 at ``tau = 0`` when ``tau_y > 0`` (``1/eta0`` when ``tau_y = 0``).
    """

    tau_y: Float[Array, ""] = eqx.field(converter=_f)
    eta0: Float[Array, ""] = eqx.field(converter=_f)

    def __check_init__(self):
        if is_concrete((self.tau_y, self.eta0)):
            check_nonnegative("tau_y", self.tau_y, "Pa")
            check_positive("eta0", self.eta0, "Pa s")

    def stress(self, shear_rate):
        g = _f(shear_rate)
        return _odd(g, _hb_stress_mag(jnp.abs(g), self.tau_y, self.eta0, 1.0))

    def viscosity(self, shear_rate):
        return _hb_viscosity(_f(shear_rate), self.tau_y, self.eta0, jnp.ones_like(self.eta0))

    def shear_rate(self, stress):
        return _hb_inverse(jnp.abs(_f(stress)), self.tau_y, self.eta0, 1.0)

    def fluidity(self, stress):
        return _hb_fluidity(jnp.abs(_f(stress)), self.tau_y, self.eta0, jnp.ones_like(self.eta0))

    @property
    def consistency(self):
        return self.eta0

    @property
    def flow_index(self):
        return jnp.ones_like(self.eta0)


class HerschelBulkley(AbstractRheology):
    """Herschel–Bulkley ``tau = (tau_y + C |g|^n) sign(g)`` (B.3) with an ideal yield plateau.

    **Arguments:** ``tau_y``: yield stress, Pa (>= 0); ``C``: consistency, Pa s^n (> 0);
    ``n``: flow index, - (> 0).

    The inverse is 0 for ``|tau| <= tau_y``; fluidity is 0 on the plateau (so at ``tau = 0``
    when ``tau_y > 0``); with ``tau_y = 0`` it is the :class:`PowerLaw` fluidity.
    """

    tau_y: Float[Array, ""] = eqx.field(converter=_f)
    C: Float[Array, ""] = eqx.field(converter=_f)
    n: Float[Array, ""] = eqx.field(converter=_f)

    def __check_init__(self):
        if is_concrete((self.tau_y, self.C, self.n)):
            check_nonnegative("tau_y", self.tau_y, "Pa")
            check_positive("C", self.C, "Pa s^n")
            check_positive("n", self.n)

    def stress(self, shear_rate):
        g = _f(shear_rate)
        return _odd(g, _hb_stress_mag(jnp.abs(g), self.tau_y, self.C, self.n))

    def viscosity(self, shear_rate):
        return _hb_viscosity(_f(shear_rate), self.tau_y, self.C, self.n)

    def shear_rate(self, stress):
        return _hb_inverse(jnp.abs(_f(stress)), self.tau_y, self.C, self.n)

    def fluidity(self, stress):
        return _hb_fluidity(jnp.abs(_f(stress)), self.tau_y, self.C, self.n)

    @property
    def consistency(self):
        return self.C

    @property
    def flow_index(self):
        return self.n


class Papanastasiou(AbstractRheology):
    """Herschel–Bulkley–Papanastasiou ``tau = (C |g|^n + tau_y (1 - exp(-m|g|))) sign(g)`` (B.23).

    **Arguments:** ``tau_y``: yield stress, Pa (>= 0); ``C``: consistency, Pa s^n (> 0);
    ``n``: flow index, - (> 0); ``m``: regularisation time, s (> 0). ``m -> inf`` gives
    :class:`HerschelBulkley`, ``m -> 0`` :class:`PowerLaw`. Tab. B-6 uses m = 2 s.

    The inverse flow curve is strictly increasing (no plateau), computed by a bracketed,
    safeguarded Newton iteration on ``log g`` to about machine precision in the stress
    residual; derivatives by the implicit function theorem.

    Fluidity at ``tau = 0`` (limit of ``g/|tau|``): 0 for ``n < 1``; ``1/(C + tau_y m)`` for
    ``n = 1``; ``1/(tau_y m)`` for ``n > 1`` with ``tau_y > 0``. For ``n > 1`` and
    ``tau_y = 0`` it diverges and is held at its value at ``|tau| = FLUIDITY_STRESS_FLOOR``
    (1e-12 Pa) below that stress. The gradient with respect to the stress is 0 at ``tau = 0``
    (the fluidity is even in ``tau``); with respect to the parameters it is that of the limit.
    """

    tau_y: Float[Array, ""] = eqx.field(converter=_f)
    C: Float[Array, ""] = eqx.field(converter=_f)
    n: Float[Array, ""] = eqx.field(converter=_f)
    m: Float[Array, ""] = eqx.field(converter=_f)

    def __check_init__(self):
        if is_concrete((self.tau_y, self.C, self.n, self.m)):
            check_nonnegative("tau_y", self.tau_y, "Pa")
            check_positive("C", self.C, "Pa s^n")
            check_positive("n", self.n)
            check_positive("m", self.m, "s")

    def stress(self, shear_rate):
        g = _f(shear_rate)
        return _odd(g, _hbp_stress_mag(jnp.abs(g), self.tau_y, self.C, self.n, self.m))

    def viscosity(self, shear_rate):
        return _hbp_viscosity(_f(shear_rate), self.tau_y, self.C, self.n, self.m)

    def shear_rate(self, stress):
        return _hbp_inverse(*_bcast(jnp.abs(_f(stress)), self.tau_y, self.C, self.n, self.m))

    def fluidity(self, stress):
        return _hbp_fluidity(*_bcast(jnp.abs(_f(stress)), self.tau_y, self.C, self.n, self.m))

    @property
    def consistency(self):
        return self.C

    @property
    def flow_index(self):
        return self.n

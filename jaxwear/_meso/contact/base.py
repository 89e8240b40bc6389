"""What every mesoscale contact law shares: the switching primitives and the drivers.

A contact law is a pure function on one contact,
``law(params, state, gap_n, gap_t, relaxation=EXACT) -> (traction_n, traction_t, new_state)``,
whose every branch is written with the four primitives of an :class:`AbstractRelaxation`
(``select``, ``maximum``, ``absolute``, ``clip``). :class:`ExactRelaxation` gives the law itself
(``jnp.where`` / ``jnp.maximum``: no Python branching on values); :class:`SmoothRelaxation`
replaces each switch by a sigmoid blend and each max by a log-sum-exp of width
``temperature * scale``, so that the law becomes infinitely differentiable and converges to the
exact one as the temperature goes to zero (used for calibration). The scale of each switch is
physical (a gap or a pressure of the law), so the temperature is dimensionless.

Sign convention for every law: gaps in m per unit interface, ``gap_n > 0`` opening,
``gap_n < 0`` overlap; tractions in Pa with the sign of the gap that produces them
(``traction_n > 0`` tensile/cohesive, ``< 0`` compressive), i.e. the traction pulls the two sides
back towards zero gap.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..._validation import check_positive

__all__ = [
    "AbstractRelaxation",
    "ExactRelaxation",
    "SmoothRelaxation",
    "EXACT",
    "drive_contact",
    "on_contacts",
]


class AbstractRelaxation(eqx.Module):
    """How a contact law switches between its branches (exact or smoothly relaxed)."""

    @abc.abstractmethod
    def select(self, margin: ArrayLike, scale: ArrayLike, a: ArrayLike, b: ArrayLike) -> Array:
        """``a`` where ``margin > 0``, else ``b``; ``scale`` has the unit of ``margin``."""

    @abc.abstractmethod
    def maximum(self, a: ArrayLike, b: ArrayLike, scale: ArrayLike) -> Array:
        """``max(a, b)``; ``scale`` has the unit of ``a`` and ``b``."""

    @abc.abstractmethod
    def absolute(self, x: ArrayLike, scale: ArrayLike) -> Array:
        """``|x|``."""

    def minimum(self, a: ArrayLike, b: ArrayLike, scale: ArrayLike) -> Array:
        """``min(a, b)``."""
        return -self.maximum(-jnp.asarray(a), -jnp.asarray(b), scale)

    def relu(self, x: ArrayLike, scale: ArrayLike) -> Array:
        """``max(x, 0)``."""
        return self.maximum(x, jnp.zeros_like(x), scale)

    def clip(self, x: ArrayLike, lo: ArrayLike, hi: ArrayLike, scale: ArrayLike) -> Array:
        """``min(max(x, lo), hi)`` (``lo <= hi``)."""
        return self.minimum(self.maximum(x, lo, scale), hi, scale)

    def ratchet(self, history: ArrayLike, candidate: ArrayLike, scale: ArrayLike) -> Array:
        """``max(history, candidate)`` for a history variable (damage): never below `history`
        and never above the exact maximum, so that a relaxed history does not creep."""
        return jnp.maximum(history, candidate)


class ExactRelaxation(AbstractRelaxation):
    """The exact, piecewise law: ``jnp.where`` and ``jnp.maximum``."""

    def select(self, margin, scale, a, b):
        return jnp.where(jnp.asarray(margin) > 0, a, b)

    def maximum(self, a, b, scale):
        return jnp.maximum(a, b)

    def absolute(self, x, scale):
        return jnp.abs(x)

    def clip(self, x, lo, hi, scale):
        return jnp.minimum(jnp.maximum(x, lo), hi)


class SmoothRelaxation(AbstractRelaxation):
    """Smooth relaxation with a dimensionless ``temperature`` (> 0).

    With the width ``w = temperature * scale`` of each switch:
    ``select = a s + b (1 - s)`` with ``s = sigmoid(margin / w)``;
    ``maximum(a, b) = w log(exp(a / w) + exp(b / w))`` (exceeds the max by at most ``w log 2``);
    ``absolute(x) = maximum(x, -x)``; ``ratchet(h, c) = h + w s((c - h) / w)`` with the C1 ramp
    ``s`` (0 below 0, z^2 / 2 on [0, 1], z - 1/2 above), for history variables. Every output
    converges to the exact law as ``temperature -> 0`` (the measured error is tabulated in
    ``docs/contact_laws.md``).

    **Arguments:**

    - `temperature`: dimensionless width of the switches relative to the law's own gap and
      pressure scales (scalar, > 0). An array, so changing it does not recompile.
    """

    temperature: Float[Array, ""]

    def __init__(self, temperature: ArrayLike):
        check_positive("temperature", temperature, "(dimensionless)")
        self.temperature = jnp.asarray(temperature, dtype=jnp.float64)

    def _w(self, scale):
        return self.temperature * scale

    def select(self, margin, scale, a, b):
        s = jax.nn.sigmoid(jnp.asarray(margin) / self._w(scale))
        return a * s + b * (1.0 - s)

    def maximum(self, a, b, scale):
        w = self._w(scale)
        return w * jnp.logaddexp(jnp.asarray(a) / w, jnp.asarray(b) / w)

    def absolute(self, x, scale):
        return self.maximum(x, -jnp.asarray(x), scale)

    def ratchet(self, history, candidate, scale):
        # history + w s((candidate - history) / w), s the C1 ramp (0 below 0, z^2 / 2 on [0, 1],
        # z - 1/2 above): a log-sum-exp maximum would add up to w log 2 every step a bond sits at
        # its limit, and the damage would creep to 1
        w = self._w(scale)
        h = jnp.asarray(history)
        z = jnp.clip((jnp.asarray(candidate) - h) / w, 0.0, None)
        return h + w * jnp.where(z < 1.0, 0.5 * z * z, z - 0.5)


EXACT = ExactRelaxation()

ContactLaw = Callable[..., tuple[Array, Array, Any]]


def on_contacts(law: ContactLaw) -> ContactLaw:
    """Vectorise a one-contact law over arrays of contacts with ``jax.vmap``.

    The state and the gaps are mapped over their leading axis; a parameter leaf is mapped too
    when it is an array with a leading axis (per-contact parameters) and broadcast when it is a
    scalar (one material for all contacts). The relaxation is broadcast.

    **Arguments:**

    - `law`: a one-contact law ``law(params, state, gap_n, gap_t, relaxation)``.

    **Returns:**

    ``batched(params, state, gap_n, gap_t, relaxation=EXACT) -> (traction_n, traction_t,
    new_state)`` with ``gap_n``, ``gap_t`` of shape ``(n,)`` (m), tractions of shape ``(n,)``
    (Pa) and the state leaves of shape ``(n,)``.
    """

    def batched(params, state, gap_n, gap_t, relaxation: AbstractRelaxation = EXACT):
        p_axes = jax.tree_util.tree_map(lambda x: 0 if jnp.ndim(x) > 0 else None, params)
        return jax.vmap(law, in_axes=(p_axes, 0, 0, 0, None))(
            params, state, gap_n, gap_t, relaxation
        )

    batched.__name__ = f"{getattr(law, '__name__', 'law')}_contacts"
    batched.__doc__ = f"``{batched.__name__}``: :func:`on_contacts` applied to ``{law.__name__}``."
    return batched


def drive_contact(
    law: ContactLaw,
    params: Any,
    state: Any,
    gaps_n: Float[ArrayLike, " T"],
    gaps_t: Float[ArrayLike, " T"],
    relaxation: AbstractRelaxation = EXACT,
) -> tuple[Float[Array, " T"], Float[Array, " T"], Any]:
    """Drive one contact along a prescribed gap history (``lax.scan`` over the steps).

    **Arguments:**

    - `law`: a one-contact law (:func:`jaxwear.czm_fatigue`, :func:`jaxwear.mohr_coulomb`,
      :func:`jaxwear.impact_mohr_coulomb`).
    - `params`: its parameters.
    - `state`: its state before the first step.
    - `gaps_n`, `gaps_t`: normal and tangential gaps at each step, shape ``(T,)``, m.
    - `relaxation`: :data:`EXACT` (default) or :class:`SmoothRelaxation`.

    **Returns:**

    ``(traction_n, traction_t, states)``: tractions after each step, shape ``(T,)``, Pa, and the
    state after each step (every leaf with a leading axis ``T``).
    """
    gaps_n = jnp.asarray(gaps_n, dtype=jnp.float64)
    gaps_t = jnp.asarray(gaps_t, dtype=jnp.float64)
    if gaps_n.shape != gaps_t.shape or gaps_n.ndim != 1:
        raise ValueError(
            f"gaps_n and gaps_t must be 1-D histories of the same length, got shapes "
            f"{gaps_n.shape} and {gaps_t.shape}"
        )

    return _drive(law, params, state, jnp.stack([gaps_n, gaps_t], axis=1), relaxation)


class _DriveStep(eqx.Module):
    """Per-step output of the gap-history scan (the carry is the law's own state module)."""

    traction_n: Array  # Pa
    traction_t: Array  # Pa
    state: Any  # the law's state after the step


@eqx.filter_jit
def _drive(law, params, state, gaps, relaxation):
    # Compiled once per (law, shapes): the law is a static Python function, everything else
    # traced, so new parameter values or histories of the same length do not recompile.
    def step(s, g):
        pn, pt, s_new = law(params, s, g[0], g[1], relaxation)
        return s_new, _DriveStep(traction_n=pn, traction_t=pt, state=s_new)

    _, out = jax.lax.scan(step, state, gaps)
    return out.traction_n, out.traction_t, out.state

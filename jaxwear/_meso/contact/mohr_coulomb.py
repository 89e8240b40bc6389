"""Mohr-Coulomb and impact Mohr-Coulomb contact laws (thesis C.1.2.1, C.10-C.13, Tab. C-6).

**Mohr-Coulomb** (debris-matrix; purely cohesive indenter-matrix with ``mu = 0``, C.3.2.2): a
penalty contact of stiffness ``k0`` in both directions (C.13), tensile cut-off ``p_cut``
(``p_n <= p_cut``), and an elastic-perfectly-plastic tangential spring capped by the Coulomb
criterion with cohesion ``Gamma``: ``|p_t| <= max(Gamma - mu p_n, 0)`` (``p_n < 0`` in
compression, so ``Gamma + mu |p_n|`` there). The tangential slip is the state.

**Impact Mohr-Coulomb** (debris-debris, debris-workpiece): the same law whose stiffness is
``k+ = k0`` while the gap magnitude grows (loading) and ``k- = zeta k0`` while it shrinks
(unloading), in both directions (C.13). Over a load-unload cycle the contact returns
``E_r = k- d*^2 / 2`` of the stored ``E_t = k+ d*^2 / 2`` (C.10, C.11): it dissipates the fraction
``1 - zeta`` and its coefficient of restitution is ``sqrt(zeta)`` (C.12). The thesis calls the
ratio ``k-/k+`` both "the stiffness ratio" (0.1) and the damping parameter ``zeta`` (0.1,
Tab. C-6); jaxwear uses the one parameter ``zeta = k-/k+``.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..._validation import check_nonnegative, check_positive, check_range
from .base import EXACT, AbstractRelaxation, on_contacts

__all__ = [
    "MohrCoulombParams",
    "MohrCoulombState",
    "mohr_coulomb",
    "mohr_coulomb_contacts",
    "mohr_coulomb_initial_state",
    "ImpactMohrCoulombParams",
    "ImpactMohrCoulombState",
    "impact_mohr_coulomb",
    "impact_mohr_coulomb_contacts",
    "impact_mohr_coulomb_initial_state",
]

_F = jnp.float64


def _arr(x: ArrayLike) -> Array:
    return jnp.asarray(x, dtype=_F)


def _check_common(k0, mu, gamma, p_cut):
    check_positive("k0", k0, "Pa/m")
    check_nonnegative("mu", mu, "(dimensionless)")
    check_nonnegative("gamma", gamma, "Pa")
    check_nonnegative("p_cut", p_cut, "Pa")


class MohrCoulombParams(eqx.Module):
    """Parameters of the Mohr-Coulomb contact law (Tab. C-6 defaults: k0 = 1e6 MPa/um, 0.3, 0).

    **Arguments:**

    - `k0`: normal and tangential penalty stiffness per unit interface, Pa/m.
    - `mu`: friction coefficient (Tab. C-6's ``phi = 0.3``, read as a coefficient), -.
    - `gamma`: cohesion ``Gamma`` (shear strength at zero normal pressure), Pa.
    - `p_cut`: tensile cut-off (largest tensile traction), Pa.
    """

    k0: Float[Array, "*n"]
    mu: Float[Array, "*n"]
    gamma: Float[Array, "*n"]
    p_cut: Float[Array, "*n"]

    def __init__(self, k0=1e18, mu=0.3, gamma=0.0, p_cut=0.0):
        _check_common(k0, mu, gamma, p_cut)
        self.k0, self.mu, self.gamma, self.p_cut = _arr(k0), _arr(mu), _arr(gamma), _arr(p_cut)


class MohrCoulombState(eqx.Module):
    """History of one Mohr-Coulomb contact (8 bytes).

    **Arguments:**

    - `slip_t`: accumulated tangential slip, m (elastic tangential gap = ``gap_t - slip_t``).
    """

    slip_t: Float[Array, "*n"]


def mohr_coulomb_initial_state(shape: int | tuple[int, ...] = ()) -> MohrCoulombState:
    """A fresh contact (no slip). **Returns:** a :class:`MohrCoulombState` of zeros of `shape`."""
    return MohrCoulombState(slip_t=jnp.zeros(shape, dtype=_F))


def _pressure_scale(params) -> Array:
    """Pressure scale of the smooth switches: ``max(Gamma, p_cut, 1 MPa)``, Pa (unused when
    exact)."""
    return jnp.maximum(jnp.maximum(params.gamma, params.p_cut), 1e6)


def _coulomb(rel, p_n, trial_t, k_t, gap_t, mu, gamma, s_p):
    """Tangential return mapping: cap ``max(Gamma - mu p_n, 0)``, new slip."""
    cap = rel.relu(gamma - mu * p_n, s_p)
    p_t = rel.clip(trial_t, -cap, cap, s_p)
    return p_t, gap_t - p_t / k_t


def mohr_coulomb(
    params: MohrCoulombParams,
    state: MohrCoulombState,
    gap_n: Float[ArrayLike, ""],
    gap_t: Float[ArrayLike, ""],
    relaxation: AbstractRelaxation = EXACT,
) -> tuple[Float[Array, ""], Float[Array, ""], MohrCoulombState]:
    """One step of the Mohr-Coulomb contact law on one contact.

    **Arguments:**

    - `params`: :class:`MohrCoulombParams` (scalar leaves).
    - `state`: :class:`MohrCoulombState` before the step.
    - `gap_n`: normal gap, m (> 0 separation, < 0 overlap).
    - `gap_t`: total tangential displacement since the contact began, m.
    - `relaxation`: exact (default) or smooth switches.

    **Returns:**

    ``(traction_n, traction_t, new_state)``: ``traction_n = min(k0 gap_n, p_cut)``, Pa
    (< 0 compressive); ``traction_t`` capped by ``max(Gamma - mu traction_n, 0)``, Pa; the new
    slip.
    """
    gap_n = jnp.asarray(gap_n, dtype=_F)
    gap_t = jnp.asarray(gap_t, dtype=_F)
    rel, k0 = relaxation, params.k0
    s_p = _pressure_scale(params)
    p_n = rel.minimum(k0 * gap_n, params.p_cut, s_p)
    p_t, slip = _coulomb(
        rel, p_n, k0 * (gap_t - state.slip_t), k0, gap_t, params.mu, params.gamma, s_p
    )
    return p_n, p_t, MohrCoulombState(slip_t=slip)


class ImpactMohrCoulombParams(eqx.Module):
    """Parameters of the impact Mohr-Coulomb law (Tab. C-6: k0 = 1e6 MPa/um, 0.3, 0, 0.1).

    **Arguments:**

    - `k0`: loading stiffness ``k+`` per unit interface, normal and tangential, Pa/m.
    - `mu`: friction coefficient, -.
    - `gamma`: cohesion ``Gamma``, Pa.
    - `p_cut`: tensile cut-off, Pa.
    - `zeta`: unloading / loading stiffness ratio ``k- / k+`` in (0, 1]: the restored energy
      fraction of a load-unload cycle (C.10-C.12); 1 gives back :func:`mohr_coulomb`.
    """

    k0: Float[Array, "*n"]
    mu: Float[Array, "*n"]
    gamma: Float[Array, "*n"]
    p_cut: Float[Array, "*n"]
    zeta: Float[Array, "*n"]

    def __init__(self, k0=1e18, mu=0.3, gamma=0.0, p_cut=0.0, zeta=0.1):
        _check_common(k0, mu, gamma, p_cut)
        check_range("zeta", zeta, 0.0, 1.0, unit="(dimensionless)", lo_open=True)
        self.k0, self.mu, self.gamma = _arr(k0), _arr(mu), _arr(gamma)
        self.p_cut, self.zeta = _arr(p_cut), _arr(zeta)


class ImpactMohrCoulombState(eqx.Module):
    """History of one impact Mohr-Coulomb contact (24 bytes).

    **Arguments:**

    - `gap_n_prev`: normal gap at the previous step, m (decides loading / unloading).
    - `gap_t_prev`: tangential displacement at the previous step, m.
    - `slip_t`: accumulated tangential slip, m.
    """

    gap_n_prev: Float[Array, "*n"]
    gap_t_prev: Float[Array, "*n"]
    slip_t: Float[Array, "*n"]


def impact_mohr_coulomb_initial_state(
    shape: int | tuple[int, ...] = (),
) -> ImpactMohrCoulombState:
    """A contact that starts at zero gap. **Returns:** an :class:`ImpactMohrCoulombState` of
    zeros of `shape`."""
    z = jnp.zeros(shape, dtype=_F)
    return ImpactMohrCoulombState(gap_n_prev=z, gap_t_prev=z, slip_t=z)


def impact_mohr_coulomb(
    params: ImpactMohrCoulombParams,
    state: ImpactMohrCoulombState,
    gap_n: Float[ArrayLike, ""],
    gap_t: Float[ArrayLike, ""],
    relaxation: AbstractRelaxation = EXACT,
) -> tuple[Float[Array, ""], Float[Array, ""], ImpactMohrCoulombState]:
    """One step of the impact Mohr-Coulomb law on one contact.

    Loading (``|gap| >= |previous gap|``) uses ``k+ = k0``, unloading ``k- = zeta k0``; the
    force follows ``f = k gap`` on each branch (C.10-C.11), so a full load-unload cycle keeps the
    fraction ``zeta`` of the stored energy. Tangentially the same rule acts on the elastic
    tangential gap (C.13), capped by ``max(Gamma - mu p_n, 0)``.

    **Arguments:**

    - `params`: :class:`ImpactMohrCoulombParams` (scalar leaves).
    - `state`: :class:`ImpactMohrCoulombState` before the step.
    - `gap_n`: normal gap, m (< 0 overlap).
    - `gap_t`: total tangential displacement since the contact began, m.
    - `relaxation`: exact (default) or smooth switches.

    **Returns:**

    ``(traction_n, traction_t, new_state)``, Pa, Pa, and the updated state.
    """
    gap_n = jnp.asarray(gap_n, dtype=_F)
    gap_t = jnp.asarray(gap_t, dtype=_F)
    rel, k0, zeta = relaxation, params.k0, params.zeta
    s_p = _pressure_scale(params)
    s_g = s_p / k0
    # normal: loading while the gap magnitude grows
    grow_n = rel.absolute(gap_n, s_g) - rel.absolute(state.gap_n_prev, s_g)
    k_n = rel.select(-grow_n, s_g, zeta * k0, k0)  # unloading only while it shrinks
    p_n = rel.minimum(k_n * gap_n, params.p_cut, s_p)
    # tangential: the same rule on the elastic tangential gap
    u = gap_t - state.slip_t
    u_prev = state.gap_t_prev - state.slip_t
    grow_t = rel.absolute(u, s_g) - rel.absolute(u_prev, s_g)
    k_t = rel.select(-grow_t, s_g, zeta * k0, k0)
    p_t, slip = _coulomb(rel, p_n, k_t * u, k_t, gap_t, params.mu, params.gamma, s_p)
    return p_n, p_t, ImpactMohrCoulombState(gap_n_prev=gap_n, gap_t_prev=gap_t, slip_t=slip)


mohr_coulomb_contacts = on_contacts(mohr_coulomb)
impact_mohr_coulomb_contacts = on_contacts(impact_mohr_coulomb)

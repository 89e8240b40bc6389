"""The CZM-fatigue contact law of the bonds between matrix grains (thesis C.1.2.2, Annex III).

A triangular cohesive law (peak ``p_lim`` at ``delta_lim = p_lim / k0``, softening down to the
residual cohesion ``p_res`` at ``delta_res``) whose scalar damage ``D`` grows either monotonically
(opening beyond the current elastic limit, C.18) or by fatigue (pressure increments above the
threshold ``p_f`` inside the elastic domain, C.17). The kernel follows the Annex III pseudo-code
case by case:

- **A1** (``D < 1``, both gaps inside the current elastic limit): secant tractions with the
  current damage, then fatigue increments, normal and tangential, added;
- **A2 / A3 / A4** (``D < 1``, normal / tangential / both limits exceeded): monotonic damage
  from the more damaging direction (C.18), tractions with the new damage;
- **B** (``D >= 1``): a plain cohesive contact with penalty stiffness ``k0``, tensile cut-off
  ``p_res`` and shear cap ``NT_ratio * p_res`` (tangential slip kept in the state).

Compression (``gap_n < 0``) is always carried by the contact stiffness ``k0``. Every decision the
thesis leaves open is listed in ``docs/contact_laws.md``.

**The grain's compliance in series** (``k_e < inf``). With rigid grains the matrix's elasticity
cannot live in the interface (k0 = 1e18 Pa/m makes the blocks 1000x too stiff); it lives in an
elastic spring of stiffness ``k_e`` per unit interface in series with the interface law. The
gaps the kernel receives are the node pair's total relative displacement ``g = u_e + delta``
(spring stretch plus interface opening) and the law is condensed: the interface opening
``delta`` is solved from the equilibrium ``k_e (g - delta) = T(delta)`` of the two springs, in
closed form per branch (the law is piecewise linear):

- elastic (A1, B, compression): ``p = k_s g`` with the series stiffness
  ``k_s = k / (1 + k c_e)``, ``c_e = 1 / k_e``, ``k`` the interface's current (secant or
  penalty) stiffness;
- damage (A2-A4): with the governing total gap ``G = max(g_n, |g_t| / NT)`` and the softening
  slope ``s = (p_lim - p_res) / (delta_res - delta_lim)``, the interface's governing opening is
  ``x = g_max + (G - g_max - c_e p_max) / (1 - s c_e)`` if that lies below ``delta_res`` with
  ``1 - s c_e > 0`` (stable softening); otherwise (``s > k_e``: snap-back, or past
  ``delta_res``) the bond breaks in this step (``D = 1``), as a displacement-driven pair of a
  stiff interface and a soft spring does: the spring's energy ``p^2 / (2 k_e)`` is released at
  the snap (see ``docs/contact_laws.md``).

Everything is written with compliances, so that ``k_e = inf`` (``c_e = 0``, the default) is the
thesis's law itself, and no ``1 / k0`` difference of large numbers appears when ``k0 >> k_e``.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ..._validation import check_nonnegative, check_positive, is_concrete
from .base import EXACT, AbstractRelaxation, on_contacts

__all__ = [
    "CZMParams",
    "CZMState",
    "czm_fatigue",
    "czm_fatigue_contacts",
    "czm_initial_state",
    "czm_interface_opening",
]

_F = jnp.float64


def _arr(x: ArrayLike) -> Array:
    return jnp.asarray(x, dtype=_F)


class CZMParams(eqx.Module):
    """Parameters of the CZM-fatigue law (Annex III's eight inputs; Tab. C-4/C-5).

    Each field is an array: a scalar (one material for every contact) or an array of shape
    ``(n,)`` (one value per contact, for :func:`czm_fatigue_contacts`). Defaults are the thesis's
    Tab. C-5 with ``p_lim = 800 MPa`` and ``delta_res = 0.002 um``.

    **Arguments:**

    - `k0`: initial (and compressive) contact stiffness per unit interface, Pa/m
      (Tab. C-5: 1e6 MPa/um = 1e18 Pa/m).
    - `p_lim`: ultimate normal strength, Pa.
    - `delta_res`: normal opening at full damage, m; must exceed ``delta_lim = p_lim / k0``.
    - `p_res`: residual normal cohesion at full damage, Pa (>= 0).
    - `p_f`: fatigue threshold pressure, Pa (>= 0), the same in both directions.
    - `dD_f_n`: normal fatigue-damage rate, 1/Pa (>= 0) (Tab. C-5: 0.001 1/MPa = 1e-9 1/Pa).
    - `dD_f_t`: tangential fatigue-damage rate, 1/Pa (>= 0); defaults to `dD_f_n`.
    - `nt_ratio`: ratio tangential / normal of the strengths and extensions (> 0): the
      tangential ``p_lim``, ``p_res`` and ``delta_res`` are the normal ones times `nt_ratio`.
    - `k_e`: stiffness per unit interface of the elastic spring in series with the interface
      (the grains' compliance), Pa/m, the same normal and tangential (> 0; ``math.inf``, the
      default: none, the interface law alone). Stored as its inverse, the field `compliance`
      (m/Pa).
    """

    k0: Float[Array, "*n"]
    p_lim: Float[Array, "*n"]
    delta_res: Float[Array, "*n"]
    p_res: Float[Array, "*n"]
    p_f: Float[Array, "*n"]
    dD_f_n: Float[Array, "*n"]
    dD_f_t: Float[Array, "*n"]
    nt_ratio: Float[Array, "*n"]
    compliance: Float[Array, "*n"]

    def __init__(
        self,
        k0: ArrayLike = 1e18,
        p_lim: ArrayLike = 800e6,
        delta_res: ArrayLike = 2e-9,
        p_res: ArrayLike = 0.0,
        p_f: ArrayLike = 10e6,
        dD_f_n: ArrayLike = 1e-9,
        dD_f_t: ArrayLike | None = None,
        nt_ratio: ArrayLike = 1.0,
        k_e: ArrayLike = math.inf,
    ):
        dD_f_t = dD_f_n if dD_f_t is None else dD_f_t
        check_positive("k0", k0, "Pa/m")
        check_positive("p_lim", p_lim, "Pa")
        check_positive("delta_res", delta_res, "m")
        check_nonnegative("p_res", p_res, "Pa")
        check_nonnegative("p_f", p_f, "Pa")
        check_nonnegative("dD_f_n", dD_f_n, "1/Pa")
        check_nonnegative("dD_f_t", dD_f_t, "1/Pa")
        check_positive("nt_ratio", nt_ratio, "(dimensionless)")
        if is_concrete(k_e):
            ke = np.asarray(k_e, dtype=float)
            if not np.all(ke > 0):  # inf allowed (no spring); NaN, 0 and negatives refused
                raise ValueError(
                    f"k_e = {float(np.min(ke)):.6g} Pa/m is out of range: valid range is "
                    "(0, inf] Pa/m (inf: no elastic spring in series)"
                )
            compliance = 1.0 / ke
        else:
            compliance = 1.0 / jnp.asarray(k_e, dtype=_F)
        if is_concrete((k0, p_lim, delta_res)):
            # numpy, not jnp: under jit a jnp result is traced even from constant inputs
            d_lim = np.asarray(p_lim, dtype=float) / np.asarray(k0, dtype=float)
            if np.any(d_lim >= np.asarray(delta_res, dtype=float)):
                raise ValueError(
                    f"delta_res = {float(np.min(np.asarray(delta_res))):.6g} m must exceed "
                    f"delta_lim = p_lim / k0 = {float(np.max(d_lim)):.6g} m (the gap at the "
                    "peak): "
                    "raise delta_res or k0, or lower p_lim"
                )
        self.k0 = _arr(k0)
        self.p_lim = _arr(p_lim)
        self.delta_res = _arr(delta_res)
        self.p_res = _arr(p_res)
        self.p_f = _arr(p_f)
        self.dD_f_n = _arr(dD_f_n)
        self.dD_f_t = _arr(dD_f_t)
        self.nt_ratio = _arr(nt_ratio)
        self.compliance = _arr(compliance)

    @property
    def k_e(self) -> Array:
        """Stiffness of the elastic spring in series, ``1 / compliance``, Pa/m (inf: none)."""
        c = self.compliance
        return jnp.where(c > 0, 1.0 / jnp.where(c > 0, c, 1.0), jnp.inf)

    @property
    def series_stiffness(self) -> Array:
        """Stiffness of an intact (or compressed) node pair, ``k0 / (1 + k0 c_e)``, Pa/m: the
        interface's ``k0`` in series with the spring ``k_e`` (the stiffness that acts, which
        sets the stable time step and the matrix's modulus)."""
        return self.k0 / (1.0 + self.k0 * self.compliance)

    @property
    def softening_slope(self) -> Array:
        """Slope ``s = (p_lim - p_res) / (delta_res - delta_lim)`` of the softening branch,
        Pa/m; with ``k_e < s`` the bond snaps back (breaks in one step at its peak)."""
        return (self.p_lim - self.p_res) / (self.delta_res - self.delta_lim)

    @property
    def delta_lim(self) -> Array:
        """Normal gap at the peak, ``p_lim / k0``, m."""
        return self.p_lim / self.k0

    @property
    def fracture_energy_n(self) -> Array:
        """Mode-I critical fracture energy ``G_c,I = p_lim delta_res / 2`` (C.14), J/m^2."""
        return 0.5 * self.p_lim * self.delta_res

    def per_side(self, sides: int = 2) -> "CZMParams":
        """Parameters for an interface detected from ``sides`` bodies (node-to-segment each way).

        jaxwear's kernel is a one-sided pair formulation: one contact carries the bond's whole
        strength. When an engine detects the same interface from both sides, each detection must
        carry ``1/sides`` of it: the stiffness and every pressure are divided by ``sides`` (so the
        gaps ``delta_lim``, ``delta_res`` are unchanged) and the fatigue rates multiplied by
        ``sides`` (so that each side's damage increment, whose pressure ratio is unchanged and
        whose pressure increment is divided by ``sides``, stays the bond's). The sum of the
        tractions of the ``sides`` detections then equals the one-sided traction, with the same
        damage.

        **Arguments:**

        - `sides`: number of detections of the interface (static int >= 1).

        **Returns:**

        The per-detection :class:`CZMParams`.
        """
        if int(sides) != sides or sides < 1:
            raise ValueError(f"sides = {sides} must be an integer >= 1")
        f = float(sides)
        out = CZMParams(
            k0=self.k0 / f, p_lim=self.p_lim / f, delta_res=self.delta_res,
            p_res=self.p_res / f, p_f=self.p_f / f, dD_f_n=self.dD_f_n * f,
            dD_f_t=self.dD_f_t * f, nt_ratio=self.nt_ratio,
        )
        return eqx.tree_at(lambda p: p.compliance, out, self.compliance * f)

    @property
    def fracture_energy_t(self) -> Array:
        """Mode-II critical fracture energy ``G_c,II = NT^2 p_lim delta_res / 2`` (C.14), J/m^2."""
        return 0.5 * self.nt_ratio**2 * self.p_lim * self.delta_res


class CZMState(eqx.Module):
    """History of one bond (32 bytes: four float64 scalars, or arrays of shape ``(n,)``).

    **Arguments:**

    - `damage`: damage ``D`` in [0, 1] (0 intact, 1 broken), dimensionless.
    - `p_n_prev`: tensile part ``max(p_n, 0)`` of the normal traction at the previous step, Pa.
    - `p_t_prev`: magnitude ``|p_t|`` of the tangential traction at the previous step, Pa.
    - `slip_t`: tangential slip of the broken bond (case B), m; 0 while ``D < 1``.
    """

    damage: Float[Array, "*n"]
    p_n_prev: Float[Array, "*n"]
    p_t_prev: Float[Array, "*n"]
    slip_t: Float[Array, "*n"]


def czm_initial_state(shape: int | tuple[int, ...] = ()) -> CZMState:
    """Intact bonds (``D = 0``, no previous traction, no slip): Annex III's INITIALIZECZM.

    **Arguments:**

    - `shape`: shape of the batch of contacts (``()`` for one contact).

    **Returns:**

    A :class:`CZMState` with every leaf zeros of that shape (float64).
    """
    z = jnp.zeros(shape, dtype=_F)
    return CZMState(damage=z, p_n_prev=z, p_t_prev=z, slip_t=z)


def _series(k, c_e):
    """Stiffness of an interface of stiffness ``k`` in series with a spring of compliance
    ``c_e``: ``k / (1 + k c_e)`` (= ``k`` for ``c_e = 0``; no difference of large numbers)."""
    return k / (1.0 + k * c_e)


def _tractions(rel, gap_n, gap_t, k, k_c, p_max, nt, s_g, s_p):
    """Secant tractions of a bond whose damage gives the (series) stiffness ``k`` and strength
    ``p_max``; ``k_c`` is the (series) compressive stiffness. The interface law
    ``min(k_i delta, p_max)`` is monotone, so in series with a linear spring it stays
    ``min(k g, p_max)`` with the series stiffness ``k``."""
    p_n = rel.select(gap_n, s_g, rel.minimum(k * gap_n, p_max, s_p), k_c * gap_n)
    p_t = rel.clip(k * gap_t, -nt * p_max, nt * p_max, s_p)
    return p_n, p_t


def _fatigue_increment(rel, p, p_prev, p_f, p_max, dD_f, s_p):
    """C.17 / Annex III A1: ``dD_f (p - p_f)/(p_max - p_f) (p - p_prev)`` if ``p > p_f`` and
    ``p > p_prev``, else 0 (written as a product of two ``max(., 0)``)."""
    excess = rel.relu(p - p_f, s_p)
    span = p_max - p_f
    ok = span > 0
    ratio = jnp.where(ok, excess / jnp.where(ok, span, 1.0), 0.0)
    return ratio * dD_f * rel.relu(p - p_prev, s_p)


def czm_fatigue(
    params: CZMParams,
    state: CZMState,
    gap_n: Float[ArrayLike, ""],
    gap_t: Float[ArrayLike, ""],
    relaxation: AbstractRelaxation = EXACT,
    *,
    fatigue: bool = True,
) -> tuple[Float[Array, ""], Float[Array, ""], CZMState]:
    """One step of the CZM-fatigue law on one bond (Annex III, cases A1-A4 and B).

    **Arguments:**

    - `params`: :class:`CZMParams` (scalar leaves).
    - `state`: :class:`CZMState` of the bond before the step (scalar leaves).
    - `gap_n`: normal gap, m (> 0 opening, < 0 overlap).
    - `gap_t`: tangential gap (relative sliding since the bond was created), m.
    - `relaxation`: :class:`jaxwear.ExactRelaxation` (default, the exact law) or
      :class:`jaxwear.SmoothRelaxation` (for calibration).
    - `fatigue`: Python bool (static, default True). False traces the monotonic law only: the
      fatigue increments of case A1 are not built at all (the result equals the full law with
      ``dD_f_n = dD_f_t = 0``, which the engine uses for a scene without fatigue).

    **Returns:**

    ``(traction_n, traction_t, new_state)``: normal traction, Pa (> 0 tensile, < 0
    compressive), tangential traction, Pa (sign of the elastic tangential gap), and the
    updated :class:`CZMState`.
    """
    gap_n = jnp.asarray(gap_n, dtype=_F)
    gap_t = jnp.asarray(gap_t, dtype=_F)
    rel = relaxation
    k0, nt, p_f = params.k0, params.nt_ratio, params.p_f
    c_e = params.compliance  # 0: the interface law alone
    d_lim = params.p_lim / k0
    d_res = params.delta_res
    s_g = d_lim  # width of the gap switches (smooth relaxation only)
    s_p = params.p_lim  # width of the pressure switches
    D = state.damage
    k_c = _series(k0, c_e)  # compression: k0 in series with the spring

    # --- CASE A: the bond is not broken; current elastic limit from the damage
    g_max = d_lim * (1.0 - D) + d_res * D
    p_max = params.p_lim * (1.0 - D) + params.p_res * D
    k = p_max / g_max
    # the governing total gap: tangential gaps compare through their own limits NT * g_max
    G = rel.maximum(gap_n, rel.absolute(gap_t, s_g) / nt, s_g)
    # the interface's share of it on the current secant branch: G k_e / (k_e + k)
    r = G / (1.0 + k * c_e)

    # A1: elastic, damage by fatigue only (tractions with the damage at the start of the step)
    pn_1, pt_1 = _tractions(rel, gap_n, gap_t, _series(k, c_e), k_c, p_max, nt, s_g, s_p)
    if fatigue:
        dD_n = _fatigue_increment(
            rel, rel.relu(pn_1, s_p), state.p_n_prev, p_f, p_max, params.dD_f_n, s_p
        )
        dD_t = _fatigue_increment(
            rel, rel.absolute(pt_1, s_p), state.p_t_prev, p_f, nt * p_max, params.dD_f_t, s_p
        )
        D_1 = jnp.minimum(D + dD_n + dD_t, 1.0)
    else:
        D_1 = D

    # A2 / A3 / A4: monotonic damage from the more damaging direction (C.18). The interface's
    # governing opening x solves k_e (G - x) = p_max - s (x - g_max) (the softening line through
    # (g_max, p_max)): x = g_max + (G - g_max - c_e p_max) / (1 - s c_e) while 1 - s c_e > 0
    # (stable softening); a snap-back (s c_e >= 1) or an x past delta_res breaks the bond (D = 1).
    # With c_e = 0: x = G, the thesis's law.
    slope = (params.p_lim - params.p_res) / (d_res - d_lim)
    den = 1.0 - slope * c_e
    stable = den > 0
    x = jnp.where(
        stable, g_max + (G - g_max - c_e * p_max) / jnp.where(stable, den, 1.0), d_res
    )
    D_m = rel.ratchet(D, rel.clip((x - d_lim) / (d_res - d_lim), 0.0, 1.0, 1.0), 1.0)
    D_m = jnp.minimum(D_m, 1.0)  # exact bound, so that D stays in [0, 1] when relaxed too
    g_max_m = d_lim * (1.0 - D_m) + d_res * D_m
    p_max_m = params.p_lim * (1.0 - D_m) + params.p_res * D_m
    k_m = _series(p_max_m / g_max_m, c_e)
    pn_m, pt_m = _tractions(rel, gap_n, gap_t, k_m, k_c, p_max_m, nt, s_g, s_p)

    over = r - g_max  # > 0: a current elastic limit is exceeded (A2-A4)
    pn_a = rel.select(over, s_g, pn_m, pn_1)
    pt_a = rel.select(over, s_g, pt_m, pt_1)
    D_a = rel.select(over, s_g, D_m, D_1)

    # --- CASE B: broken bond, plain cohesive contact (cut-off p_res, shear cap NT p_res), its
    # penalty k0 in series with the spring; the slip is the total tangential gap less the elastic
    # part p_t / k_c of both springs
    p_res = params.p_res
    pn_b = rel.select(gap_n, s_g, rel.minimum(k_c * gap_n, p_res, s_p), k_c * gap_n)
    cap = nt * p_res
    pt_b = rel.clip(k_c * (gap_t - state.slip_t), -cap, cap, s_p)
    slip_b = gap_t - pt_b / k_c

    broken = D >= 1.0
    p_n = jnp.where(broken, pn_b, pn_a)
    p_t = jnp.where(broken, pt_b, pt_a)
    new_state = CZMState(
        damage=jnp.where(broken, D, D_a),
        p_n_prev=rel.relu(p_n, s_p),
        p_t_prev=rel.absolute(p_t, s_p),
        slip_t=jnp.where(broken, slip_b, state.slip_t),
    )
    return p_n, p_t, new_state


def czm_interface_opening(
    params: CZMParams, gap_n: Float[ArrayLike, ""], gap_t: Float[ArrayLike, ""],
    traction_n: Float[ArrayLike, ""], traction_t: Float[ArrayLike, ""],
) -> tuple[Float[Array, ""], Float[Array, ""]]:
    """Interface opening ``delta = g - c_e p`` (normal, tangential), m, of a node pair whose total
    gaps are ``g`` (m) and tractions ``p`` (Pa): the gap less the elastic spring's stretch.

    **Returns:** ``(delta_n, delta_t)``, m (equal to the gaps when ``k_e = inf``).
    """
    c_e = params.compliance
    return (
        jnp.asarray(gap_n, _F) - c_e * jnp.asarray(traction_n, _F),
        jnp.asarray(gap_t, _F) - c_e * jnp.asarray(traction_t, _F),
    )


czm_fatigue_contacts = on_contacts(czm_fatigue)

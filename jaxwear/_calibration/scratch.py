"""Multi-pass micro-scratch test: geometry, scratch hardness and the hardening law.

From the residual groove depth ``h_r`` of a spherical tip of radius ``R_s`` under a load
``F_s`` (thesis B.1.2):

- contact half-width ``a_s = sqrt(2 R_s h_r - h_r^2)``           (B.4)
- attack angle ``theta_s = arcsin(a_s / R_s)``                    (B.5)
- scratch hardness ``H_s = F_s / (pi a_s^2 / 2)``                 (B.6, half-disc front contact)

The hardness of successive passes follows ``H_s(n) = H* + dH exp(-kappa n)`` (B.7); the fit
ignores the first pass by default (the thesis does: it reflects the initial surface state).

The numerical (2D) scratch of C.3.2 is loaded so that its Hertz peak pressure equals that of
the 3D experiment (C.19–C.23): see ``hertz.py``.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._numerics.curve_fit import check_positive_data, curve_fit
from .._numerics.least_squares import FitReport, LeastSquaresResult
from .._validation import check_positive, check_range

__all__ = [
    "scratch_half_width",
    "attack_angle",
    "scratch_hardness",
    "residual_depth_from_hardness",
    "hardening_law",
    "ScratchFit",
    "fit_scratch_hardness",
]


def _f(x):
    return jnp.asarray(x, dtype=float)


def _check_depth(h_r, R_s):
    check_positive("R_s", R_s, "m")
    check_positive("h_r", h_r, "m")
    if np.all(np.isfinite(np.asarray(R_s, dtype=float))):
        check_range("h_r", h_r, 0.0, float(np.min(R_s)), unit="m", lo_open=True)


def scratch_half_width(h_r: ArrayLike, R_s: ArrayLike) -> Float[Array, "..."]:
    """Contact half-width ``a_s = sqrt(2 R_s h_r - h_r^2)`` (B.4).

    **Arguments:** ``h_r``: residual depth, m, in (0, R_s]; ``R_s``: tip radius, m.

    **Returns:** ``a_s``, m, broadcast shape.
    """
    _check_depth(h_r, R_s)
    h, R = _f(h_r), _f(R_s)
    return jnp.sqrt(h * (2.0 * R - h))


def attack_angle(h_r: ArrayLike, R_s: ArrayLike) -> Float[Array, "..."]:
    """Attack angle ``theta_s = arcsin(a_s / R_s)`` (B.5).

    **Arguments:** ``h_r``: residual depth, m; ``R_s``: tip radius, m.

    **Returns:** ``theta_s``, rad, in (0, pi/2].
    """
    return jnp.arcsin(scratch_half_width(h_r, R_s) / _f(R_s))


def scratch_hardness(F_s: ArrayLike, h_r: ArrayLike, R_s: ArrayLike) -> Float[Array, "..."]:
    """Scratch hardness ``H_s = F_s / (pi a_s^2 / 2)`` (B.6).

    **Arguments:** ``F_s``: normal load, N (> 0); ``h_r``: residual depth, m; ``R_s``: m.

    **Returns:** ``H_s``, Pa.
    """
    check_positive("F_s", F_s, "N")
    a = scratch_half_width(h_r, R_s)
    return _f(F_s) / (0.5 * jnp.pi * a**2)


def residual_depth_from_hardness(
    F_s: ArrayLike, H_s: ArrayLike, R_s: ArrayLike
) -> Float[Array, "..."]:
    """Inverse of B.4 + B.6: ``h_r = R_s - sqrt(R_s^2 - 2 F_s / (pi H_s))`` (shallow root).

    **Arguments:** ``F_s``: N; ``H_s``: Pa (> 2 F_s / (pi R_s^2)); ``R_s``: m.

    **Returns:** ``h_r``, m.
    """
    check_positive("F_s", F_s, "N")
    check_positive("H_s", H_s, "Pa")
    check_positive("R_s", R_s, "m")
    a2 = 2.0 * _f(F_s) / (jnp.pi * _f(H_s))
    R = _f(R_s)
    return a2 / (R + jnp.sqrt(R**2 - a2))  # = R - sqrt(R^2 - a2), without cancellation


def hardening_law(params: dict, n_pass: Array) -> Array:
    """``H_s(n) = H_star + delta_H exp(-kappa n)`` (B.7); params in Pa, Pa, -; returns Pa."""
    return params["H_star"] + params["delta_H"] * jnp.exp(-params["kappa"] * n_pass)


@dataclasses.dataclass(frozen=True)
class ScratchFit(FitReport):
    """Fitted hardening law: ``params`` / ``stderr`` with ``H_star`` (Pa), ``delta_H`` (Pa),
    ``kappa`` (-); ``r2``, ``aic`` (from linear residuals expressed in GPa), ``passes`` and
    ``hardness`` (Pa) of the points used, ``skip_first``, and the raw :class:`LeastSquaresResult`
    ``lsq`` (fitted in GPa for conditioning)."""

    params: dict[str, float]
    stderr: dict[str, float]
    r2: float
    aic: float
    passes: np.ndarray
    hardness: np.ndarray
    skip_first: bool
    lsq: LeastSquaresResult

    def predict(self, n_pass) -> np.ndarray:
        """Scratch hardness (Pa) of the fitted law at pass numbers ``n_pass``."""
        return np.asarray(hardening_law(self.params, jnp.asarray(n_pass, dtype=float)))


def fit_scratch_hardness(
    passes: ArrayLike, hardness: ArrayLike, *, skip_first: bool = True, max_steps: int = 2000
) -> ScratchFit:
    """Fit ``H_s = H* + dH exp(-kappa n)`` (B.7) to the scratch hardness of successive passes.

    **Arguments:** ``passes``: pass numbers ``n_s`` (1, 2, ...), shape (N,); ``hardness``:
    ``H_s``, Pa, shape (N,), > 0; ``skip_first``: drop the points of pass 1 (default, as the
    thesis); ``max_steps``: L-BFGS iteration cap.

    **Returns:** :class:`ScratchFit` (all three parameters kept positive). Raises
    ``ValueError`` on bad data (non-finite, non-positive, fewer than 3 points used) and
    ``RuntimeError`` if the fit has not converged within ``max_steps``.
    """
    n, H = check_positive_data(passes, hardness, "passes", "-", "hardness", "Pa")
    if skip_first:
        keep = n != 1
        n, H = n[keep], H[keep]
    if n.size < 3:
        raise ValueError(f"{n.size} passes left to fit are fewer than the 3 parameters")
    Hg = H / 1e9
    # start: H* slightly below the last value, decay from the first two points.
    order = np.argsort(n)
    n_s, H_s = n[order], Hg[order]
    h_star0 = 0.95 * H_s[-1]
    d0, d1 = max(H_s[0] - h_star0, 1e-3 * H_s[0]), max(H_s[-1] - h_star0, 1e-6 * H_s[0])
    kappa0 = float(np.clip(np.log(d0 / d1) / max(n_s[-1] - n_s[0], 1.0), 1e-3, 5.0))
    dh0 = d0 * np.exp(kappa0 * n_s[0])
    res = curve_fit(
        hardening_law,
        n,
        Hg,
        {"H_star": h_star0, "delta_H": dh0, "kappa": kappa0},
        max_steps=max_steps,
    )
    scale = {"H_star": 1e9, "delta_H": 1e9, "kappa": 1.0}
    return ScratchFit(
        params={k: float(res.params[k]) * s for k, s in scale.items()},
        stderr={k: float(res.stderr[k]) * s for k, s in scale.items()},
        r2=float(res.r2),
        aic=float(res.aic),
        passes=n,
        hardness=H,
        skip_first=skip_first,
        lsq=res,
    )

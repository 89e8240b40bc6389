"""Profile roughness parameters Ra, Rq, Rsk, Rku (thesis Eq. C.1-C.4), in pure ``jax.numpy``.

Heights are measured from the mean line: ``z' = z - mean(z)`` (``detrend="mean"``), or from the
least-squares straight line through the profile (``detrend="linear"``, which needs the abscissae).
All four parameters are moments of the height distribution of equally weighted samples:

    Ra = mean |z'|,  Rq = sqrt(mean z'^2),  Rsk = mean z'^3 / Rq^3,  Rku = mean z'^4 / Rq^4.

Rsk and Rku are the (biased, population) skewness and kurtosis - ``scipy.stats.skew`` and
``scipy.stats.kurtosis(fisher=False)`` with their default ``bias=True``. For a flat
profile (Rq below 16 ulps of the heights, the rounding left by the mean removal) Ra = Rq = 0,
and Rsk, Rku are undefined and returned as NaN, with zero (not NaN) gradients thanks to the
double-``where``.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

__all__ = ["Roughness", "roughness_parameters"]


class Roughness(eqx.Module):
    """Roughness parameters of a profile.

    - `ra` (m): arithmetic mean deviation, Eq. C.1.
    - `rq` (m): root-mean-square deviation, Eq. C.2.
    - `rsk` (-): skewness, Eq. C.3 (NaN for a flat profile).
    - `rku` (-): kurtosis, Eq. C.4 (3 for a Gaussian height distribution; NaN if flat).
    """

    ra: Float[Array, "..."]
    rq: Float[Array, "..."]
    rsk: Float[Array, "..."]
    rku: Float[Array, "..."]


def roughness_parameters(z, x=None, *, detrend: str = "mean") -> Roughness:
    """Ra, Rq, Rsk, Rku of sampled profiles (Eq. C.1-C.4).

    **Arguments**
    - `z`: (..., N) profile heights (m), equally weighted samples along the last axis.
    - `x`: (N,) or (..., N) abscissae (m); needed only for ``detrend="linear"``.
    - `detrend`: ``"mean"`` (heights from the mean line, the thesis's definition) or
      ``"linear"`` (from the least-squares line).

    **Returns** a :class:`Roughness` with arrays of shape (...,).
    Pure ``jax.numpy``: works under ``jit``, ``grad`` and ``vmap``.
    """
    if detrend not in ("mean", "linear"):
        raise ValueError(f'detrend = {detrend!r} is not an option: use "mean" or "linear"')
    z = jnp.asarray(z)
    if z.ndim < 1 or z.shape[-1] < 2:
        raise ValueError(f"z must hold at least 2 samples along its last axis, got shape {z.shape}")
    zp = z - jnp.mean(z, axis=-1, keepdims=True)
    if detrend == "linear":
        if x is None:
            raise ValueError('detrend = "linear" needs the abscissae x (m)')
        x = jnp.broadcast_to(jnp.asarray(x), z.shape)
        xp = x - jnp.mean(x, axis=-1, keepdims=True)
        slope = jnp.sum(xp * zp, axis=-1, keepdims=True) / jnp.sum(xp * xp, axis=-1, keepdims=True)
        zp = zp - slope * xp
    m2 = jnp.mean(zp**2, axis=-1)
    # flat within rounding: mean removal leaves residues of a few ulps of the heights
    eps = jnp.finfo(zp.dtype).eps
    flat = m2 <= (16.0 * eps * jnp.max(jnp.abs(z), axis=-1)) ** 2
    m2_safe = jnp.where(flat, 1.0, m2)
    rq = jnp.where(flat, 0.0, jnp.sqrt(m2_safe))
    ra = jnp.where(flat, 0.0, jnp.mean(jnp.abs(zp), axis=-1))
    rsk = jnp.where(flat, jnp.nan, jnp.mean(zp**3, axis=-1) / m2_safe**1.5)
    rku = jnp.where(flat, jnp.nan, jnp.mean(zp**4, axis=-1) / m2_safe**2)
    return Roughness(ra=ra, rq=rq, rsk=rsk, rku=rku)

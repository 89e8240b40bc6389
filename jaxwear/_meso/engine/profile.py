"""Profiled (rough) workpiece surfaces: periodic piecewise-linear height profiles.

The workpiece surface of a profiled scene is ``y = y_w + z(x - x_w)``, with ``(x_w, y_w)`` the
workpiece's position and ``z`` periodic over the scene's period ``L``, given by its heights
``z_k`` at ``n_w`` equally spaced points ``x_k = k L / n_w`` and linear between them. The debris
contour nodes contact it node-to-segment (``step._wall_terms``; docs/mesoscale_engine.md).
"""

from __future__ import annotations

import math

import numpy as np

from ..._validation import check_positive, check_range

__all__ = ["MAX_PROFILE_SLOPE", "check_profile", "sinusoid_profile", "profile_height"]

MAX_PROFILE_SLOPE = 1.0
"""Largest |dz/dx| of a workpiece profile (45 degrees): the node-to-segment rule picks the
segment under a node by its x, which stops being the nearest segment on steeper flanks."""


def check_profile(heights, length: float) -> np.ndarray:
    """Validate a workpiece profile and return it as a float64 array.

    **Arguments:**

    - `heights`: (n_w,) heights ``z_k`` (m) at ``x_k = k length / n_w``, ``n_w >= 2``, finite.
    - `length`: the period ``L`` (m).

    **Returns:** the (n_w,) heights. Raises ``ValueError`` naming the parameter, its value and
    the valid range: fewer than 2 points, non-finite heights, or a segment steeper than
    :data:`MAX_PROFILE_SLOPE`.
    """
    check_positive("length", length, "m")
    z = np.asarray(heights, dtype=float)
    if z.ndim != 1 or z.shape[0] < 2:
        raise ValueError(
            f"workpiece_profile has shape {z.shape}: it must be a 1-D array of n_w >= 2 heights (m)"
        )
    if not np.all(np.isfinite(z)):
        raise ValueError("workpiece_profile has non-finite heights: every z_k must be finite (m)")
    dx = length / z.shape[0]
    slope = (np.roll(z, -1) - z) / dx
    k = int(np.argmax(np.abs(slope)))
    if abs(slope[k]) > MAX_PROFILE_SLOPE:
        raise ValueError(
            f"workpiece_profile slope = {slope[k]:.6g} (segment {k}, "
            f"{math.degrees(math.atan(abs(slope[k]))):.3g} degrees) is steeper than the valid "
            f"range |dz/dx| <= {MAX_PROFILE_SLOPE} (45 degrees): lower the amplitude or lengthen "
            "the wavelength"
        )
    return z


def sinusoid_profile(
    amplitude: float, wavelength: float, length: float, points_per_wavelength: int = 32
) -> np.ndarray:
    """Heights (m) of the sinusoid ``z(x) = amplitude sin(2 pi x / wavelength)`` at
    ``points_per_wavelength`` points per wavelength over the period.

    **Arguments:**

    - `amplitude`: A >= 0, m (0: a flat workpiece, all heights zero).
    - `wavelength`: lambda > 0, m; ``length / wavelength`` must be an integer (periodic).
    - `length`: the scene's period L_x, m.
    - `points_per_wavelength`: profile points per wavelength (4 .. 4096).

    **Returns:** the (n_w,) heights, ``n_w = points_per_wavelength length / wavelength``,
    validated by :func:`check_profile` (its largest slope ``2 pi A / lambda``, less the chord's
    rounding, must not exceed :data:`MAX_PROFILE_SLOPE`).
    """
    check_range("amplitude", amplitude, 0.0, 1.0, unit="m")
    check_positive("wavelength", wavelength, "m")
    check_positive("length", length, "m")
    check_range("points_per_wavelength", points_per_wavelength, 4, 4096, unit="points")
    periods = length / wavelength
    n_per = round(periods)
    if n_per < 1 or abs(periods - n_per) > 1e-9 * max(periods, 1.0):
        raise ValueError(
            f"wavelength = {wavelength:.6g} m must divide length = {length:.6g} m a whole number "
            f"of times (length / wavelength = {periods:.6g}; valid: 1, 2, ...)"
        )
    n_w = int(points_per_wavelength) * n_per
    x = np.arange(n_w) * (length / n_w)
    return check_profile(amplitude * np.sin(2 * np.pi * x / wavelength), length)


def profile_height(heights, length: float, x):
    """Height ``z(x)`` (m) of the periodic piecewise-linear profile at `x` (m, any shape);
    numpy or jax arrays (jnp operations on jax inputs)."""
    import jax.numpy as jnp

    z = jnp.asarray(heights)
    n_w = z.shape[0]
    dx = length / n_w
    u = x - length * jnp.floor(x / length)
    k = jnp.clip(jnp.floor(u / dx).astype(jnp.int32), 0, n_w - 1)
    s = (jnp.roll(z, -1) - z) / dx
    return z[k] + s[k] * (u - k * dx)

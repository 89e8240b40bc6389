"""Protrusion and clearance heights and their wear rates PWR and CWR (B.45–B.46).

The thesis measures both from the diamond tip ``d_i``: ``h_c = |Cl - d|`` "far enough from the
diamond", ``h_p = |Pr - d|`` "close to the diamond in the upstream direction" (B.4.1), and
their growth per sliding distance over the polishing stage (``t <= 367 s``) is CWR and PWR.
It does not say where exactly. jaxwear's definitions (reproducible; positions are arguments):

- the **centre line** is the line through the tip along the sliding direction (``y = y_tip``);
  **upstream** is where the slurry comes from, ``-x`` for ``u1 + u2 > 0`` (the side of positive
  pressure, Fig. B-33's "flow from left to right");
- **clearance** ``h_c(t) = h_c0 + w(x_tip - d_c, y_tip) - delta_D``: tip-to-matrix height at
  the distance ``d_c`` upstream of the tip (default ``d_c = L_D``, one diamond length: past the
  crater, still inside the loaded film; its sensitivity is reported);
- **protrusion** ``h_p(t) = h_c0 + max w - delta_D``, the max of the (capped) worn depth on
  the upstream centre line: the bottom of the crater in front of the diamond, at the latest
  where the receding matrix meets the diamond's face (the cap keeps ``w`` at or below the
  pyramid, so no point of the diamond above the matrix counts); it never decreases;
- ``PWR = (h_p(t_m) - h_p(0)) / (|u2 - u1| t_m)``, ``CWR`` likewise, ``t_m = 367 s`` (end of
  the polishing stage, where the experiment's two points are).

``w`` is read on the centre line by bilinear interpolation of the cell field
(:func:`~jaxwear._macro.geometry.interpolate_cells`).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ..._validation import is_concrete
from ..geometry import interpolate_cells

__all__ = ["clearance_height", "protrusion_height", "wear_rate_per_distance"]


def _tip(gap):
    if not getattr(gap, "diamonds", ()):
        raise ValueError("protrusion and clearance are measured from a diamond tip: the gap "
                         "has no diamond (give Gap(h_c0, PyramidDiamond(...)))")
    return gap.diamonds[0]


def _upstream(u1, u2) -> Array:
    return jnp.where(jnp.asarray(u1) + jnp.asarray(u2) >= 0.0, -1.0, 1.0)


def clearance_height(grid, gap, worn, u1, u2, distance=None) -> Array:
    """``h_c`` (m) for worn-depth fields `worn` (m, ``(..., ny, nx)``), see module notes.

    **Arguments:** `grid`, `gap` (with a diamond), `worn` (m), `u1`, `u2` (m/s, set the
    upstream side), `distance` upstream of the tip where clearance is read (m, > 0; default the
    diamond's `L_D`; at most the room between the tip and the upstream edge of the domain).
    **Returns:** array of shape ``worn.shape[:-2]`` (m).
    """
    d = _tip(gap)
    dist = d.L_D if distance is None else jnp.asarray(distance, jnp.float64)
    if distance is not None and not float(distance) > 0.0:
        raise ValueError(f"distance = {distance} m must be > 0 (upstream of the tip)")
    xq = d.x0 + _upstream(u1, u2) * dist
    if is_concrete((xq, dist)):
        # the point must lie inside the domain: outside it the bilinear read extrapolates
        x0, xe = float(grid.x_faces[0]), float(grid.x_faces[-1])
        room = float(jnp.where(_upstream(u1, u2) < 0, d.x0 - x0, xe - d.x0))
        if not float(dist) <= room:
            raise ValueError(f"distance = {float(dist):.6g} m is out of range: the clearance "
                             f"point must lie in the domain, valid range is (0, {room:.6g}] m "
                             "upstream of the tip")
    w = jnp.asarray(worn)
    flat = w.reshape((-1,) + w.shape[-2:])
    vals = jnp.stack([interpolate_cells(grid, f, xq, d.y0) for f in flat])
    return (gap.h_c0 + vals - d.delta_D).reshape(w.shape[:-2])


def protrusion_height(grid, gap, worn, u1, u2, n_samples: int = 2001) -> Array:
    """``h_p`` (m): the crater bottom on the upstream centre line, from the tip (module notes).

    `n_samples` points between the tip and the domain edge (static). Shapes as
    :func:`clearance_height`.
    """
    d = _tip(gap)
    up = _upstream(u1, u2)
    edge = jnp.where(up < 0, grid.x_faces[0], grid.x_faces[-1])
    xs = d.x0 + (edge - d.x0) * jnp.linspace(0.0, 1.0, int(n_samples))
    ys = jnp.full_like(xs, d.y0)
    w = jnp.asarray(worn)
    flat = w.reshape((-1,) + w.shape[-2:])

    def one(f):
        # the worn field is capped at the pyramid per cell (transient.py), so on the line it
        # is the matrix's recession or, where the pyramid is exposed, the depth of the contact
        # line reached: the max is the crater bottom at the diamond face, never a point of the
        # diamond's surface above it; a point-wise "matrix only" test is not used, because the
        # centre line lies between two cell rows whose caps are dy/2 tan(beta) deeper than the
        # line's own pyramid surface, which made h_p step down by interpolation
        return jnp.max(interpolate_cells(grid, f, xs, ys))

    vals = jnp.stack([one(f) for f in flat])
    return (gap.h_c0 + vals - d.delta_D).reshape(w.shape[:-2])


def wear_rate_per_distance(ts, heights, u1, u2, t_m=367.0) -> float:
    """``(h(t_m) - h(0)) / (|u2 - u1| t_m)`` (m/m) from heights (m) saved at times `ts` (s).

    `t_m` must be one of the saved times (to 1e-9 s): the rate is the experiment's two-point
    one, not an interpolation.
    """
    ts = np.asarray(ts, float)
    h = np.asarray(heights, float)
    i0 = int(np.argmin(np.abs(ts)))
    im = int(np.argmin(np.abs(ts - t_m)))
    if abs(ts[i0]) > 1e-9 or abs(ts[im] - t_m) > 1e-9:
        raise ValueError(f"t_m = {t_m} s and 0 s must be saved times (saved: {ts.tolist()})")
    return float((h[im] - h[i0]) / (abs(float(u2) - float(u1)) * t_m))

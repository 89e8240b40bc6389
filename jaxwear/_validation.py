"""Input checks shared by every public entry point.

Bad physical input is refused *before* anything is computed, with a message that names the
parameter, its value, its unit and the valid range. Values that are JAX tracers (inside ``jit``,
``grad`` or ``vmap``) cannot be inspected on the host; for those the checks are skipped here and
the solvers guard their results at run time with ``equinox.error_if`` instead.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import numpy as np

__all__ = ["check_finite", "check_positive", "check_nonnegative", "check_range", "is_concrete"]


def is_concrete(value: Any) -> bool:
    """True when ``value`` can be read on the host (not a tracer)."""
    leaves = jax.tree_util.tree_leaves(value)
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in leaves)


def _as_array(value: Any) -> np.ndarray | None:
    if not is_concrete(value):
        return None
    return np.asarray(value, dtype=float)


def _fmt(value: np.ndarray) -> str:
    if value.ndim == 0 or value.size == 1:
        return f"{float(value.reshape(-1)[0]):.6g}"
    return f"array of shape {value.shape} (min {np.nanmin(value):.6g}, max {np.nanmax(value):.6g})"


def _unit(unit: str) -> str:
    return f" {unit}" if unit else ""


def check_finite(name: str, value: Any, unit: str = "") -> None:
    """Raise ``ValueError`` if ``value`` holds NaN or infinity."""
    arr = _as_array(value)
    if arr is not None and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {_fmt(arr)}{_unit(unit)} must be finite (no NaN or inf)")


def check_range(
    name: str,
    value: Any,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    unit: str = "",
    lo_open: bool = False,
    hi_open: bool = False,
) -> None:
    """Raise ``ValueError`` unless every entry of ``value`` lies in the interval [lo, hi].

    ``lo_open`` / ``hi_open`` make the bounds strict. NaN and infinities are refused too.
    """
    arr = _as_array(value)
    if arr is None:
        return
    check_finite(name, arr, unit)
    below = arr <= lo if lo_open else arr < lo
    above = arr >= hi if hi_open else arr > hi
    if np.any(below) or np.any(above):
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        raise ValueError(
            f"{name} = {_fmt(arr)}{_unit(unit)} is out of range: valid range is "
            f"{left}{lo:.6g}, {hi:.6g}{right}{_unit(unit)}"
        )


def check_positive(name: str, value: Any, unit: str = "") -> None:
    """Raise ``ValueError`` unless ``value`` is finite and strictly positive."""
    check_range(name, value, 0.0, math.inf, unit=unit, lo_open=True)


def check_nonnegative(name: str, value: Any, unit: str = "") -> None:
    """Raise ``ValueError`` unless ``value`` is finite and >= 0."""
    check_range(name, value, 0.0, math.inf, unit=unit)

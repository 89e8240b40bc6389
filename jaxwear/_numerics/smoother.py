"""Smoothers of the multigrid V-cycle (:mod:`jaxwear._numerics.multigrid`), as values.

:class:`LineSmoother`: damped alternating-direction line Jacobi (x lines, then y lines; the
post-smoother in reverse order), robust on the stretched cells of graded grids.
:class:`PointSmoother`: red-black point Gauss-Seidel (red, then black; reversed after), cheaper,
for cells of aspect ratio near 1. Both make the V-cycle symmetric (an SPD preconditioner for CG).
The strings ``"line"`` and ``"point"`` are accepted wherever a smoother is (:func:`as_smoother`).
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx

__all__ = ["AbstractSmoother", "LineSmoother", "PointSmoother", "as_smoother"]


class AbstractSmoother(eqx.Module):
    """A relaxation of the multigrid V-cycle: the sweeps before (`pre`) and after (`post`,
    the reverse, for a symmetric cycle) each coarse correction. Sweeps are ``"x"``/``"y"``
    (a line-Jacobi step along x/y) or ``0``/``1`` (a Gauss-Seidel pass over one colour)."""

    name: eqx.AbstractClassVar[str]
    pre: eqx.AbstractClassVar[tuple]
    post: eqx.AbstractClassVar[tuple]


class LineSmoother(AbstractSmoother):
    """Alternating-direction damped line Jacobi (x lines, y lines; reversed after)."""

    name: ClassVar[str] = "line"
    pre: ClassVar[tuple] = ("x", "y")
    post: ClassVar[tuple] = ("y", "x")


class PointSmoother(AbstractSmoother):
    """Red-black point Gauss-Seidel (red, black; reversed after)."""

    name: ClassVar[str] = "point"
    pre: ClassVar[tuple] = (0, 1)
    post: ClassVar[tuple] = (1, 0)


_BY_NAME = {"line": LineSmoother, "point": PointSmoother}


def as_smoother(smoother) -> AbstractSmoother:
    """An :class:`AbstractSmoother` from itself or its name (``"line"``, ``"point"``);
    ``ValueError`` otherwise."""
    if isinstance(smoother, AbstractSmoother):
        return smoother
    if isinstance(smoother, str) and smoother in _BY_NAME:
        return _BY_NAME[smoother]()
    raise ValueError(
        f"smoother = {smoother!r} must be LineSmoother(), PointSmoother() or one of "
        f"{sorted(_BY_NAME)}")

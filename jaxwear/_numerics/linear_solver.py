"""Linear solvers as values: the Krylov method of a Newton step (:class:`GMRES`, the default of
the generalised and JFO Reynolds solves, whose Jacobians are not symmetric) or of a symmetric
positive definite system (:class:`CG`, the classical Reynolds equation)."""

from __future__ import annotations

import abc
from collections.abc import Callable

import equinox as eqx
from jaxtyping import Array

from .cg import pcg
from .gmres import GMRESResult, gmres

__all__ = ["AbstractLinearSolver", "CG", "GMRES"]


class AbstractLinearSolver(eqx.Module):
    """Solves ``matvec(x) = b`` from ``x = 0`` to ``||b - A x|| <= rtol ||b||`` with a
    preconditioner ``precond(r) ~ A^-1 r``."""

    @abc.abstractmethod
    def solve(self, matvec: Callable, b: Array, precond: Callable, rtol) -> GMRESResult:
        """**Returns:** a :class:`~jaxwear._numerics.gmres.GMRESResult` (`x`, `steps`,
        `residual`, `converged`)."""


class GMRES(AbstractLinearSolver):
    """Right-preconditioned restarted GMRES (:func:`~jaxwear._numerics.gmres.gmres`).

    - `restart`: Krylov dimension of a cycle (default 40); `max_steps`: most Arnoldi steps in
      all (default 200). Both static.
    """

    restart: int = eqx.field(static=True, default=40)
    max_steps: int = eqx.field(static=True, default=200)

    def __check_init__(self):
        for name in ("restart", "max_steps"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ValueError(f"GMRES.{name} = {v} must be a positive integer")

    def solve(self, matvec, b, precond, rtol):
        return gmres(matvec, b, precond, rtol=rtol, restart=self.restart,
                     max_steps=self.max_steps)


class CG(AbstractLinearSolver):
    """Preconditioned conjugate gradients (:func:`~jaxwear._numerics.cg.pcg`), for symmetric
    positive definite operators and preconditioners. `max_steps`: most iterations (static)."""

    max_steps: int = eqx.field(static=True, default=200)

    def __check_init__(self):
        if int(self.max_steps) != self.max_steps or self.max_steps < 1:
            raise ValueError(f"CG.max_steps = {self.max_steps} must be a positive integer")

    def solve(self, matvec, b, precond, rtol):
        res = pcg(matvec, b, precond, rtol=rtol, max_iter=self.max_steps)
        return GMRESResult(x=res.x, steps=res.iterations, residual=res.residual,
                           converged=res.converged)

"""Inverse calibration through the wear transient: wear-law parameters from measured PWR, CWR.

The model values are the transient's PWR and CWR over ``[0, t_m]`` (measures.py definitions);
the residuals are ``(model - measured) / sigma`` with the measurement's standard deviations, so
the fit's covariance ``(J^T J)^-1`` propagates the experimental uncertainty (no rescaling by the
residual variance: with as many residuals as parameters that variance is undefined). The fit is
Levenberg–Marquardt (Gauss–Newton with adaptive damping) in log-parameters (they stay positive):
each iteration one compiled program, the residuals (one transient) and their Jacobian by reverse
mode (one backward pass per residual through diffrax's checkpointed adjoint around the film's
implicit gradients). optax's L-BFGS was tried first: its zoom line search inlines several
transients into its compiled step, which took 4 min to compile on the loaded 2-core machine;
with two residuals and two parameters Gauss–Newton needs a handful of iterations. Standard
errors from the Jacobian at the optimum (delta method from the log-parameters).
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..._numerics.results import RESULTS
from ..._progress import progress_bar
from ..._validation import check_positive
from .measures import clearance_height, protrusion_height
from .transient import solve_wear

__all__ = ["WearFit", "WearFitError", "fit_wear_law"]


class WearFit(eqx.Module):
    """Result of :func:`fit_wear_law`: `params`, `stderr` (SI, dicts by name), `model` (the
    fitted PWR and CWR, m/m), `residual` (dimensionless, in sigmas), `law` (the fitted law),
    `steps` (iterations), `converged` (gradient norm below `gtol`)."""

    params: dict
    stderr: dict
    model: dict
    residual: np.ndarray
    law: object
    steps: int
    converged: bool


def _model(problem, law, names, theta, t_m, distance, max_steps=64):
    """(PWR, CWR) in m/m at log-parameters `theta`, and the transient's result code."""
    law = eqx.tree_at(
        lambda m: [getattr(m, n) for n in names],
        law,
        [jnp.exp(theta[i]) for i in range(len(names))],
    )
    sol = solve_wear(problem, law, t_m, save_times=[0.0, t_m], throw=False,
                     max_steps=max_steps)
    hp = protrusion_height(problem.grid, problem.gap, sol.worn, problem.u1, problem.u2)
    hc = clearance_height(problem.grid, problem.gap, sol.worn, problem.u1, problem.u2, distance)
    s = jnp.abs(problem.u2 - problem.u1) * t_m
    return jnp.stack([(hp[1] - hp[0]) / s, (hc[1] - hc[0]) / s]), sol.result


class WearFitError(RuntimeError):
    """A transient inside the wear-law fit failed: the message names the parameters and why."""


def _failure(names, theta, result) -> WearFitError:
    at = ", ".join(f"{n} = {v:.4g}" for n, v in zip(names, np.exp(np.asarray(theta)),
                                                     strict=True))
    return WearFitError(f"the wear transient failed at {at} (SI): {RESULTS[result]}")


def fit_wear_law(
    problem,
    law,
    pwr,
    cwr,
    *,
    sigma_pwr,
    sigma_cwr,
    names: Sequence[str] = ("H_star", "r_d"),
    t_m: float = 367.0,
    clearance_distance=None,
    max_steps: int = 30,
    gtol: float = 1e-2,
    rtol: float = 1e-2,
    transient_steps: int = 64,
) -> WearFit:
    """Fit the wear law's parameters `names` to a measured PWR and CWR.

    **Arguments:**

    - `problem`: the film problem (:class:`~jaxwear._macro.reynolds.problem.ReynoldsProblem`).
    - `law`: the starting wear law (its `names` fields are fitted, the rest kept).
    - `pwr`, `cwr`: measured protrusion and clearance wear rates, m/m (> 0; 1 um/m = 1e-6).
    - `sigma_pwr`, `sigma_cwr`: their standard deviations, m/m (> 0).
    - `names`: the law's positive fields to fit (default H* and r_d*).
    - `t_m`: end of the measured stage, s (default 367). `clearance_distance`: m upstream of
      the tip where clearance is read (default the diamond's L_D).
    - `max_steps`: Levenberg–Marquardt iterations (default 30); `gtol`: tolerance on the
      gradient ``J^T r`` of ``0.5 |r|^2`` in log-parameters (default 1e-2: the adaptive
      transient's own tolerance makes the residuals noisy at ~1e-3 sigma, measured in the
      notebook's recovery, so a tighter test only spends iterations); `rtol`: or stop when
      every residual is within `rtol` sigma (default 1e-2; the data are matched far inside
      their uncertainty, and the adaptive transient's noise, ~2e-3 sigma at 5 % sigma, sets a
      floor under the gradient).
    - `transient_steps`: step budget of each transient (static; default 64: the case's 367 s
      take 6-25 Bosh3 steps); a transient that fails at the start raises
      :class:`WearFitError` at once (with the parameters and the cause), one that fails at a
      trial point is a rejected step. A progress bar on a terminal shows the iterations.

    **Returns:** :class:`WearFit`.
    """
    for n, v in (
        ("pwr", pwr),
        ("cwr", cwr),
        ("sigma_pwr", sigma_pwr),
        ("sigma_cwr", sigma_cwr),
        ("t_m", t_m),
    ):
        check_positive(n, v, "m/m" if n != "t_m" else "s")
    names = tuple(names)
    for n in names:
        if not hasattr(law, n):
            raise ValueError(f"names contains {n!r}, which is not a field of {type(law).__name__}")
    target = jnp.asarray([pwr, cwr], jnp.float64)
    sigma = jnp.asarray([sigma_pwr, sigma_cwr], jnp.float64)

    def residual(theta):
        m, result = _model(problem, law, names, theta, t_m, clearance_distance,
                           transient_steps)
        return (m - target) / sigma, result

    @jax.jit
    def residual_and_jacobian(theta):
        r, result = residual(theta)
        return r, jax.jacrev(lambda th: residual(th)[0])(theta), result

    def evaluate(theta):
        r, jac, result = residual_and_jacobian(theta)
        return np.asarray(r), np.asarray(jac), result

    theta = jnp.log(jnp.asarray([getattr(law, n) for n in names], jnp.float64))
    lam, steps, converged = 1e-3, 0, False
    r, jac, result = evaluate(theta)
    if result != RESULTS.successful:  # at the start: nothing to fit from, say why at once
        raise _failure(names, theta, result)
    bar = progress_bar(max_steps, "wear-law fit (Levenberg-Marquardt)", unit="step")
    for steps in range(1, int(max_steps) + 1):  # noqa: B007 (the count is returned)
        # host loop over one compiled residual + Jacobian
        g = jac.T @ r
        if np.linalg.norm(g) <= gtol or np.max(np.abs(r)) <= rtol:
            converged = True
            break
        a = jac.T @ jac
        step_ = np.linalg.solve(a + lam * np.diag(np.diag(a) + 1e-12), -g)
        trial = theta + jnp.asarray(step_)
        r_t, jac_t, result_t = evaluate(trial)
        bar.update(1)
        bar.set_postfix_str(f"|r| = {float(np.linalg.norm(r)):.3g} sigma")
        # a failed transient (e.g. the diamond exposed) is a rejected step: damp and retry
        if (result_t == RESULTS.successful and np.all(np.isfinite(r_t))
                and r_t @ r_t < r @ r):
            theta, r, jac, lam = trial, r_t, jac_t, max(lam / 10, 1e-9)
        else:
            lam *= 10
    bar.close()
    gnorm = float(np.linalg.norm(jac.T @ r))
    converged = converged or gnorm <= gtol or float(np.max(np.abs(r))) <= rtol
    p = np.exp(np.asarray(theta))
    try:
        cov = np.linalg.inv(jac.T @ jac)
        se = p * np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        se = np.full_like(p, np.inf)  # not identifiable from these two rates
    model = np.asarray(target) + r * np.asarray(sigma)
    fitted = eqx.tree_at(lambda m: [getattr(m, n) for n in names], law, [jnp.asarray(v) for v in p])
    return WearFit(
        dict(zip(names, p.tolist(), strict=False)),
        dict(zip(names, se.tolist(), strict=False)),
        {"PWR": float(model[0]), "CWR": float(model[1])},
        r,
        fitted,
        steps,
        converged,
    )


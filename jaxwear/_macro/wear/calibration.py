"""Inverse calibration through the wear transient: wear-law parameters from measured PWR, CWR.

The model values are the transient's PWR and CWR over ``[0, t_m]`` (measures.py definitions);
the residuals are ``(model - measured) / sigma`` with the measurement's standard deviations, so
the fit's covariance ``(J^T J)^-1`` propagates the experimental uncertainty (no rescaling by the
residual variance: with as many residuals as parameters that variance is undefined). The fit
runs optax L-BFGS (zoom line search) on ``0.5 |r|^2`` in log-parameters (the parameters stay
positive); each loss evaluation is one transient, each gradient one reverse pass through it
(diffrax's checkpointed adjoint around the film's implicit gradients). Standard errors from the
reverse-mode Jacobian of the residuals at the optimum (delta method from the log-parameters).
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..._validation import check_positive
from .measures import clearance_height, protrusion_height
from .transient import solve_wear

__all__ = ["WearFit", "fit_wear_law"]


class WearFit(eqx.Module):
    """Result of :func:`fit_wear_law`: `params`, `stderr` (SI, dicts by name), `model` (the
    fitted PWR and CWR, m/m), `residual` (dimensionless, in sigmas), `law` (the fitted law),
    `steps` (L-BFGS steps), `converged` (gradient norm below `gtol`)."""

    params: dict
    stderr: dict
    model: dict
    residual: np.ndarray
    law: object
    steps: int
    converged: bool


def _model(problem, law, names, theta, t_m, distance):
    law = eqx.tree_at(lambda m: [getattr(m, n) for n in names], law,
                      [jnp.exp(theta[i]) for i in range(len(names))])
    sol = solve_wear(problem, law, t_m, save_times=[0.0, t_m])
    hp = protrusion_height(problem.grid, problem.gap, sol.worn, problem.u1, problem.u2)
    hc = clearance_height(problem.grid, problem.gap, sol.worn, problem.u1, problem.u2, distance)
    s = jnp.abs(problem.u2 - problem.u1) * t_m
    return jnp.stack([(hp[1] - hp[0]) / s, (hc[1] - hc[0]) / s])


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
    gtol: float = 1e-6,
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
    - `max_steps`: L-BFGS steps (default 30); `gtol`: tolerance on the gradient of
      ``0.5 |r|^2`` in log-parameters.

    **Returns:** :class:`WearFit`.
    """
    for n, v in (("pwr", pwr), ("cwr", cwr), ("sigma_pwr", sigma_pwr), ("sigma_cwr", sigma_cwr),
                 ("t_m", t_m)):
        check_positive(n, v, "m/m" if n != "t_m" else "s")
    names = tuple(names)
    for n in names:
        if not hasattr(law, n):
            raise ValueError(f"names contains {n!r}, which is not a field of {type(law).__name__}")
    target = jnp.asarray([pwr, cwr], jnp.float64)
    sigma = jnp.asarray([sigma_pwr, sigma_cwr], jnp.float64)

    def residual(theta):
        return (_model(problem, law, names, theta, t_m, clearance_distance) - target) / sigma

    def loss(theta):
        r = residual(theta)
        return 0.5 * jnp.sum(r * r)

    opt = optax.lbfgs()
    value_and_grad = optax.value_and_grad_from_state(loss)

    @jax.jit
    def step(theta, state):
        value, grad = value_and_grad(theta, state=state)
        updates, state = opt.update(grad, state, theta, value=value, grad=grad, value_fn=loss)
        return optax.apply_updates(theta, updates), state, jnp.linalg.norm(grad)

    theta = jnp.log(jnp.asarray([getattr(law, n) for n in names], jnp.float64))
    state = opt.init(theta)
    steps, gnorm = 0, np.inf
    for steps in range(1, int(max_steps) + 1):  # host loop over one compiled step
        theta, state, g = step(theta, state)
        gnorm = float(g)
        if gnorm <= gtol:
            break
    jac = np.asarray(jax.jacrev(residual)(theta))
    r = np.asarray(residual(theta))
    p = np.exp(np.asarray(theta))
    try:
        cov = np.linalg.inv(jac.T @ jac)
        se = p * np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        se = np.full_like(p, np.inf)  # not identifiable from these two rates
    model = np.asarray(target) + r * np.asarray(sigma)
    fitted = eqx.tree_at(lambda m: [getattr(m, n) for n in names], law,
                         [jnp.asarray(v) for v in p])
    return WearFit(dict(zip(names, p.tolist())), dict(zip(names, se.tolist())),
                   {"PWR": float(model[0]), "CWR": float(model[1])}, r, fitted, steps,
                   gnorm <= gtol)

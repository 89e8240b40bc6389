"""Inverse calibration through the wear transient: wear-law parameters from measured PWR, CWR.

The model values are the transient's PWR and CWR over ``[0, t_m]``: the protrusion read at the
crater's bottom (crater.py, the report's PWR), the clearance upstream (measures.py);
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

import dataclasses
from collections.abc import Sequence

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..._numerics.results import RESULTS
from ..._progress import progress_bar
from ..._validation import check_positive
from .crater import _field, crater_height
from .measures import clearance_height
from .transient import solve_wear

__all__ = ["WearFit", "WearFitError", "WearMisfitMap", "fit_wear_law", "misfit_map", "refine_fit"]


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
    return _stage_rates(problem, sol, t_m, distance), sol.result


def _stage_rates(problem, sol, t_m, distance):
    """(PWR, CWR) in m/m of a transient saved at ``[0, t_m]``: the protrusion read at the
    crater's bottom (``crater_height``, the report's PWR: the experiment reads the matrix next
    to the diamond, where the crater is), the clearance `distance` upstream of the tip."""
    hp = crater_height(problem.grid, problem.gap, _field(sol), problem.u1, problem.u2)
    hc = clearance_height(problem.grid, problem.gap, sol.worn, problem.u1, problem.u2, distance)
    s = jnp.abs(problem.u2 - problem.u1) * t_m
    return jnp.stack([(hp[1] - hp[0]) / s, (hc[1] - hc[0]) / s])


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


# ---------------------------------------------------------------------------------------------
# The misfit over (H*, r_d*) and a fit from it (forward transients only)
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class WearMisfitMap:
    """Measured PWR and CWR of the transient over a grid of (H*, r_d*) (see :func:`misfit_map`).

    - `H_star (nH,)`, Pa; `r_d (nr,)`, m: the grid's axes.
    - `pwr`, `cwr (nH, nr)`: the model's rates, m/m (NaN where the transient failed).
    - `ok (nH, nr)`: the transient succeeded. `target`, `sigma`: measured (PWR, CWR), m/m.
    - `steps (nH, nr)`: the transients' step counts.
    Properties: `residual (2, nH, nr)` (sigmas), `chi2 (nH, nr)` (sum of squared residuals).
    """

    H_star: np.ndarray
    r_d: np.ndarray
    pwr: np.ndarray
    cwr: np.ndarray
    ok: np.ndarray
    steps: np.ndarray
    target: tuple
    sigma: tuple

    @property
    def residual(self) -> np.ndarray:
        return np.stack([(self.pwr - self.target[0]) / self.sigma[0],
                         (self.cwr - self.target[1]) / self.sigma[1]])

    @property
    def chi2(self) -> np.ndarray:
        return np.sum(self.residual**2, axis=0)


def _rates_one(problem, law, t_m, distance, cavitation, quadrature, settings, controller,
               max_steps):
    sol = solve_wear(problem, law, t_m, save_times=[0.0, t_m], cavitation=cavitation,
                     quadrature=quadrature, settings=settings, stepsize_controller=controller,
                     max_steps=max_steps, throw=False)
    rates = _stage_rates(problem, sol, t_m, distance)
    return rates, sol.result == RESULTS.successful, sol.stats["num_steps"]


_rates = eqx.filter_jit(_rates_one)


@eqx.filter_jit
def _rates_batch(problem, law, H_star, r_d, t_m, distance, cavitation, quadrature, settings,
                 controller, max_steps):
    """`_rates_one` over a batch of (H*, r_d*) (1-D arrays of one length), under ``vmap``."""

    def one(h, r):
        lw = eqx.tree_at(lambda m: (m.H_star, m.r_d), law, (h, r))
        return _rates_one(problem, lw, t_m, distance, cavitation, quadrature, settings,
                          controller, max_steps)

    return jax.vmap(one)(H_star, r_d)


#: transients per call of the compiled program (static: one compilation for the map and the
#: fit). 1: one transient a call (no vmap). With 3 the map runs in chunks of three under
#: `vmap` and each Levenberg-Marquardt step evaluates its trial and the trial's two
#: forward-difference neighbours in one call; measured on the 24^2 slurry film (9 map points,
#: loaded machine) it lost: the batch runs in lockstep (its members' 3-14 steps, and the film
#: solves' Newton and Krylov loops, to the slowest member's), 172 s at load 34 against 48 s
#: serial at load 13, about 1.4x slower per point after scaling by the load, with the same
#: rates to 6e-9
BATCH = 1


class _RateModel:
    """(PWR, CWR) of the law with (H*, r_d*) replaced, through one compiled transient, one
    parameter set a call (``batch = 1``, the default) or `batch` under ``vmap`` (see
    ``BATCH``: measured slower on the calibration's film)."""

    def __init__(self, problem, law, t_m, distance, cavitation, quadrature, settings,
                 controller, max_steps, batch: int = BATCH):
        self.problem, self.law = problem, law
        self.rest = (float(t_m), distance, cavitation, quadrature, settings, controller,
                     int(max_steps))
        self.batch = int(batch)

    def many(self, H_star, r_d):
        """Rates `(n, 2)` (m/m), ok `(n,)`, steps `(n,)` at the points `(H_star[k], r_d[k])`
        (Pa, m), in calls of `batch` (the last padded by repeating its last point)."""
        H = np.atleast_1d(np.asarray(H_star, float))
        R = np.atleast_1d(np.asarray(r_d, float))
        if self.batch == 1:  # one transient a call, the unbatched program
            out = []
            for h, r in zip(H, R, strict=True):
                lw = eqx.tree_at(lambda m: (m.H_star, m.r_d), self.law,
                                 (jnp.asarray(float(h)), jnp.asarray(float(r))))
                out.append(_rates(self.problem, lw, *self.rest))
            return (np.stack([np.asarray(o[0]) for o in out]),
                    np.asarray([bool(o[1]) for o in out]), np.asarray([int(o[2]) for o in out]))
        n, b = H.size, self.batch
        pad = (-n) % b
        Hp, Rp = np.r_[H, np.repeat(H[-1:], pad)], np.r_[R, np.repeat(R[-1:], pad)]
        out = [[], [], []]
        for k in range(0, n + pad, b):
            res = _rates_batch(self.problem, self.law, jnp.asarray(Hp[k:k + b]),
                               jnp.asarray(Rp[k:k + b]), *self.rest)
            for o, v in zip(out, res, strict=True):
                o.append(np.asarray(v))
        rates, ok, steps = (np.concatenate(o)[:n] for o in out)
        return rates, ok.astype(bool), steps.astype(int)

    def chunks(self, n: int) -> int:
        """The number of batched calls for `n` points."""
        return -(-int(n) // self.batch)

    def __call__(self, H_star, r_d):
        rates, ok, steps = self.many([H_star], [r_d])
        return rates[0], bool(ok[0]), int(steps[0])


def _fast_controller():
    from .transient import _worn_rms

    return dfx.PIDController(rtol=1e-2, atol=1e-8, norm=_worn_rms)


def misfit_map(
    problem,
    law,
    pwr,
    cwr,
    *,
    sigma_pwr,
    sigma_cwr,
    H_star,
    r_d,
    t_m: float = 367.0,
    clearance_distance=None,
    cavitation=None,
    quadrature=None,
    settings=None,
    stepsize_controller=None,
    transient_steps: int = 64,
    desc: str = "misfit map",
) -> WearMisfitMap:
    """PWR and CWR of the wear transient over the grid `H_star` x `r_d` (Pa, m; 1-D, > 0).

    One compiled forward transient (the law's parameters are data), ``BATCH`` points a call
    (default one; see ``BATCH``), with a progress bar on a terminal. `law`: a
    :class:`~jaxwear._macro.wear.multiscale.MultiscaleWearLaw` (its reading and `R_d` kept).
    `pwr`, `cwr`, `sigma_*`: measured rates and standard deviations, m/m. The film and step
    strategies default to the fast transient settings of docs/wear.md (film rtol 1e-7, joint
    film coupling, 4 points per film part, step rtol 1e-2: rates within 0.5 % of the
    defaults, measured on the slurry); `cavitation` defaults to ``NoCavitation()``. A failed
    transient (e.g. the diamond exposed before `t_m`) is a NaN point, never a number.

    **Returns:** ``(WearMisfitMap, model)``; `model(H_star, r_d) -> (rates, ok, steps)` and
    `model.many(H_star, r_d)` (1-D arrays of points) run the same compiled transient (for
    :func:`refine_fit`; its `law` may be swapped for one of the other reading: the reading is
    data, no recompilation).
    """
    from ..cavitation import NoCavitation
    from ..film import FilmQuadrature
    from ..reynolds.generalised import NewtonSettings

    for n, v in (("pwr", pwr), ("cwr", cwr), ("sigma_pwr", sigma_pwr),
                 ("sigma_cwr", sigma_cwr)):
        check_positive(n, v, "m/m")
    check_positive("H_star", H_star, "Pa")
    check_positive("r_d", r_d, "m")
    check_positive("t_m", t_m, "s")
    model = _RateModel(
        problem, law, t_m, clearance_distance,
        NoCavitation() if cavitation is None else cavitation,
        FilmQuadrature(n_points=4) if quadrature is None else quadrature,
        NewtonSettings(rtol=1e-7, films="joint") if settings is None else settings,
        _fast_controller() if stepsize_controller is None else stepsize_controller,
        transient_steps)
    H = np.atleast_1d(np.asarray(H_star, float))
    R = np.atleast_1d(np.asarray(r_d, float))
    HH, RR = (a.ravel() for a in np.meshgrid(H, R, indexing="ij"))
    out = np.full((2, HH.size), np.nan)
    ok = np.zeros(HH.size, bool)
    steps = np.zeros(HH.size, int)
    b = model.batch
    with progress_bar(HH.size, desc, unit="transient") as bar:
        for k in range(0, HH.size, b):
            rates, ok[k:k + b], steps[k:k + b] = model.many(HH[k:k + b], RR[k:k + b])
            out[:, k:k + b] = np.where(ok[k:k + b], rates.T, np.nan)
            bar.update(min(b, HH.size - k))
    shape = (H.size, R.size)
    return WearMisfitMap(H, R, out[0].reshape(shape), out[1].reshape(shape),
                         ok.reshape(shape), steps.reshape(shape), (float(pwr), float(cwr)),
                         (float(sigma_pwr), float(sigma_cwr))), model


def refine_fit(model, start, target, sigma, *, max_steps: int = 12, rtol: float = 0.05,
               fd_step: float = 0.02, desc: str = "wear-law fit"):
    """Levenberg–Marquardt in log (H*, r_d*) from `start` with a forward-difference Jacobian
    (step `fd_step` in the logs: 2 % is far above the fast transient's noise, measured at
    ~1e-3 relative, and its truncation is second order in the logs' curvature). Each step
    evaluates its trial point and the trial's two neighbours together (one batched call of
    `model.many` when the model has it): the Jacobian is ready when the step is taken.

    Returns ``(params, stderr, residual, converged, steps)``; converged when every residual is
    within `rtol` sigma. Standard errors from ``(J^T J)^-1`` (delta method from the logs).
    """
    target = np.asarray(target, float)
    sigma = np.asarray(sigma, float)

    # with a batched model (`many`, batch >= 3) the trial and its two neighbours cost one
    # call: evaluate them together; otherwise the neighbours only once the trial is taken
    together = hasattr(model, "many") and getattr(model, "batch", 1) >= 3

    def evaluate(points):
        pts = np.exp(np.asarray(points))
        if hasattr(model, "many"):
            rates, ok, _ = model.many(pts[:, 0], pts[:, 1])
        else:
            evals = [model(*q) for q in pts]
            rates = np.stack([e[0] for e in evals])
            ok = np.asarray([e[1] for e in evals])
        return np.where(np.asarray(ok)[:, None], (rates - target) / sigma, np.nan)

    def neighbours(theta):
        return [theta + [fd_step, 0.0], theta + [0.0, fd_step]]

    def jacobian(r0, res):
        return np.stack([(res[0] - r0) / fd_step, (res[1] - r0) / fd_step], axis=1)

    def at_with_jacobian(theta):
        """Residual and forward-difference Jacobian at `theta`."""
        res = evaluate([theta, *neighbours(theta)])
        return res[0], jacobian(res[0], res[1:])

    def trial_point(theta):
        """The trial's residual, and its Jacobian when evaluated with it (else None)."""
        if together:
            return at_with_jacobian(theta)
        return evaluate([theta])[0], None

    theta = np.log(np.asarray(start, float))
    r, J = at_with_jacobian(theta)
    if not np.all(np.isfinite(r)):
        raise WearFitError(f"the wear transient failed at the start H* = {start[0]:.4g} Pa, "
                           f"r_d* = {start[1]:.4g} m")
    lam, converged, steps = 1e-3, False, 0
    with progress_bar(max_steps, desc, unit="step") as bar:
        for steps in range(1, int(max_steps) + 1):  # noqa: B007 (the count is returned)
            if np.max(np.abs(r)) <= rtol:
                converged = True
                break
            a = J.T @ J
            g = J.T @ r
            step = np.linalg.solve(a + lam * np.diag(np.diag(a) + 1e-12), -g)
            trial = theta + step
            # the trial's Jacobian is computed with it (it is needed when the step is taken)
            r_t, J_t = trial_point(trial)
            bar.update(1)
            bar.set_postfix_str(f"max |r| = {np.max(np.abs(r)):.3g} sigma")
            if np.all(np.isfinite(r_t)) and r_t @ r_t < r @ r:
                theta, r, lam = trial, r_t, max(lam / 10, 1e-9)
                if J_t is None:
                    J_t = jacobian(r, evaluate(neighbours(theta)))
                J = J_t if np.all(np.isfinite(J_t)) else J
            else:
                lam *= 10
                if lam > 1e8:
                    break
    converged = converged or bool(np.max(np.abs(r)) <= rtol)
    p = np.exp(theta)
    try:
        se = p * np.sqrt(np.clip(np.diag(np.linalg.inv(J.T @ J)), 0.0, None))
    except np.linalg.LinAlgError:
        se = np.full(2, np.inf)
    return p, se, r, converged, steps

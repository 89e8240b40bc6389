"""The cohesive law calibrated against the multi-pass scratch by gradient (thesis C.3.3).

The thesis calibrated ``(p_lim, p_res)`` with a grid of scratch runs and a multiple regression of
the wear depths on them (C.27, C.28, Tab. C-13). Here the same residual, the wear depths
``h_s - h_1`` of passes ``s = 2, 3, ...`` (C.25) against the experiment's ``h_r,s - h_r,1``
(C.26), and optionally the mean apparent friction of each pass, is minimised by gradient:

- the forward model is :func:`~.scratch.scratch_window_means` over the passes' windows of steps
  (pass 1 from ``skip_first`` of L, the others whole), the parameters set into the model as
  traced leaves (one compilation for the whole fit);
- the fit's coordinates keep the law a softening one: ``log p`` for each parameter, except that
  with both strengths ``p_res = p_lim sigmoid(z)`` (``p_res < p_lim``; a residual strength
  above the peak would make the damage harden the bond);
- ``solver="lm"`` (default): Levenberg-Marquardt in those coordinates, the Jacobian by
  forward-mode differentiation through the scratch (``jax.jacfwd``: one run carries one tangent
  per parameter; its memory does not grow with the steps);
- ``solver="lbfgs"``: optax L-BFGS with its zoom line search on half the sum of squares, the
  gradient by reverse mode through checkpointed blocks of steps (memory: one state a block plus
  one block's residuals);
- standard errors from the Jacobian at the optimum, ``cov = (J^T W J)^-1`` with the data's
  weights ``W = 1 / sigma^2``, times the reduced chi^2 where there are more data than
  parameters and it exceeds 1 (without sigmas: times the residual variance); the Jacobian of
  central differences where the pathwise one disagrees with them;
- at the optimum the Jacobian is checked against central differences of the same runs.

A pathwise derivative is the slope of the run's trend only where the run is smooth in the
parameters: build the model with a :class:`jaxwear.SmoothRelaxation` and without deactivation
(an ejected grain is a jump). ``gradient_check`` says how far that holds at the optimum.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from typing import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..._validation import check_positive, check_range
from .scratch import scratch_window_means

__all__ = ["SCRATCH_FIT_PARAMETERS", "ScratchObjective", "ScratchCalibration",
           "scratch_objective", "fit_scratch_czm", "smooth_deactivation",
           "with_scratch_parameters"]

# the parameters a scratch fit may move, Pa: the bonds' peak and residual strengths, the
# indenter contact's cohesion Gamma
SCRATCH_FIT_PARAMETERS = ("p_lim", "p_res", "cohesion")


def _get(model, name):
    if name == "p_lim":
        return model.laws.bond.p_lim
    if name == "p_res":
        return model.laws.bond.p_res
    return model.indenter_law.gamma


def with_scratch_parameters(model, **values):
    """`model` with the scratch fit's parameters set (Pa): any of ``p_lim``, ``p_res`` (the
    bonds' CZM strengths, and a base law's of its own) and ``cohesion`` (the indenter contact's
    Gamma), e.g. ``with_scratch_parameters(model, p_lim=9e9, p_res=3.3e9)`` to run a scratch at a
    calibration. Raises ``ValueError`` on another name or a value that is not > 0."""
    bad = [k for k in values if k not in SCRATCH_FIT_PARAMETERS]
    if bad:
        raise ValueError(f"{', '.join(bad)}: the scratch's parameters are "
                         f"{', '.join(SCRATCH_FIT_PARAMETERS)}")
    for k, v in values.items():
        check_positive(k, v, "Pa")
    return _set(model, tuple(values), tuple(jnp.asarray(v, float) for v in values.values()))


def _set(model, names, values):
    """`model` with the named parameters (Pa) replaced by `values` (traced scalars); a base law
    of its own (``has_base_law``) takes the same strengths (it differs in fatigue only)."""
    for name, v in zip(names, values, strict=True):
        if name == "cohesion":
            model = eqx.tree_at(lambda m: m.indenter_law.gamma, model, v)
            continue
        field = name
        model = eqx.tree_at(lambda m, f=field: getattr(m.laws.bond, f), model, v)
        if model.has_base_law:
            model = eqx.tree_at(lambda m, f=field: getattr(m.laws.base_bond, f), model, v)
    return model


def smooth_deactivation(model, width: float):
    """`model` with its deactivation made smooth, for gradients: a matrix grain is no longer
    removed at the vertical displacement l_de (``model.ejection_length``, m; a jump in every
    output) but every force on it (bonds, base, indenter) is weighted by
    ``sigmoid((l_de - |dy|) / width)``, ``width`` in m (> 0); a pair by both its grains'
    weights. As ``width -> 0`` it is the removal at l_de, less the grains' inertia after it.
    """
    check_positive("width", width, "m")
    if not math.isfinite(float(model.ejection_length)):
        raise ValueError("smooth_deactivation needs a finite deactivation length "
                         "(model.ejection_length = inf: [scratch] deactivation = 0)")
    return dataclasses.replace(model, smooth_ejection=True,
                               ejection_width=jnp.asarray(float(width)))


class ScratchObjective(eqx.Module):
    """The scratch as a function of the log-parameters: ``q -> (wear, friction)`` with
    ``p = x0 exp(q)``, ``wear`` (n_passes - 1,) the depths ``h_s - h_1`` (m, s = 2..n) and
    ``friction`` (n_passes,) the passes' mean ``-F_x / F_s``. Built by
    :func:`scratch_objective`."""

    model: eqx.Module
    state: eqx.Module
    x0: jax.Array
    names: tuple = eqx.field(static=True)
    windows: tuple = eqx.field(static=True)
    n_blocks: int = eqx.field(static=True)
    block: int = eqx.field(static=True)

    def __call__(self, q):
        m = _set(self.model, self.names, tuple(self.x0 * jnp.exp(q)))
        h, mu = scratch_window_means(m, self.state, self.windows, self.n_blocks, self.block)
        return h[1:] - h[0], mu

    @property
    def n_passes(self) -> int:
        return len(self.windows)

    @property
    def steps(self) -> int:
        return self.n_blocks * self.block


def scratch_objective(model, state, n_passes: int, names=("p_lim", "p_res"), *,
                      skip_first: float = 0.3, block: int = 200) -> ScratchObjective:
    """The differentiable scratch of `n_passes` passes from `state` (the indenter touching),
    its parameters `names` (a subset of :data:`SCRATCH_FIT_PARAMETERS`) at the model's values.

    **Arguments:**

    - `n_passes`: whole number >= 2 (a wear depth needs a second pass).
    - `names`: the parameters, e.g. ``("p_lim", "p_res")`` or ``("p_lim", "p_res",
      "cohesion")``.
    - `skip_first`: the fraction of pass 1 left out of its mean, in [0, 1) (as
      :func:`~.scratch.scratch_run`).
    - `block`: steps per checkpointed block (>= 1).
    """
    if not model.has_indenter:
        raise ValueError("scratch_objective needs a model built with indenter=Indenter(...)")
    check_range("n_passes", n_passes, 2, 1e4, unit="passes")
    if int(n_passes) != n_passes:
        raise ValueError(f"n_passes = {n_passes!r} must be a whole number of passes")
    names = tuple(names)
    bad = [n for n in names if n not in SCRATCH_FIT_PARAMETERS]
    if bad or not names or len(set(names)) != len(names):
        raise ValueError(
            f"names = {names!r}: each must be one of {SCRATCH_FIT_PARAMETERS}, once")
    check_range("skip_first", skip_first, 0.0, 1.0, unit="(fraction of a pass)", hi_open=True)
    check_range("block", block, 1, 1e7, unit="steps")
    n_pass = float(model.length) / (float(model.velocity) * float(model.dt))
    edges = [int(round(k * n_pass)) for k in range(int(n_passes) + 1)]
    windows = tuple([(int(round(skip_first * n_pass)), edges[1])]
                    + [(edges[k], edges[k + 1]) for k in range(1, int(n_passes))])
    n_blocks = math.ceil(edges[-1] / int(block))
    x0 = jnp.asarray([float(_get(model, n)) for n in names])
    return ScratchObjective(model=model, state=state, x0=x0, names=names, windows=windows,
                            n_blocks=n_blocks, block=int(block))


@dataclasses.dataclass(frozen=True)
class ScratchCalibration:
    """The result of :func:`fit_scratch_czm`.

    - `params`, `stderr`: {name: Pa}; `stderr` values are None where they cannot be estimated
      (as many data as parameters and no sigmas).
    - `correlation`: (p, p) correlation of the estimates (or None).
    - `wear`, `friction`: the model's at the optimum (m; -); `target_wear`, `target_friction`.
    - `residual`: the weighted residuals at the optimum; `cost` = half their sum of squares.
    - `jacobian`: d(data)/d(log p) at the optimum (wear rows in m, then friction rows).
    - `gradient_check`: {"step": the step in the fit's coordinates, "ad", "fd": the pathwise and
      the central-difference Jacobians in log p, "max_rel_error": max |J - J_fd| / max |J_fd|
      per column, "agrees": all <= 0.2, "stderr_from": which Jacobian the standard errors use:
      central differences where the pathwise one disagrees} (None if not asked).
    - `history`: one dict per accepted iterate: params, cost.
    - `n_forward`, `n_tangent`, `n_reverse`: scratch runs by kind (a forward run; a run carrying
      the p tangents, forward mode; a forward-and-reverse run) and their CPU seconds in
      `seconds` ({"compile", "forward", "tangent", "reverse", "check"}).
    - `converged`, `message`, `solver`.
    """

    params: dict
    stderr: dict
    correlation: np.ndarray | None
    wear: np.ndarray
    friction: np.ndarray
    target_wear: np.ndarray
    target_friction: np.ndarray | None
    residual: np.ndarray
    cost: float
    jacobian: np.ndarray
    gradient_check: dict | None
    history: list
    n_forward: int
    n_tangent: int
    n_reverse: int
    seconds: dict
    converged: bool
    message: str
    solver: str


def _cpu():
    return _time.process_time()


def _coordinates(names, x0):
    """The fit's coordinates ``z`` (0 at the start) -> the log-parameters ``q = log(p / x0)``:
    ``p = x0 exp(z)``, except ``p_res = p_lim sigmoid(z_res + logit(p_res0 / p_lim0))`` when both
    strengths are fitted (so that ``p_res < p_lim``)."""
    x0 = np.asarray(x0, float)
    if "p_lim" in names and "p_res" in names:
        i, j = names.index("p_lim"), names.index("p_res")
        r0 = x0[j] / x0[i]
        if not 0 < r0 < 1:
            raise ValueError(
                f"p_res = {x0[j]:.6g} Pa must be below p_lim = {x0[i]:.6g} Pa at the start "
                "(a softening law)")
        logit0 = math.log(r0 / (1.0 - r0))

        def to_q(z):
            ln_res = z[i] + jax.nn.log_sigmoid(z[j] + logit0) + math.log(x0[i] / x0[j])
            return z.at[j].set(ln_res)

        return to_q
    return lambda z: z


def fit_scratch_czm(
    objective: ScratchObjective,
    wear_depth,
    *,
    sigma=None,
    friction=None,
    friction_sigma=None,
    solver: str = "lm",
    jacobian: str = "forward",
    max_steps: int = 12,
    xtol: float = 1e-3,
    bounds: tuple = (0.05, 20.0),
    max_step: float = 0.5,
    check_gradient: bool = True,
    fd_step: float = 1e-2,
    progress: Callable | None = None,
) -> ScratchCalibration:
    """Fit the parameters of `objective` to the wear depths of passes 2, 3, ... (and optionally
    the passes' mean friction).

    **Arguments:**

    - `objective`: :func:`scratch_objective` (its model's values are the start).
    - `wear_depth`: (n_passes - 1,) the target ``h_s - h_1`` of passes 2..n, m (e.g.
      :func:`~.scratch.experimental_wear_depths` ``[1:]``).
    - `sigma`: their standard deviations, m (scalar or (n_passes - 1,)); None: unweighted
      (scale 0.1 um), standard errors from the residuals where there are more data than
      parameters.
    - `friction`, `friction_sigma`: optional (n_passes,) mean apparent friction per pass and
      its standard deviation (default 0.01).
    - `solver`: ``"lm"`` (Levenberg-Marquardt) or ``"lbfgs"`` (optax L-BFGS, reverse-mode
      gradient).
    - `jacobian`: LM's Jacobian, ``"forward"`` (forward-mode differentiation through the
      scratch: the pathwise derivative) or ``"central"`` (central differences of step
      `fd_step` in the fit's coordinates: the slope of the runs over that step, for an
      objective rougher than the step).
    - `max_steps`: iterations (>= 1); `xtol`: convergence on the step in log-parameters.
    - `bounds`: the factors (lo, hi) of the start the parameters may reach; a fit that ends on a
      bound is not converged.
    - `max_step`: the largest step in the fit's (logarithmic) coordinates an iteration may take
      (a trust radius: 0.5 is a factor 1.65); a longer Levenberg-Marquardt step is shortened.
    - `check_gradient`: check the Jacobian at the optimum against central differences of
      relative step `fd_step`.
    - `progress`: optional callable ``progress(iteration, params, cost)``.

    **Returns:** :class:`ScratchCalibration`. Raises ``RuntimeError`` when a run gives a
    non-finite depth.
    """
    n_w = objective.n_passes - 1
    t = np.atleast_1d(np.asarray(wear_depth, float))
    if t.shape != (n_w,):
        raise ValueError(
            f"wear_depth has shape {t.shape}; the objective's {objective.n_passes} passes give "
            f"{n_w} wear depths (passes 2..{objective.n_passes})")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"wear_depth = {t.tolist()} must be finite (m)")
    if sigma is None:
        sw, weighted = np.full(n_w, 1e-7), False
    else:
        sw = np.broadcast_to(np.asarray(sigma, float), (n_w,)).copy()
        for v in sw:
            check_positive("sigma", v, "m")
        weighted = True
    tf = sf = None
    if friction is not None:
        tf = np.atleast_1d(np.asarray(friction, float))
        if tf.shape != (objective.n_passes,) or not np.all(np.isfinite(tf)):
            raise ValueError(f"friction has shape {tf.shape}; give one finite value per pass "
                             f"({objective.n_passes})")
        sf = np.broadcast_to(np.asarray(0.01 if friction_sigma is None else friction_sigma,
                                        float), tf.shape).copy()
        for v in sf:
            check_positive("friction_sigma", v, "-")
    if solver not in ("lm", "lbfgs"):
        raise ValueError(f"solver = {solver!r} must be 'lm' or 'lbfgs'")
    if jacobian not in ("forward", "central"):
        raise ValueError(f"jacobian = {jacobian!r} must be 'forward' or 'central'")
    check_range("max_steps", max_steps, 1, 1e4, unit="iterations")
    check_positive("xtol", xtol, "(log-parameter)")
    check_range("fd_step", fd_step, 1e-6, 0.5, unit="(relative)")
    check_positive("max_step", max_step, "(log-parameter)")
    lo, hi = (float(b) for b in bounds)
    if not 0 < lo < 1 < hi:
        raise ValueError(f"bounds = {bounds!r} must satisfy 0 < lo < 1 < hi (factors of the start)")
    qlo, qhi = math.log(lo), math.log(hi)
    n_p = len(objective.names)
    target = np.concatenate([t / sw] + ([tf / sf] if tf is not None else []))
    scale = np.concatenate([sw] + ([sf] if tf is not None else []))

    to_q = _coordinates(objective.names, objective.x0)
    free = [n != "p_res" or "p_lim" not in objective.names for n in objective.names]
    zlo = np.where(free, qlo, -30.0)
    zhi = np.where(free, qhi, 30.0)

    def data(z):
        w, mu = objective(to_q(z))
        parts = [w / sw] + ([mu / sf] if tf is not None else [])
        return jnp.concatenate(parts), (w, mu)

    fwd = eqx.filter_jit(data)
    counts = {"forward": 0, "tangent": 0, "reverse": 0}
    secs = {"compile": 0.0, "forward": 0.0, "tangent": 0.0, "reverse": 0.0, "check": 0.0}

    def timed(kind, fn, *a):
        t0 = _cpu()
        out = jax.block_until_ready(fn(*a))
        secs[kind] += _cpu() - t0
        counts[kind] += 1
        return out

    def _params(z):
        q = np.asarray(to_q(jnp.asarray(z)))
        return (np.asarray(objective.x0) * np.exp(q)).tolist()

    def residual(z):
        y, aux = timed("forward", fwd, jnp.asarray(z))
        r = np.asarray(y) - target
        if not np.all(np.isfinite(r)):
            raise RuntimeError(
                "the scratch gave a non-finite wear depth at "
                f"{dict(zip(objective.names, _params(z), strict=True))} Pa")
        return r, aux

    def report(it, z, cost):
        history.append({"params": _params(z), "cost": cost})
        if progress is not None and it > 0:
            progress(it, dict(zip(objective.names, _params(z), strict=True)), cost)

    history = []
    z = np.zeros(n_p)
    converged, message = False, f"not converged within max_steps = {max_steps} iterations"
    ad_jac = eqx.filter_jit(jax.jacfwd(lambda z: data(z)[0]))

    def central(z):
        cols = []
        for i in range(n_p):
            e = np.zeros(n_p)
            e[i] = fd_step
            yp = np.asarray(fwd(jnp.asarray(z + e))[0])
            ym = np.asarray(fwd(jnp.asarray(z - e))[0])
            cols.append((yp - ym) / (2 * fd_step))
        return np.stack(cols, 1)

    if solver == "lm" and jacobian == "central":
        def jac(z):
            counts["forward"] += 2 * n_p - 1  # timed() counts one
            return central(np.asarray(z))
        tangent = "forward"
    else:
        jac, tangent = ad_jac, "tangent"
    if solver == "lm":
        t0 = _cpu()
        jax.block_until_ready(fwd(jnp.asarray(z)))  # compile (and one run)
        if jacobian == "forward":
            ad_jac(jnp.asarray(z)).block_until_ready()
            counts["tangent"] += 1
        secs["compile"] += _cpu() - t0
        counts["forward"] += 1
        r, aux = residual(z)
        cost = 0.5 * float(r @ r)
        report(0, z, cost)
        J, J_at = np.asarray(timed(tangent, jac, jnp.asarray(z))), z.copy()
        lam, it = 1e-3, 0
        while it < int(max_steps):
            g = J.T @ r
            A = J.T @ J
            D = np.diag(np.maximum(np.diag(A), 1e-12 * max(1.0, np.max(np.diag(A)))))
            dz = -np.linalg.solve(A + lam * D, g)
            dz = dz * min(1.0, max_step / max(float(np.max(np.abs(dz))), 1e-300))
            zn = np.clip(z + dz, zlo, zhi)
            rn, auxn = residual(zn)
            cn = 0.5 * float(rn @ rn)
            if cn < cost:
                it += 1
                step, drop = float(np.max(np.abs(zn - z))), (cost - cn) / cost
                z, r, aux, cost = zn, rn, auxn, cn
                report(it, z, cost)
                lam = max(lam / 3.0, 1e-7)
                if cost <= 1e-10 * r.size:
                    converged, message = True, "the data are matched (cost <= 1e-10 n)"
                    break
                if step < xtol or drop < 1e-4:
                    converged, message = True, (
                        f"step {step:.2g} below xtol = {xtol:g}" if step < xtol else
                        f"cost decrease {drop:.2g} below 1e-4 of the cost")
                    break
                J, J_at = np.asarray(timed(tangent, jac, jnp.asarray(z))), z.copy()
            else:
                lam *= 4.0
                if lam > 1e6:
                    converged, message = True, (
                        "no decrease along any damped step (a minimum at the resolution of "
                        "the runs)")
                    break
        if not np.array_equal(J_at, z):  # the Jacobian at the result (stderr, check)
            J = np.asarray(timed(tangent, jac, jnp.asarray(z)))
    else:
        import optax

        def loss(z):
            y, _ = data(z)
            return 0.5 * jnp.sum((y - jnp.asarray(target)) ** 2)

        opt = optax.lbfgs()
        vg = optax.value_and_grad_from_state(loss)

        @eqx.filter_jit
        def update(z, st):
            value, grad = vg(z, state=st)
            upd, st = opt.update(grad, st, z, value=value, grad=grad, value_fn=loss)
            return optax.apply_updates(z, upd), st, value

        zj = jnp.asarray(z)
        st = opt.init(zj)
        t0 = _cpu()
        jax.block_until_ready(update(zj, st))
        secs["compile"] += _cpu() - t0
        for it in range(int(max_steps)):
            zn, st, value = timed("reverse", update, zj, st)
            zn = jnp.clip(zn, zlo, zhi)
            step = float(jnp.max(jnp.abs(zn - zj)))
            zj = zn
            report(it + 1, np.asarray(zj), float(value))
            if step < xtol:
                converged, message = True, f"step {step:.2g} below xtol = {xtol:g}"
                break
        z = np.asarray(zj)
        r, aux = residual(z)
        cost = 0.5 * float(r @ r)
        report(0, z, cost)
        J = np.asarray(timed("tangent", ad_jac, jnp.asarray(z)))
    on_bound = bool(np.any(np.isclose(z, zlo) | np.isclose(z, zhi)))
    if on_bound:
        converged = False
        message = (f"a parameter reached its bound (factors {bounds} of the start): "
                   f"{dict(zip(objective.names, _params(z), strict=True))} Pa")
    p = np.asarray(_params(z))
    G = np.asarray(jax.jacfwd(to_q)(jnp.asarray(z)))  # d log p / d z
    G_inv = np.linalg.inv(G)
    check = None
    J_stats, stats_from = J, "the solver's Jacobian"
    if check_gradient:
        t0 = _cpu()
        J_solver = J
        J_ad = np.asarray(ad_jac(jnp.asarray(z))) if jacobian == "central" else J
        if jacobian == "central":
            counts["tangent"] += 1
        Jfd = central(z)
        secs["check"] += _cpu() - t0
        counts["forward"] += 2 * n_p
        err = np.max(np.abs(J_ad - Jfd), 0) / np.maximum(np.max(np.abs(Jfd), 0), 1e-300)
        agrees = bool(np.all(err <= 0.2))
        if jacobian == "forward" and not agrees:  # the runs' slope, not the path's
            J_stats, stats_from = Jfd, "central differences (the pathwise Jacobian disagrees)"
        else:
            J_stats = J_solver
        check = {"step": fd_step, "coordinates": "z (the fit's)",
                 "ad": (J_ad @ G_inv * scale[:, None]).tolist(),
                 "fd": (Jfd @ G_inv * scale[:, None]).tolist(),
                 "max_rel_error": dict(zip(objective.names, err.tolist(), strict=True)),
                 "agrees": agrees, "stderr_from": stats_from}
    J_q = J_stats @ G_inv  # d(data)/d(log p), weighted units
    Jd = J_q * scale[:, None]  # data units
    stderr = {n: None for n in objective.names}
    corr = None
    dof = r.size - n_p
    JtJ = J_q.T @ J_q
    if np.linalg.matrix_rank(JtJ) == n_p and (weighted or dof > 0):
        # with sigmas, inflated by the reduced chi^2 where it exceeds 1 (a model that cannot
        # match the data to their noise: its misfit, not the noise, bounds the estimates)
        chi2 = float(r @ r) / dof if dof > 0 else 1.0
        cov = np.linalg.inv(JtJ) * (max(1.0, chi2) if weighted else chi2)
        d = np.sqrt(np.diag(cov))
        stderr = dict(zip(objective.names, (p * d).tolist(), strict=True))
        corr = cov / np.outer(d, d)
    w, mu = (np.asarray(a) for a in aux)
    return ScratchCalibration(
        params=dict(zip(objective.names, p.tolist(), strict=True)), stderr=stderr, correlation=corr,
        wear=w, friction=mu, target_wear=t, target_friction=tf, residual=r, cost=cost,
        jacobian=Jd, gradient_check=check, history=history, n_forward=counts["forward"],
        n_tangent=counts["tangent"], n_reverse=counts["reverse"], seconds=secs,
        converged=bool(converged), message=message, solver=solver,
    )

"""What a wear run reports (thesis C.2, Fig. C-14): wear and damage levels, counts, roughness, maps.

From the saved frames (host numpy):

- grain damage: tributary-weighted mean damage of a grain's bond nodes; a grain is *damaged*
  (the thesis's D = 1) when every one of its bonds is broken (it is detached);
- surface profiles ``h(x)``: the highest point of the grains above each x. Two of them:
  *material* profiles, of the grains at their reference (t = 0) poses, ``H_all`` over the grains
  still in the system (ejected ones removed) and ``H_intact`` over those not damaged either; and
  the *current* profile ``h_all`` of the grains present at their current (moved, rotated) poses;
- wear level ``z_w(t) = mean H_all(0) - mean H_all(t)``: the mean depth of the matrix removed
  (ejected grains), from the initial surface, as in Fig. C-14. Removing a grain from the upper
  envelope of the others cannot raise it, so ``z_w >= 0`` and it never decreases; the elastic
  settlement of the matrix under p_n (0.013 um in the reduced RVE) and grains pried up or lifted
  while still bonded move the current surface, not the matter removed, and leave it unchanged;
- damage level ``z_d(t) = mean H_all(0) - mean H_intact(t)`` (the damage front: detached grains
  count as gone), ``z_d >= z_w >= 0``;
- surface level ``z_s(t) = mean h_all(0) - mean h_all(t)``: where the current surface stands,
  from the initial one (the former definition of z_w). It goes negative only when the surface
  really rises: grains pried up by a debris grain (or a tooth) while still bonded, the dilation
  of a damaged layer whose broken bonds let grains separate, detached (not yet ejected) grains
  lifted into the debris layer; it moves by the elastic settlement too. In the wear-stage runs
  (``docs/mesoscale_engine.md`` section 7) it reached -5.4 um where a tooth pried grains up;
- ``Q_d``, ``Q_w``: fractions of the matrix grains damaged (ejected ones included) and ejected
  (Fig. C-31); roughness Ra, Rq, Rsk, Rku of the current profile ``h_all`` (C.1-C.4);
- :meth:`WearHistory.steady_rate`: the steady wear rate, a least-squares slope with its
  confidence interval corrected for correlated samples, refused when the window is noise.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = [
    "SteadyRate",
    "WearHistory",
    "wear_history",
    "grain_damage",
    "grain_polygons",
    "DamageProfile",
    "damage_depth_profile",
    "plot_damage_depth",
    "plot_wear",
    "plot_frames",
]


def grain_damage(model, damage):
    """Per matrix grain: (mean damage (n_matrix,), all-bonds-broken flag (n_matrix,))."""
    nm = model.n_matrix
    a, b = np.asarray(model.bond_a), np.asarray(model.bond_b)
    tr = np.asarray(model.bond_trib)
    D = np.asarray(damage)
    s = np.zeros(nm)
    w = np.zeros(nm)
    low = np.ones(nm)
    np.add.at(s, a, tr * D)
    np.add.at(w, a, tr)
    np.minimum.at(low, a, D)
    inner = b >= 0
    np.add.at(s, b[inner], tr[inner] * D[inner])
    np.add.at(w, b[inner], tr[inner])
    np.minimum.at(low, b[inner], D[inner])
    return s / np.maximum(w, 1e-300), low >= 1.0


@dataclasses.dataclass(frozen=True)
class DamageProfile:
    """Bond damage against depth below the initial free surface (:func:`damage_depth_profile`).

    Per depth bin (``n_bins``; the depth of a bond node pair is that of its node at t = 0,
    ``thickness - y0``, so the bins follow the material, not the worn surface); a pair is
    *removed* when one of its grains was ejected, *broken* when D >= 1 or removed, *holding*
    otherwise:

    - `depth_edges` (n_bins + 1,) m, from 0 (the initial surface) to h_m (the base);
    - `mean_damage`: tributary-weighted mean damage of its pairs, a removed pair counting 1;
    - `mean_intact_damage`: the same over the pairs that hold: the fatigue of the matter that
      still carries load; NaN where none is left;
    - `broken_fraction`, `removed_fraction`: tributary-weighted fractions of broken and of
      removed pairs (``broken >= removed``);
    - `n_pairs`, `n_intact`: pairs in the bin, and those that hold.
    """

    depth_edges: np.ndarray
    mean_damage: np.ndarray
    mean_intact_damage: np.ndarray
    broken_fraction: np.ndarray
    removed_fraction: np.ndarray
    n_pairs: np.ndarray
    n_intact: np.ndarray

    @property
    def depth(self) -> np.ndarray:
        """Bin centres (m)."""
        return 0.5 * (self.depth_edges[1:] + self.depth_edges[:-1])

    def as_dict(self) -> dict:
        """JSON-ready lists (NaN as None)."""
        return {k: [None if isinstance(v, float) and not math.isfinite(v) else v
                    for v in np.asarray(getattr(self, k)).tolist()]
                for k in (f.name for f in dataclasses.fields(self))}


def damage_depth_profile(micro, model, damage, active=None, *, n_bins: int = 10) -> DamageProfile:
    """Bond damage of a state (`damage`, (n_bond_nodes,); `active`, (n_bodies,) or
    (n_matrix,) bool: the grains not ejected, default all) binned by the depth of each bond
    node pair below the initial free surface ``y = micro.thickness`` (:class:`DamageProfile`):
    where the fatigue is, a surface layer or the whole matrix. The pairs bonded to the base sit
    at depth h_m, in the last bin."""
    if isinstance(n_bins, bool) or not (isinstance(n_bins, (int, np.integer)) and n_bins >= 1):
        raise ValueError(f"n_bins must be an integer >= 1, got {n_bins!r}")
    D = np.asarray(damage, dtype=float)
    y0 = np.asarray(micro.node_position)[:, 1]
    if D.shape != y0.shape:
        raise ValueError(f"damage has shape {D.shape}; the microstructure has {y0.shape[0]} "
                         "bond node pairs")
    nm = int(model.n_matrix)
    act = np.ones(nm, bool) if active is None else np.asarray(active, bool)
    if act.ndim != 1 or act.shape[0] < nm:
        raise ValueError(f"active has shape {act.shape}; it needs at least the {nm} matrix "
                         "grains")
    a, b = np.asarray(model.bond_a), np.asarray(model.bond_b)
    removed = ~act[a] | ((b >= 0) & ~act[np.maximum(b, 0)])
    h = float(micro.thickness)
    tr = np.asarray(model.bond_trib, dtype=float)
    n_bins = int(n_bins)
    edges = np.linspace(0.0, h, n_bins + 1)
    k = np.clip(((h - y0) / h * n_bins).astype(int), 0, n_bins - 1)
    broken = (D >= 1.0) | removed

    def wsum(v, mask=None):
        w = tr if mask is None else tr * mask
        return np.bincount(k, weights=w * v, minlength=n_bins)

    w_all, w_int = wsum(1.0), wsum(1.0, ~broken)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = wsum(np.where(removed, 1.0, np.minimum(D, 1.0))) / w_all
        mean_int = np.where(w_int > 0, wsum(D, ~broken) / w_int, np.nan)
        frac = wsum(1.0, broken) / w_all
        frac_removed = wsum(1.0, removed) / w_all
    return DamageProfile(
        depth_edges=edges, mean_damage=mean, mean_intact_damage=mean_int, broken_fraction=frac,
        removed_fraction=frac_removed, n_pairs=np.bincount(k, minlength=n_bins),
        n_intact=np.bincount(k[~broken], minlength=n_bins),
    )


def grain_polygons(micro, frame):
    """(n_matrix, V, 2) current polygons of the matrix grains at a frame (m)."""
    v = np.asarray(micro.vertices)
    c0 = np.asarray(micro.centroid)
    nm = v.shape[0]
    th = frame.angle[:nm]
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    r = v - c0[:, None, :]
    out = np.stack([c * r[..., 0] - s * r[..., 1], s * r[..., 0] + c * r[..., 1]], -1)
    return out + frame.position[:nm, None, :]


def _profile(polys, nverts, keep, x, length):
    h = np.zeros_like(x)
    for i in np.nonzero(keep)[0]:
        p = polys[i, : nverts[i]]
        q = np.roll(p, -1, axis=0)
        for shift in (-length, 0.0, length):
            xa, xb = p[:, 0] + shift, q[:, 0] + shift
            lo, hi = np.minimum(xa, xb), np.maximum(xa, xb)
            inside = (x[None, :] >= lo[:, None]) & (x[None, :] <= hi[:, None]) & (hi > lo)[:, None]
            t = (x[None, :] - xa[:, None]) / np.where(hi > lo, xb - xa, 1.0)[:, None]
            y = p[:, 1][:, None] + t * (q[:, 1] - p[:, 1])[:, None]
            h = np.maximum(h, np.max(np.where(inside, y, -np.inf), axis=0))
    return h


@dataclasses.dataclass(frozen=True)
class SteadyRate:
    """A steady rate fitted by :meth:`WearHistory.steady_rate` (SI: m/s for the wear level).

    - `rate`: least-squares slope over the window; `stderr`: its standard error, inflated for
      the residuals' lag-1 autocorrelation `autocorrelation` (an AR(1) model:
      ``stderr = stderr_OLS sqrt((1 + rho) / (1 - rho))``, rho >= 0);
    - `n_points`, `n_effective` ``= n (1 - rho) / (1 + rho)``: frames in the window and the
      number of independent ones they are worth;
    - `ci_low`, `ci_high`: the `confidence` interval ``rate -+ t_q stderr`` (Student's t with
      ``n_effective - 2`` degrees of freedom);
    - `t_start`, `t_end`: the window (s); `ok`: False when the window is noise (the slope is
      not significantly different from zero at `confidence`, the level does not change, or
      fewer than `min_independent` independent points), with `reason` saying which.
    """

    rate: float
    stderr: float
    ci_low: float
    ci_high: float
    confidence: float
    n_points: int
    n_effective: float
    autocorrelation: float
    t_start: float
    t_end: float
    ok: bool
    reason: str

    def as_dict(self) -> dict:
        """The fields, JSON-ready (non-finite numbers as None)."""
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in dataclasses.asdict(self).items()
        }


def fit_steady_rate(t, z, *, confidence: float = 0.95, min_independent: float = 5.0) -> SteadyRate:
    """Fit ``z = a + rate t`` to samples `t` (s), `z` (any unit) and judge the slope
    (:class:`SteadyRate`). The samples of a wear run are correlated (a level that moves in the
    steps of single ejections, a surface that rattles): the residuals' lag-1 autocorrelation
    rho (clipped at 0) inflates the standard error by ``sqrt((1 + rho) / (1 - rho))`` and the
    degrees of freedom shrink to ``n_eff - 2``, ``n_eff = n (1 - rho) / (1 + rho)``; with white
    noise this is the ordinary least-squares interval. Measured coverage of the 95 % interval
    (1000 synthetic lines each): 0.958 (white noise, n = 50), 0.949 (AR(1) noise rho = 0.5,
    n = 200; the uncorrected interval 0.757), 0.931 (rho = 0.8, n = 200; uncorrected 0.479)."""
    from scipy import stats

    t = np.asarray(t, float)
    z = np.asarray(z, float)
    n = int(t.size)
    nan = float("nan")
    window = (float(t[0]) if n else nan, float(t[-1]) if n else nan)

    def out(rate, se, lo, hi, neff, rho, ok, reason):
        return SteadyRate(
            float(rate),
            float(se),
            float(lo),
            float(hi),
            float(confidence),
            n,
            float(neff),
            float(rho),
            *window,
            ok,
            reason,
        )

    if n < 3 or not np.all(np.isfinite(z)):
        return out(
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            False,
            f"{n} finite points in the window: at least 3 are needed",
        )
    tb = t - t.mean()
    stt = float(tb @ tb)
    if stt <= 0:
        return out(nan, nan, nan, nan, nan, nan, False, "the window spans no time")
    b = float(tb @ (z - z.mean())) / stt
    e = z - z.mean() - b * tb
    ee = float(e @ e)
    scale = max(float(np.max(np.abs(z))), 1e-300)
    if ee <= (n * 1e-14 * scale) ** 2 and abs(b) * float(np.ptp(t)) <= 1e-14 * scale:
        return out(
            0.0,
            0.0,
            0.0,
            0.0,
            n,
            0.0,
            False,
            f"the level does not change over the window (constant at {z[0]:.6g})",
        )
    if ee <= (n * 1e-14 * scale) ** 2:  # an exact line
        return out(b, 0.0, b, b, n, 0.0, True, "")
    rho = max(float(e[:-1] @ e[1:]) / ee, 0.0)
    rho = min(rho, 1.0 - 1e-12)
    inflate = (1.0 + rho) / (1.0 - rho)
    neff = n / inflate
    se = math.sqrt(ee / (n - 2) / stt * inflate)
    q = float(stats.t.ppf(0.5 + confidence / 2, max(neff - 2.0, 1.0)))
    lo, hi = b - q * se, b + q * se
    if neff < min_independent:
        return out(
            b,
            se,
            lo,
            hi,
            neff,
            rho,
            False,
            f"too few independent points: {n} frames worth n_eff = {neff:.3g} "
            f"(lag-1 autocorrelation {rho:.3g}) < {min_independent:g}; a longer window "
            "is needed",
        )
    if lo <= 0.0 <= hi:
        return out(
            b,
            se,
            lo,
            hi,
            neff,
            rho,
            False,
            f"the slope {b:.3g} +- {q * se:.2g} ({100 * confidence:g} %) is not "
            "significantly different from zero: the window is noise",
        )
    return out(b, se, lo, hi, neff, rho, True, "")


@dataclasses.dataclass(frozen=True)
class WearHistory:
    """Time series of a wear run (one entry per frame; SI).

    `time` s, `wear_level` z_w m, `damage_level` z_d m, `surface_level` z_s m (module
    docstring), `damaged_fraction` Q_d, `ejected_fraction` Q_w, `ra`, `rq` m, `rsk`, `rku` -,
    `work` J/m, `n_damaged`, `n_ejected` grains, `x` (m) sample abscissae and `profiles`
    (frames, m) of the current profile ``h_all``.
    """

    time: np.ndarray
    wear_level: np.ndarray
    damage_level: np.ndarray
    damaged_fraction: np.ndarray
    ejected_fraction: np.ndarray
    ra: np.ndarray
    rq: np.ndarray
    rsk: np.ndarray
    rku: np.ndarray
    work: np.ndarray
    n_damaged: np.ndarray
    n_ejected: np.ndarray
    x: np.ndarray
    profiles: np.ndarray
    surface_level: np.ndarray

    def steady_rate(
        self,
        start: float = 0.3,
        *,
        of: str = "wear_level",
        confidence: float = 0.95,
        min_independent: float = 5.0,
    ) -> SteadyRate:
        """The steady rate (unit of `of` per s) over the frames after `start` x duration:
        :func:`fit_steady_rate` of the series `of` (``wear_level`` by default, or
        ``damage_level``, ``surface_level``, ...). Check ``.ok`` before using ``.rate``: a
        window that is noise is refused with its ``.reason``."""
        if not 0.0 <= start < 1.0:
            raise ValueError(f"start = {start!r} is out of range: valid range is [0, 1) (-)")
        t = self.time
        sel = t >= start * t[-1]
        return fit_steady_rate(
            t[sel],
            getattr(self, of)[sel],
            confidence=confidence,
            min_independent=min_independent,
        )


def _roughness(z):
    zp = z - z.mean()
    m2 = np.mean(zp**2)
    if m2 <= (16 * np.finfo(float).eps * np.max(np.abs(z))) ** 2:
        return 0.0, 0.0, float("nan"), float("nan")
    rq = np.sqrt(m2)
    return (
        float(np.mean(np.abs(zp))),
        float(rq),
        float(np.mean(zp**3) / rq**3),
        float(np.mean(zp**4) / rq**4),
    )


def sample_points(micro, n_samples: int = 400) -> np.ndarray:
    """The abscissae (m) at which :func:`wear_history` samples the surface profiles."""
    return (np.arange(n_samples) + 0.5) * micro.length / n_samples


def history_row(micro, model, frame, x):
    """One frame's raw entries of :class:`WearHistory` (its profile ``h_all`` and the tuple
    time, mean h_all, mean h_intact, n_damaged, n_ejected, Ra, Rq, Rsk, Rku, work), so that a
    run can extend its history frame by frame (:func:`history_from_rows`)."""
    nm = model.n_matrix
    nv = np.asarray(micro.n_vertices)
    polys = grain_polygons(micro, frame)
    _, broken = grain_damage(model, frame.damage)
    present = frame.active[:nm]
    h_all = _profile(polys, nv, present, x, micro.length)
    ref = np.asarray(micro.vertices)  # the grains at their reference poses
    mat_all = _profile(ref, nv, present, x, micro.length)
    mat_int = _profile(ref, nv, present & ~broken, x, micro.length)
    row = (
        frame.time,
        mat_all.mean(),
        mat_int.mean(),
        broken.sum(),
        (~present).sum(),
        *_roughness(h_all),
        frame.work,
        h_all.mean(),
    )
    return h_all, row


def history_from_rows(model, x, profiles, rows) -> WearHistory:
    """:class:`WearHistory` of the rows of :func:`history_row`, the first one the initial
    frame's (the reference surface)."""
    nm = model.n_matrix
    r = np.array(rows, dtype=float)
    h0 = r[0, 1]
    return WearHistory(
        time=r[:, 0],
        wear_level=h0 - r[:, 1],
        damage_level=h0 - r[:, 2],
        damaged_fraction=r[:, 3] / nm,
        ejected_fraction=r[:, 4] / nm,
        ra=r[:, 5],
        rq=r[:, 6],
        rsk=r[:, 7],
        rku=r[:, 8],
        work=r[:, 9],
        n_damaged=r[:, 3].astype(int),
        n_ejected=r[:, 4].astype(int),
        x=x,
        profiles=np.array(profiles),
        surface_level=r[0, 10] - r[:, 10],
    )


def wear_history(micro, model, frames, initial, *, n_samples: int = 400) -> WearHistory:
    """:class:`WearHistory` of `frames` (the run's), with `initial` the frame at t = 0
    (e.g. ``Frame`` of the initial state) for the reference surface."""
    x = sample_points(micro, n_samples)
    profiles, rows = [], []
    for f in [initial] + list(frames):
        h, row = history_row(micro, model, f, x)
        profiles.append(h)
        rows.append(row)
    return history_from_rows(model, x, profiles, rows)


def plot_damage_depth(times, profiles, path: str, *, wear_levels=None, title: str = "",
                      max_curves: int = 8) -> None:
    """Broken fraction and the intact pairs' mean damage against depth below the initial
    surface (µm, downwards, as the thesis's Fig. C-28), one curve per time (s) of `times` (at
    most `max_curves`, evenly picked), for :class:`DamageProfile` `profiles`; `wear_levels`
    (m): the wear level at each time, drawn dotted in the curve's colour. Written to `path`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(profiles)
    if n == 0 or len(times) != n or (wear_levels is not None and len(wear_levels) != n):
        raise ValueError(f"plot_damage_depth needs as many times ({len(times)}) and wear levels "
                         f"as profiles ({n}), at least one")
    pick = sorted(set(np.linspace(0, n - 1, min(n, max_curves)).round().astype(int).tolist()))
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(10, 4.2))
    cm = plt.get_cmap("viridis")
    for j, k in enumerate(pick):
        p, c = profiles[k], cm(j / max(len(pick) - 1, 1))
        z = p.depth * 1e6
        lab = f"{times[k] * 1e6:.3g} µs"
        if wear_levels is not None:
            lab += f", $z_m^w$ {wear_levels[k] * 1e6:.3g} µm"
            for a in (a0, a1):
                a.axhline(wear_levels[k] * 1e6, color=c, lw=0.7, ls=":")
        a0.plot(p.broken_fraction, z, "-o", ms=2.5, lw=1.0, color=c, label=lab)
        a1.plot(p.mean_intact_damage, z, "-o", ms=2.5, lw=1.0, color=c)
    for a, xl in ((a0, "broken fraction of the bond pairs"),
                  (a1, "mean damage of the intact pairs")):
        a.set_ylim(profiles[0].depth_edges[-1] * 1e6, 0.0)
        a.set_xlabel(xl)
        a.set_ylabel("depth below the initial surface (µm)")
        a.grid(alpha=0.3)
    a0.set_xlim(0.0, 1.0)
    a0.legend(fontsize=7, loc="lower left")
    a0.set_title(title or "where the bonds broke", fontsize=9)
    a1.set_title("fatigue of the matter that still holds", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_wear(history: WearHistory, path: str, title: str = "") -> None:
    """Wear and damage levels, counts and roughness against time (µm, µs), written to `path`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = history.time * 1e6
    fig, ax = plt.subplots(2, 2, figsize=(10, 7))
    ax[0, 0].plot(t, history.wear_level * 1e6, label="wear level $z_m^w$")
    ax[0, 0].plot(t, history.damage_level * 1e6, label="damage level $z_m^d$")
    ax[0, 0].set(xlabel="t (µs)", ylabel="µm", title="wear and damage levels")
    ax[0, 0].legend()
    ax[0, 1].plot(t, history.damaged_fraction, label="damaged $Q_m^d$")
    ax[0, 1].plot(t, history.ejected_fraction, label="ejected $Q_m^w$")
    ax[0, 1].set(xlabel="t (µs)", ylabel="fraction of grains", title="grains")
    ax[0, 1].legend()
    ax[1, 0].plot(t, history.ra * 1e6, label="Ra")
    ax[1, 0].plot(t, history.rq * 1e6, label="Rq")
    ax[1, 0].set(xlabel="t (µs)", ylabel="µm", title="roughness")
    ax[1, 0].legend()
    ax[1, 1].plot(t, history.rsk, label="Rsk")
    ax[1, 1].plot(t, history.rku, label="Rku")
    ax[1, 1].set(xlabel="t (µs)", title="skewness, kurtosis")
    ax[1, 1].legend()
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_frames(micro, model, frames, path: str, *, n: int = 4, debris_vertices=None) -> None:
    """Damage maps: a strip of `n` frames, grains coloured by their mean bond damage, ejected
    grains left out, debris in grey, the workpiece's surface in blue (a profiled workpiece drawn
    as its profile at the frame's position), written to `path`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    idx = np.unique(np.linspace(0, len(frames) - 1, n).round().astype(int))
    nm = model.n_matrix
    nv = np.asarray(micro.n_vertices)
    fig, axes = plt.subplots(
        len(idx), 1, figsize=(7.5, 2.0 * len(idx) + 0.6), squeeze=False, layout="constrained"
    )
    for ax, k in zip(axes[:, 0], idx, strict=True):
        f = frames[k]
        top = f.workpiece[1]  # the workpiece's highest surface point (a profile's crests)
        polys = grain_polygons(micro, f)
        dmg, _ = grain_damage(model, f.damage)
        keep = f.active[:nm]
        sel = np.nonzero(keep)[0]
        L6 = micro.length * 1e6
        pc = PolyCollection(
            [polys[i, : nv[i]] * 1e6 + [sh, 0] for sh in (-L6, 0.0, L6) for i in sel],
            array=np.tile(dmg[keep], 3),
            cmap="inferno_r",
            edgecolors="k",
            linewidths=0.2,
        )
        pc.set_clim(0, 1)
        ax.add_collection(pc)
        if debris_vertices is not None and model.n_debris:
            th = f.angle[nm:]
            c, s = np.cos(th)[:, None], np.sin(th)[:, None]
            r = debris_vertices
            dv = (
                np.stack([c * r[..., 0] - s * r[..., 1], s * r[..., 0] + c * r[..., 1]], -1)
                + f.position[nm:, None, :]
            )
            for sh in (-micro.length, 0.0, micro.length):
                ax.add_collection(
                    PolyCollection(
                        [p * 1e6 + [sh * 1e6, 0] for p in dv],
                        facecolors="0.75",
                        edgecolors="0.4",
                        linewidths=0.2,
                    )
                )
            if model.has_profile:
                # the profiled surface y_w + z(x - x_w), periodic (linear between the nodes)
                xs = np.linspace(0.0, micro.length, 801)
                u = np.mod(xs - f.workpiece[0], micro.length)
                zk = np.asarray(model.profile_z)
                xk = np.arange(zk.size + 1) * (micro.length / zk.size)
                ys = f.workpiece[1] + np.interp(u, xk, np.r_[zk, zk[0]])
                ax.plot(xs * 1e6, ys * 1e6, color="tab:blue", lw=1)
                top = f.workpiece[1] + zk.max()
            else:
                ax.axhline(f.workpiece[1] * 1e6, color="tab:blue", lw=1)
        ax.set_xlim(0, micro.length * 1e6)
        ax.set_ylim(-1, (top if model.has_workpiece else micro.thickness) * 1e6 + 1)
        ax.set_aspect("equal")
        ax.set_title(f"t = {f.time * 1e6:.3g} µs", fontsize=9)
        ax.set_ylabel("y (µm)")
    axes[-1, 0].set_xlabel("x (µm)")
    fig.colorbar(
        pc, ax=axes[:, 0].tolist(), label="grain damage D (mean over its bonds)", shrink=0.8
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)

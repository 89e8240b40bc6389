"""What a wear run reports (thesis C.2, Fig. C-14): wear and damage levels, counts, roughness, maps.

From the saved frames (host numpy):

- grain damage: tributary-weighted mean damage of a grain's bond nodes; a grain is *damaged*
  (the thesis's D = 1) when every one of its bonds is broken (it is detached);
- surface profiles ``h(x)``: the highest point of the grains above each x, from their current
  (moved, rotated) polygons; ``h_all`` over the grains still in the system (ejected ones
  removed), ``h_intact`` over those not damaged either (0 where none: the base);
- wear level ``z_w(t) = mean h_all(0) - mean h_all(t)`` (the mean level of the contacting
  surface, detached grains still present included) and damage level
  ``z_d(t) = mean h_all(0) - mean h_intact(t)`` (the damage front, detached grains ignored),
  both measured from the initial surface, as in Fig. C-14 (``z_d >= z_w``);
- ``Q_d``, ``Q_w``: fractions of the matrix grains damaged (ejected ones included) and ejected
  (Fig. C-31); roughness Ra, Rq, Rsk, Rku of ``h_all`` (C.1-C.4).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = [
    "WearHistory",
    "wear_history",
    "grain_damage",
    "grain_polygons",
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
class WearHistory:
    """Time series of a wear run (one entry per frame; SI).

    `time` s, `wear_level` z_w m, `damage_level` z_d m, `damaged_fraction` Q_d, `ejected_fraction`
    Q_w, `ra`, `rq` m, `rsk`, `rku` -, `work` J/m, `n_damaged`, `n_ejected` grains, `x` (m)
    sample abscissae and `profiles` (frames, m) of ``h_all``.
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

    def steady_rate(self, start: float = 0.3) -> float:
        """Least-squares slope (m/s) of the wear level over the frames after `start` x duration."""
        t = self.time
        sel = t >= start * t[-1]
        if sel.sum() < 2:
            return float("nan")
        return float(np.polyfit(t[sel], self.wear_level[sel], 1)[0])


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


def wear_history(micro, model, frames, initial, *, n_samples: int = 400) -> WearHistory:
    """:class:`WearHistory` of `frames` (the run's), with `initial` the frame at t = 0
    (e.g. ``Frame`` of the initial state) for the reference surface."""
    nm = model.n_matrix
    nv = np.asarray(micro.n_vertices)
    x = (np.arange(n_samples) + 0.5) * micro.length / n_samples
    all_frames = [initial] + list(frames)
    rows = []
    profiles = []
    for f in all_frames:
        polys = grain_polygons(micro, f)
        _, broken = grain_damage(model, f.damage)
        present = f.active[:nm]
        h_all = _profile(polys, nv, present, x, micro.length)
        h_int = _profile(polys, nv, present & ~broken, x, micro.length)
        profiles.append(h_all)
        rows.append(
            (
                f.time,
                h_all.mean(),
                h_int.mean(),
                broken.sum(),
                (~present).sum(),
                *_roughness(h_all),
                f.work,
            )
        )
    r = np.array(rows)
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
    )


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

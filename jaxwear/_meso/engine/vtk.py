"""The frames of a mesoscale run for ParaView: a VTU time series and its ``.pvd`` collection.

For every frame (step N), three unstructured grids written with `meshio
<https://github.com/nschloe/meshio>`_ (points in m, z = 0):

- ``grains_N.vtu``: the matrix grains at their current poses as polygons (one cell block per
  vertex count), with cell data ``grain`` (index), ``damage`` (the grain's tributary-weighted
  mean bond damage D, :func:`jaxwear._meso.engine.outputs.grain_damage`), ``detached`` (1 when
  every bond of the grain is broken), ``ejected`` (1 once ejected; the grain stays where it left,
  hide it with a threshold) and ``displacement`` (m, of the centroid from its reference, 3
  components);
- ``bonds_N.vtu``: the bond node pairs as lines from the node on grain a to the node on grain b
  (or its base anchor), cell data ``bond`` (index), ``D`` (damage) and ``base`` (1 for a bond to
  the base); a pair across the period is drawn from a to b's image beside a;
- ``debris_N.vtu`` (when the scene has debris): the debris contours as polygons, cell data
  ``debris`` (index) and ``displacement`` (m, from the start).

``frames.pvd`` lists them with their times (s), one ``part`` per kind (0 grains, 1 bonds,
2 debris), and is rewritten atomically after every frame: ParaView opens it as one time series.
"""

from __future__ import annotations

import os
from xml.sax.saxutils import quoteattr

import numpy as np

from .outputs import grain_damage, grain_polygons

__all__ = ["VTKWriter", "frame_meshes", "write_pvd"]

KINDS = ("grains", "bonds", "debris")


def _pts3(xy):
    xy = np.asarray(xy, float).reshape(-1, 2)
    return np.c_[xy, np.zeros(len(xy))]


def _rot(r, th):
    c, s = np.cos(th), np.sin(th)
    return np.stack([c * r[..., 0] - s * r[..., 1], s * r[..., 0] + c * r[..., 1]], -1)


def frame_meshes(micro, model, frame, debris_vertices=None) -> dict:
    """The ``meshio.Mesh`` of each kind (``grains``, ``bonds``, ``debris``) at a frame."""
    import meshio

    nm = model.n_matrix
    nv = np.asarray(micro.n_vertices)
    polys = grain_polygons(micro, frame)
    dmg, broken = grain_damage(model, frame.damage)
    ejected = ~np.asarray(frame.active[:nm])
    disp = np.asarray(frame.position[:nm]) - np.asarray(model.ref_position[:nm])
    points, cells = [], []
    cdata = {k: [] for k in ("grain", "damage", "detached", "ejected", "displacement")}
    start = 0
    for k in np.unique(nv):
        idx = np.nonzero(nv == k)[0]
        pts = polys[idx, :k].reshape(-1, 2)
        points.append(pts)
        cells.append(("polygon", start + np.arange(len(idx) * k).reshape(len(idx), k)))
        start += len(pts)
        cdata["grain"].append(idx.astype(np.int64))
        cdata["damage"].append(dmg[idx])
        cdata["detached"].append(broken[idx].astype(np.int64))
        cdata["ejected"].append(ejected[idx].astype(np.int64))
        cdata["displacement"].append(np.c_[disp[idx], np.zeros(len(idx))])
    out = {"grains": meshio.Mesh(_pts3(np.concatenate(points)), cells, cell_data=cdata)}

    a, b = np.asarray(model.bond_a), np.asarray(model.bond_b)
    ra, rb = np.asarray(model.bond_ra), np.asarray(model.bond_rb)
    shift = np.asarray(model.bond_shift)
    pos, ang = np.asarray(frame.position), np.asarray(frame.angle)
    base = b < 0
    bi = np.maximum(b, 0)
    pa = pos[a] + _rot(ra, ang[a])
    pb = np.where(base[:, None], rb, pos[bi] + _rot(rb, ang[bi]) + np.c_[shift, 0 * shift])
    nb = a.size
    out["bonds"] = meshio.Mesh(
        _pts3(np.stack([pa, pb], 1)),
        [("line", np.arange(2 * nb).reshape(nb, 2))],
        cell_data={
            "bond": [np.arange(nb, dtype=np.int64)],
            "D": [np.asarray(frame.damage, float)],
            "base": [base.astype(np.int64)],
        },
    )
    if debris_vertices is not None and model.n_debris:
        dv = np.asarray(debris_vertices)
        nd, n = dv.shape[:2]
        xy = _rot(dv, ang[nm:, None]) + pos[nm:, None, :]
        ddisp = pos[nm:] - np.asarray(model.ref_position[nm:])
        out["debris"] = meshio.Mesh(
            _pts3(xy),
            [("polygon", np.arange(nd * n).reshape(nd, n))],
            cell_data={
                "debris": [np.arange(nd, dtype=np.int64)],
                "displacement": [np.c_[ddisp, np.zeros(nd)]],
            },
        )
    return out


def write_pvd(path: str, entries) -> None:
    """Write a ParaView collection: `entries` an iterable of ``(time s, part, file name)``
    (names relative to the ``.pvd``'s folder); atomically (a temporary file, then a rename)."""
    lines = [
        '<?xml version="1.0"?>',
        '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
        "  <Collection>",
    ]
    for t, part, name in entries:
        lines.append(
            f'    <DataSet timestep="{float(t)!r}" group="" part="{int(part)}" '
            f"file={quoteattr(name)}/>"
        )
    lines += ["  </Collection>", "</VTKFile>", ""]
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "w") as fh:
        fh.write("\n".join(lines))
    os.replace(tmp, path)


class VTKWriter:
    """Writes frames into `folder` (``KIND_NNNNNNNNN.vtu``) and keeps ``frames.pvd`` listing
    every frame written so far (with those already in the folder, for a resumed run)."""

    def __init__(self, folder: str, micro, model, debris=None):
        self.folder = folder
        self.micro, self.model = micro, model
        self.debris_vertices = None if debris is None else np.asarray(debris.vertices_body)
        self.entries: dict[int, tuple[float, list[tuple[int, str]]]] = {}
        os.makedirs(folder, exist_ok=True)

    def _kinds(self):
        has_debris = self.debris_vertices is not None and self.model.n_debris
        return [k for k in KINDS if k != "debris" or has_debris]

    def names(self, step: int) -> list[str]:
        return [f"{k}_{int(step):09d}.vtu" for k in self._kinds()]

    def write_missing(self, frames) -> None:
        """Write the files of each frame not yet written (atomically, each), then the ``.pvd``."""
        import meshio

        for f in frames:
            names = self.names(f.step)
            if not all(os.path.isfile(os.path.join(self.folder, n)) for n in names):
                meshes = frame_meshes(self.micro, self.model, f, self.debris_vertices)
                for kind, name in zip(self._kinds(), names, strict=True):
                    path = os.path.join(self.folder, name)
                    tmp = os.path.join(self.folder, f".tmp-{os.getpid()}-{name}")
                    meshio.write(tmp, meshes[kind], file_format="vtu")
                    os.replace(tmp, path)
            self.entries[int(f.step)] = (float(f.time), list(enumerate(names)))
        write_pvd(
            os.path.join(self.folder, "frames.pvd"),
            [
                (t, part, name)
                for _, (t, files) in sorted(self.entries.items())
                for part, name in files
            ],
        )

"""ParaView output of the mesoscale frames: VTU files and their .pvd collection, read back."""

import dataclasses
import os
import xml.etree.ElementTree as ET

import meshio
import numpy as np

from jaxwear._meso.engine.geometry import (
    debris_from_polygons,
    regular_polygon,
    square_grid_microstructure,
)
from jaxwear._meso.engine.model import build_model
from jaxwear._meso.engine.outputs import grain_damage
from jaxwear._meso.engine.run import Frame
from jaxwear._meso.engine.vtk import VTKWriter


def _cells(mesh, kind):
    """Concatenated cell data `kind` over the mesh's blocks."""
    return np.concatenate([np.asarray(x) for x in mesh.cell_data[kind]])


def test_frames_read_back_with_meshio(tmp_path):
    # a 4 x 2 square matrix (a = 2 um) under one 16-gon debris grain; frame 1 moves and turns
    # bodies, damages and ejects grains: every value read back from the files equals the frame's
    a = 2e-6
    micro = square_grid_microstructure(4, 2, a)
    lay = debris_from_polygons([regular_polygon(1.5e-6, 16)], [[3e-6, 5.5e-6]], micro.length)
    model = build_model(micro, lay, dt=1e-12)
    nm, nb, n = model.n_matrix, model.n_bond_nodes, model.n_bodies
    f0 = Frame(
        0,
        0.0,
        np.asarray(model.ref_position),
        np.zeros(n),
        np.ones(n, bool),
        np.zeros(nb),
        np.zeros(3),
        0.0,
        np.zeros(2),
        0,
        0,
    )
    rng = np.random.default_rng(2)
    damage = rng.uniform(0, 1, nb)
    ba, bb = np.asarray(model.bond_a), np.asarray(model.bond_b)
    damage[(ba == 6) | (bb == 6)] = 1.0  # grain 6 detached
    active = np.ones(n, bool)
    active[5] = False
    f1 = dataclasses.replace(
        f0,
        step=100,
        time=1e-10,
        position=f0.position + rng.normal(0, 0.1e-6, (n, 2)),
        angle=rng.normal(0, 0.1, n),
        damage=damage,
        active=active,
    )
    out = tmp_path / "vtk"
    w = VTKWriter(os.fspath(out), micro, model, lay)
    w.write_missing([f0])
    w.write_missing([f0, f1])  # f0 is not written twice; the collection lists both frames
    pvd = ET.parse(out / "frames.pvd").getroot()
    sets = pvd.find("Collection").findall("DataSet")
    assert [(float(d.get("timestep")), d.get("part")) for d in sets] == [
        (t, p) for t in (0.0, 1e-10) for p in ("0", "1", "2")
    ]
    for d in sets:
        assert (out / d.get("file")).is_file()

    g = meshio.read(out / "grains_000000100.vtu")
    idx = _cells(g, "grain")
    assert sorted(idx.tolist()) == list(range(nm))
    dmg, broken = grain_damage(model, damage)
    np.testing.assert_allclose(_cells(g, "damage"), dmg[idx], rtol=1e-15)
    np.testing.assert_array_equal(_cells(g, "ejected"), (idx == 5).astype(int))
    np.testing.assert_array_equal(_cells(g, "detached"), broken[idx].astype(int))
    assert broken[6] and _cells(g, "detached")[list(idx).index(6)] == 1
    disp = f1.position[:nm] - np.asarray(model.ref_position[:nm])
    np.testing.assert_allclose(_cells(g, "displacement")[:, :2], disp[idx], rtol=1e-12)
    # a square of side a: its polygon's centroid is the frame's position of the grain
    conn = np.concatenate([c.data for c in g.cells])
    cen = g.points[conn][:, :, :2].mean(1)
    np.testing.assert_allclose(cen, f1.position[idx], atol=1e-18 + 1e-12 * a)

    b = meshio.read(out / "bonds_000000100.vtu")
    assert b.cells[0].type == "line" and len(b.cells[0].data) == nb
    np.testing.assert_allclose(_cells(b, "D")[_cells(b, "bond")], damage, rtol=1e-15)
    # at t = 0 each bond's two nodes coincide (the pair's gap is zero)
    b0 = meshio.read(out / "bonds_000000000.vtu")
    seg = b0.points[b0.cells[0].data]
    np.testing.assert_allclose(seg[:, 0], seg[:, 1], atol=1e-12 * a)

    d = meshio.read(out / "debris_000000100.vtu")
    assert len(d.cells[0].data) == 1 and d.cells[0].data.shape[1] == 16
    th = f1.angle[nm]
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    want = np.asarray(lay.vertices_body[0]) @ rot.T + f1.position[nm]
    np.testing.assert_allclose(d.points[d.cells[0].data[0], :2], want, atol=1e-12 * a)

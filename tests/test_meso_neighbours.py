"""Mesoscale engine: the neighbour list during a run, against an all-pairs search.

The list holds, at each build, every (debris node, segment of another active body) pair within
the skin, and is rebuilt once the two largest body motions add up to the skin. Checked here on
the states of a run with rebuilds, against a brute-force numpy search over all node-segment
pairs (no cell list): exactly the pairs within the skin at the poses of each build; at random
steps between builds, every pair that can have come within the detection range since (the
distance now plus the motion of both bodies since the build below the skin) is listed; a
capacity below the most candidates a node has at a build raises the overflow flag, and one at
it does not.
"""

import equinox as eqx
import jax
import numpy as np
import pytest
from _meso_scene import penetrating as _penetrating
from _meso_scene import small_laws, small_matrix_and_layer

from jaxwear._meso.engine.detection import build_neighbour_list
from jaxwear._meso.engine.model import build_model
from jaxwear._meso.engine.run import meso_simulate
from jaxwear._meso.engine.state import initial_state
from jaxwear._meso.engine.step import meso_step

# The small scene's runs here, in tests/test_meso_profile.py and tests/test_meso_runs.py go
# frame by frame through meso_simulate with the same static settings (capacity 24: the churning
# layer below has nodes with more than the default 16 candidates), so they share one compiled
# chunk of one step; their files run on one worker.
CAPACITY = 24
pytestmark = pytest.mark.xdist_group("meso_small_scene")


def _distances(model, position, angle):
    """(nc, ns) distance (m) of every debris node to every segment (nearest periodic image),
    from the model's body-frame geometry with numpy alone."""
    pos, ang = np.asarray(position), np.asarray(angle)

    def world(local, body):
        c, s = np.cos(ang[body]), np.sin(ang[body])
        x, y = local[:, 0], local[:, 1]
        return pos[body] + np.stack([c * x - s * y, s * x + c * y], -1)

    sb = np.asarray(model.seg_body)
    P = world(np.asarray(model.node_local), np.asarray(model.node_body))
    A = world(np.asarray(model.seg_a), sb)
    B = world(np.asarray(model.seg_b), sb)
    L = model.length
    d = P[:, None, :] - A[None]
    d[..., 0] -= L * np.round(d[..., 0] / L)
    ab = (B - A)[None]
    t = np.clip(np.sum(d * ab, -1) / np.sum(ab * ab, -1), 0.0, 1.0)
    return np.linalg.norm(d - t[..., None] * ab, axis=-1)


def _admissible(model, active):
    """(nc, ns) bool: pairs the list may hold (segment valid, of another body, active)."""
    sb = np.asarray(model.seg_body)
    nb = np.asarray(model.node_body)
    act = np.asarray(active)
    return (
        (sb[None, :] != nb[:, None])
        & np.asarray(model.seg_valid)[None]
        & act[sb][None]
        & act[nb][:, None]
    )


def _listed(model, node, segment):
    """(nc, ns) bool: the pairs of a flat list; no pair twice."""
    node, seg = np.asarray(node), np.asarray(segment)
    ok = seg >= 0
    got = np.zeros((model.n_nodes, int(model.seg_body.shape[0])), bool)
    got[node[ok], seg[ok]] = True
    assert got.sum() == ok.sum()
    return got


def _run(model, state, n):
    """(position, angle, active, nlist) after each of n steps, stacked (chunks of one step)."""
    kept = []
    meso_simulate(model, state, n, save_every=1,
                  on_chunk=lambda _, s: kept.append((s.position, s.angle, s.active, s.nlist)))
    return jax.tree_util.tree_map(lambda *x: np.stack(x), *kept)


def test_neighbour_list_equals_all_pairs_during_a_run():
    micro, lay = small_matrix_and_layer()
    model = build_model(micro, lay, laws=small_laws(), bond_damping_ratio=0.1, capacity=CAPACITY)
    rng = np.random.default_rng(7)
    v0 = np.zeros((model.n_bodies, 2))
    deb = np.asarray(model.kind) == 1
    v0[deb] = rng.normal(0.0, 20.0, (int(deb.sum()), 2))  # m/s: the layer churns, lists age
    state = initial_state(model, velocity=v0)
    n = 240
    pos, ang, act, nl = _run(model, state, n)
    builds = np.asarray(nl.n_builds)
    skin = model.skin
    rebuilt = np.flatnonzero(np.diff(np.concatenate([[1], builds])) > 0)
    assert rebuilt.size >= 5  # several rebuilds inside the run (the test needs them)
    assert not bool(np.asarray(nl.overflow)[-1])
    # 1. right after each build: exactly the pairs within the skin at the build's poses
    worst = 0
    for i in rebuilt:
        ok = _admissible(model, act[i])
        at_build = (nl.ref_position[i], nl.ref_angle[i])
        ref = ((_distances(model, *at_build) < skin) | _penetrating(model, *at_build)) & ok
        got = _listed(model, nl.node[i], nl.segment[i]) & ok
        assert ref.sum() > 0
        np.testing.assert_array_equal(got, ref, err_msg=f"step {i + 1}")
        worst = max(worst, int(ref.sum(1).max()))
    # the largest count of candidates a node had at a build is what the list recorded
    assert int(np.asarray(nl.max_candidates)[-1]) == worst
    # 2. at random steps: every pair that may have come within the skin since the build is
    # in the list the next step uses (unless the two largest motions add up to more than the
    # skin: then the next step rebuilds first)
    r = np.asarray(model.radius)
    checked = 0
    for i in np.sort(rng.choice(n - 1, 16, replace=False)):
        d = np.asarray(pos[i]) - np.asarray(nl.ref_position[i])
        d[:, 0] -= model.length * np.round(d[:, 0] / model.length)
        move = np.hypot(d[:, 0], d[:, 1]) + np.abs(np.asarray(ang[i] - nl.ref_angle[i])) * r
        if np.sum(np.sort(move)[-2:]) > skin:
            assert builds[i + 1] == builds[i] + 1, f"step {i + 2} did not rebuild"
            continue
        checked += 1
        dist = _distances(model, pos[i], ang[i])
        reach = (
            dist + move[np.asarray(model.node_body)][:, None] + move[np.asarray(model.seg_body)]
        ) < skin
        need = reach & _admissible(model, act[i])
        got = _listed(model, nl.node[i], nl.segment[i])
        assert need.sum() > 0
        assert not np.any(need & ~got), f"step {i + 1}: a pair within reach is not listed"
    assert checked >= 8
    # 3. overflow: a capacity one below the most candidates of a node at a build overflows
    # there, a capacity equal to it does not
    i = rebuilt[-1]
    at_build = (nl.ref_position[i], nl.ref_angle[i])
    count = ((_distances(model, *at_build) < skin) | _penetrating(model, *at_build)) & _admissible(
        model, act[i]
    )
    k = int(count.sum(1).max())
    at = eqx.tree_at(
        lambda s: (s.position, s.angle, s.active),
        state,
        (nl.ref_position[i], nl.ref_angle[i], act[i]),
    )
    for cap, flag in ((k - 1, True), (k, False)):
        small = build_model(micro, lay, laws=small_laws(), bond_damping_ratio=0.1, capacity=cap)
        s0 = initial_state(small)
        fresh = eqx.tree_at(lambda nlist: nlist.overflow, s0.nlist, np.asarray(False))
        new, _ = build_neighbour_list(small, at, fresh, s0.contacts)
        assert bool(new.overflow) == flag, f"capacity {cap}, most candidates {k}"


def test_contact_updates_count_the_bond_pairs_that_carry_load():
    # two bonded square grains: intact at rest, every bond node pair is an update; cut (D = 1)
    # and pulled apart, none carries load and none counts; cut and pushed together, every pair
    # acts as a penalty and counts again
    import jaxwear as jw
    from jaxwear._meso.engine.geometry import square_grid_microstructure
    from jaxwear._meso.engine.model import LawSet

    micro = square_grid_microstructure(2, 1, 2e-6, periodic=False, base=False)
    laws = LawSet(bond=jw.CZMParams(k0=1e18, p_lim=800e6, delta_res=2e-9, dD_f_n=0.0))
    model = build_model(micro, None, laws=laws, dt=1.5e-11)
    nb = model.n_bond_nodes
    assert nb > 0

    def count(v1, damage):
        v0 = np.array([[0.0, 0.0], [v1, 0.0]])
        s = initial_state(model, velocity=v0, initial_damage=damage)
        for _ in range(5):
            s, info = meso_step(model, s)
        return int(info.n_contact_updates)

    assert count(0.0, 0.0) == nb
    assert count(1.0, 1.0) == 0  # grain 1 moves away (+x): the cut bonds open
    assert count(-1.0, 1.0) == nb  # towards grain 0: the cut bonds close and push


def test_a_node_deeper_than_the_skin_inside_a_grain_stays_listed_and_is_pushed_back():
    # two debris octagons, grain 0 turned so that a face looks along +x, grain 1's leftmost
    # vertex pushed two skins deep into that face (inside its detection box, l / 2 deep): a
    # build keeps that pair, whose distance exceeds the skin, and the step pushes the grains
    # apart. Before the build kept penetrating pairs, such a node was dropped at the next
    # rebuild and felt nothing from the grain it had entered.
    from _meso_scene import small_laws as laws

    from jaxwear._meso.engine.geometry import debris_from_polygons, regular_polygon

    L, d, n = 60e-6, 8e-6, 8
    poly = regular_polygon(d, n)
    lay = debris_from_polygons([poly, poly], [[20e-6, 20e-6], [30e-6, 20e-6]], L)
    model = build_model(None, lay, laws=laws(), workpiece=False)
    skin = model.skin
    nb, local = np.asarray(model.node_body), np.asarray(model.node_local)
    k = int(np.flatnonzero(nb == 1)[np.argmin(local[nb == 1, 0])])  # vertex at (-r, 0)
    apothem = float(np.max(np.hypot(*poly.T))) * np.cos(np.pi / n)
    state = initial_state(model)
    pos = np.asarray(state.position).copy()
    pos[1] = pos[0] + np.array([apothem - 2.0 * skin - local[k, 0], -local[k, 1]])
    ang = np.array([np.pi / n, 0.0])  # grain 0's face between its vertices at -+pi/n
    at = eqx.tree_at(
        lambda s: (s.position, s.angle), state, (jax.numpy.asarray(pos), jax.numpy.asarray(ang))
    )
    pen = _penetrating(model, at.position, at.angle)[k] & (np.asarray(model.seg_body) == 0)
    dist = _distances(model, at.position, at.angle)[k]
    segs = np.flatnonzero(pen)
    assert segs.size == 1
    np.testing.assert_allclose(dist[segs[0]], 2.0 * skin, rtol=1e-9)
    new, _ = build_neighbour_list(model, at, at.nlist, at.contacts)
    got = _listed(model, new.node, new.segment)
    assert got[k, segs[0]], "the penetrating pair was dropped by the build"
    # the next step pushes grain 1 out of grain 0 (+x) and grain 0 the other way
    s1, _ = meso_step(model, eqx.tree_at(lambda s: s.nlist, at, new))
    assert float(s1.velocity[1, 0]) > 0.0 > float(s1.velocity[0, 0])


def test_a_node_beyond_the_far_face_of_a_thin_grain_is_not_taken_for_a_deep_one():
    # a thin rectangle (8 x 1 um, 8 nodes: its faces cut in two) and an octagon whose top vertex
    # lies 0.6 um below the rectangle's bottom face, outside it. The detection box of a 4 um
    # segment of the rectangle's top face reaches l / 2 = 2 um inwards, past the far face, so
    # that vertex lies in the box, 1.6 um "deep";
    # the entry depth min(l / 2, h_c) (h_c = 0.5 um, the centroid's depth) leaves it out, and
    # the build lists no pair of it with the rectangle. Taken for a deep node, it was pushed
    # with 1.6 um of penetration: the 160 um RVE blew up at t = 0 (490 m/s in 50 steps).
    from _meso_scene import small_laws as laws

    from jaxwear._meso.engine.geometry import debris_from_polygons, regular_polygon

    L = 60e-6
    rect = 1e-6 * np.array(
        [[-4, -0.5], [0, -0.5], [4, -0.5], [4, 0], [4, 0.5], [0, 0.5], [-4, 0.5], [-4, 0]]
    )
    octagon = regular_polygon(4e-6, 8)
    r = float(np.max(np.hypot(*octagon.T)))
    below = 20e-6 - 0.5e-6 - 0.6e-6  # the octagon's top vertex
    lay = debris_from_polygons([rect, octagon], [[20e-6, 20e-6], [21e-6, below - r]], L)
    model = build_model(None, lay, laws=laws(), workpiece=False)
    state = initial_state(model)
    assert model.skin < 0.6e-6
    nb, sb = np.asarray(model.node_body), np.asarray(model.seg_body)
    local = np.asarray(model.node_local)
    k = int(np.flatnonzero(nb == 1)[np.argmax(local[nb == 1, 1])])  # the top vertex
    top = int(np.flatnonzero(sb == 0)[4])  # the top face's right half, (4, 0.5) -> (0, 0.5) um
    a, b = np.asarray(model.seg_a)[top], np.asarray(model.seg_b)[top]
    np.testing.assert_allclose([a[1], b[1], a[0], b[0]], [0.5e-6, 0.5e-6, 4e-6, 0.0], atol=1e-12)
    dist = _distances(model, state.position, state.angle)[k]
    np.testing.assert_allclose(dist[top], 1.6e-6, rtol=1e-9)  # inside l / 2 = 2 um of the face
    assert not _penetrating(model, state.position, state.angle)[k, top]
    got = _listed(model, state.nlist.node, state.nlist.segment)
    assert not np.any(got[k, sb == 0]), "a node outside the thin grain was listed with it"

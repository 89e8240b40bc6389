"""Mesoscale engine: the faster step's designs give the former step's answers.

- The flat pair list evaluated block by block, an empty block skipped (``pair_block > 0``, the
  default), against the former single pass over the whole list (``pair_block = 0``): the same
  contributions summed onto the bodies in another order, so the forces agree to rounding and
  the pair lists, contact counts and bond damage are the same.
- The neighbour-list build by blocks of nodes, a block above the matrix's reach scanning the
  debris table only (``detection.BUILD_BLOCK``), against the one-pass build: the same kept
  candidates in the same order, so the same lists and carried histories, bit for bit.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _meso_scene import small_laws, small_matrix_and_layer, thrown_layer_state

import jaxwear._meso.engine.detection as detection
from jaxwear._meso.engine.model import build_model
from jaxwear._meso.engine.step import meso_step, pair_blocks


@pytest.fixture(scope="module")
def scene():
    micro, lay = small_matrix_and_layer()
    # blocks of 32 pairs: the small scene's list (~200 slots) spans several blocks
    model = build_model(micro, lay, laws=small_laws(), bond_damping_ratio=0.1, pair_block=32)
    # the layer thrown down onto the matrix and churned, contacts made and lost
    return model, thrown_layer_state(model)


def _run(model, state, n):
    def body(s, _):
        s, info = meso_step(model, s)
        return s, (info.n_contact_updates, info.n_contacts, s.nlist.segment)

    return jax.jit(lambda s: jax.lax.scan(body, s, None, length=n))(state)


@pytest.fixture(scope="module")
def runs(scene):
    """160 steps of the new step and of the former one (compiled once for the module)."""
    model, state = scene
    former = dataclasses.replace(model, pair_block=0)
    return _run(model, state, 160), _run(former, state, 160)


def test_blocked_pair_list_equals_the_single_pass(scene, runs):
    model, state = scene
    assert len(pair_blocks(model)) >= 4
    assert len(pair_blocks(dataclasses.replace(model, pair_block=0))) == 1
    (new_s, (upd_n, con_n, seg_n)), (old_s, (upd_o, con_o, seg_o)) = runs
    # the run makes and loses contacts, and some block is skipped at some step
    assert int(np.max(np.asarray(con_o))) > 0
    seg = np.asarray(seg_o)
    lo = np.array([b[0] for b in pair_blocks(model)])
    assert np.any(seg[:, lo] < 0)  # a block empty (skipped) ...
    assert np.any(seg[:, 0] >= 0)  # ... while the first one is used
    assert int(new_s.nlist.n_builds) >= 3
    # integers: the same pairs, contact counts and updates at every step
    np.testing.assert_array_equal(np.asarray(seg_n), seg)
    np.testing.assert_array_equal(np.asarray(upd_n), np.asarray(upd_o))
    np.testing.assert_array_equal(np.asarray(con_n), np.asarray(con_o))
    # floats: a step's forces differ in the last bits (the same terms summed in another order,
    # ~1e-16 of the largest term), which 160 steps of colliding grains grow; 1e-10 of the
    # displacement over the run is far above that growth (measured 1e-13 .. 1e-15) and far below
    # any difference of design (a contact missed or counted twice moves a grain by ~1e-8 m here)
    disp = float(np.max(np.abs(np.asarray(old_s.position - state.position))))
    assert disp > 1e-7
    np.testing.assert_allclose(new_s.position, old_s.position, rtol=0, atol=1e-10 * disp)
    np.testing.assert_allclose(
        new_s.velocity, old_s.velocity, rtol=0, atol=1e-10 * float(jnp.max(jnp.abs(old_s.velocity)))
    )
    np.testing.assert_allclose(new_s.bonds.damage, old_s.bonds.damage, rtol=0, atol=1e-12)


def test_blocked_build_equals_the_one_pass_build(scene, runs, monkeypatch):
    model, _ = scene
    s = runs[0][0]  # a churned layer: grains at several heights
    # blocks of 32 nodes (one debris grain each): the grains above the matrix's reach skip it
    blk = 32
    A, B, _, _ = detection.segment_world(model, s.position, s.angle)
    matrix = np.asarray(model.kind)[np.asarray(model.seg_body)] == 0
    top = float(np.max(np.maximum(np.asarray(A)[matrix, 1], np.asarray(B)[matrix, 1])))
    ny = np.asarray(detection.node_positions(model, s.position, s.angle))[:, 1]
    low = ny.reshape(-1, blk).min(1)
    assert np.any(low > top + 2 * model.skin)  # some block skips the matrix table ...
    assert np.any(low < top + model.skin)  # ... and some scans it
    build = eqx.filter_jit(
        lambda m, st: detection.build_neighbour_list(m, st, st.nlist, st.contacts)
    )
    monkeypatch.setattr(detection, "BUILD_BLOCK", 10**9)
    one_pass = build(model, s)
    monkeypatch.setattr(detection, "BUILD_BLOCK", blk)
    blocked = eqx.filter_jit(
        lambda m, st: detection.build_neighbour_list(m, st, st.nlist, st.contacts)
    )(model, s)
    assert int(np.sum(np.asarray(one_pass[0].segment) >= 0)) > 0
    for a, b in zip(
        jax.tree_util.tree_leaves(one_pass), jax.tree_util.tree_leaves(blocked), strict=True
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))

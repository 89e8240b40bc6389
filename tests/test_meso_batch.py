"""Mesoscale engine: a batch of scenes stepped as one program (``batch.meso_batch_step``).

Checked on the small shared scene: each member of a batch (other bond strength and fatigue rate,
other initial velocities) follows its own unbatched run (`meso_simulate`), in both modes: same
damage and positions to the rounding that an extra build's other order of sums leaves. Vectorised
(``mode="vmap"``), the batch builds the list only at the steps where some member needs it (the
union of the members' own build steps, at most their sum), not at every step as
``vmap(meso_step)`` does; one after the other (``mode="map"``) each member makes its own builds.
Members of other shapes or configurations, and bad options, are refused by name before anything
runs.
"""

import equinox as eqx
import jax
import numpy as np
import pytest
from _meso_scene import small_laws, small_matrix_and_layer

from jaxwear._meso.engine.batch import (
    meso_batch_simulate,
    stack_meso_models,
    stack_meso_states,
)
from jaxwear._meso.engine.model import build_model
from jaxwear._meso.engine.run import meso_simulate
from jaxwear._meso.engine.state import initial_state

CAPACITY = 24
N_STEPS = 200
pytestmark = pytest.mark.xdist_group("meso_small_scene")


def _with_bond(model, p_lim, ddf):
    return eqx.tree_at(lambda m: (m.laws.bond.p_lim, m.laws.bond.dD_f_n, m.laws.bond.dD_f_t),
                       model, (p_lim, ddf, ddf))


@pytest.fixture(scope="module")
def scene():
    micro, lay = small_matrix_and_layer()
    model = build_model(micro, lay, laws=small_laws(), bond_damping_ratio=0.1, capacity=CAPACITY)
    deb = np.asarray(model.kind) == 1
    mat = np.asarray(model.kind) == 0
    states = []
    for seed in (3, 4):
        # the layer churns (20 m/s rms: several builds in the run) and the matrix grains shake
        # (2 m/s rms: their bonds are loaded and damaged)
        rng = np.random.default_rng(seed)
        v0 = np.zeros((model.n_bodies, 2))
        v0[deb] = rng.normal(0.0, 20.0, (int(deb.sum()), 2))
        v0[mat] = rng.normal(0.0, 2.0, (int(mat.sum()), 2))
        states.append(initial_state(model, velocity=v0))
    # the shared scene's bonds (50 MPa), and weak ones (2 MPa) that the impacts damage
    models = [_with_bond(model, 50e6, 1e-6), _with_bond(model, 2e6, 3e-5)]  # Pa, 1/Pa
    return models, states


@pytest.fixture(scope="module")
def solo(scene):
    models, states = scene
    return [meso_simulate(m, s, N_STEPS, save_every=1, throw=True)
            for m, s in zip(models, states, strict=True)]


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["vmap", "map"])
def test_members_follow_their_own_runs_and_build_only_when_one_needs_it(scene, solo, mode):
    models, states = scene
    batch = stack_meso_models(models)
    # only the bond strengths and fatigue rates differ: every other leaf of the model is shared
    assert sum(a == 0 for a in batch.axes) == 3
    run = meso_batch_simulate(batch, stack_meso_states(states), N_STEPS, chunk=N_STEPS,
                              mode=mode)
    assert run.ok and run.members == 2
    own = [np.asarray([f.n_builds for f in r.frames]) for r in solo]
    own_steps = [set(np.flatnonzero(np.diff(np.concatenate([[int(s.nlist.n_builds)], b])) > 0))
                 for s, b in zip(states, own, strict=True)]
    n_own = [len(x) for x in own_steps]
    assert min(n_own) >= 3  # the test needs rebuilds inside the run
    # one decision for the batch: every member rebuilt at each step where one of them needed it
    # (the union of their own build steps: the members' trajectories stay close to their own,
    # so their build steps are those of their own runs, give or take the steps moved by the
    # early builds), far below a build at every step (the select of vmap(meso_step))
    builds = np.asarray(run.builds)
    if mode == "vmap":
        assert builds[0] == builds[1]
        assert max(n_own) <= builds[0] <= sum(n_own) + 2
        assert builds[0] < N_STEPS // 10
    else:  # each member its own chunk: its own builds
        np.testing.assert_array_equal(builds, n_own)
    for i, r in enumerate(solo):
        got = run.state_of(i)
        ref = r.state
        # damage: the members' bonds differ, so their damage does; each equals its own
        # run's to the rounding of an other order of force sums (1e-9)
        np.testing.assert_allclose(np.asarray(got.bonds.damage), np.asarray(ref.bonds.damage),
                                   rtol=0, atol=1e-9)
        # positions: 200 steps of a churning layer grow last-bit differences; 1e-12 m is 1e-6
        # of the 0.5 um node spacing
        np.testing.assert_allclose(np.asarray(got.position), np.asarray(ref.position), rtol=0,
                                   atol=1e-12)
        assert int(got.step) == int(ref.step) == N_STEPS
    d0, d1 = (float(np.mean(np.asarray(r.state.bonds.damage))) for r in solo)
    assert d1 > d0 + 1e-3  # the members are not the same run: the weak bonds are damaged more


def test_refusals_name_what_differs(scene):
    models, states = scene
    with pytest.raises(ValueError, match="models is empty"):
        stack_meso_models([])
    other = eqx.tree_at(lambda m: m.node_local, models[0], np.asarray(models[0].node_local)[:-1])
    with pytest.raises(ValueError, match=r"model leaf .*node_local.* has shapes"):
        stack_meso_models([models[0], other])
    batch = stack_meso_models(models)
    with pytest.raises(ValueError, match="the batch has 2 members"):
        meso_batch_simulate(batch, stack_meso_states(states[:1]), 10)
    with pytest.raises(ValueError, match="2 members do not divide over 3 devices"):
        meso_batch_simulate(batch, stack_meso_states(states), 10, devices=[jax.devices()[0]] * 3)
    with pytest.raises(ValueError, match="mode = 'map' steps the members one after the other"):
        meso_batch_simulate(batch, stack_meso_states(states), 10, mode="map",
                            devices=[jax.devices()[0]] * 2)
    with pytest.raises(ValueError, match="mode = 'loop'"):
        meso_batch_simulate(batch, stack_meso_states(states), 10, mode="loop")
    with pytest.raises(ValueError, match="multiple of chunk"):
        meso_batch_simulate(batch, stack_meso_states(states), 10, chunk=3)
    fast = eqx.tree_at(lambda m: m.dt, models[1], models[1].dt * 0.5)
    with pytest.raises(ValueError, match="time steps dt differ"):
        meso_batch_simulate(stack_meso_models([models[0], fast]), stack_meso_states(states), 10)

"""Mesoscale engine: gradients through the time loop, checkpoint and restart, determinism."""

import io
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _meso_scene import small_laws, small_matrix_and_layer

import jaxwear as jw
from jaxwear._meso.engine.geometry import square_grid_microstructure
from jaxwear._meso.engine.model import LawSet, build_model
from jaxwear._meso.engine.results import RESULTS, result_name
from jaxwear._meso.engine.run import load_checkpoint, meso_rollout, meso_simulate
from jaxwear._meso.engine.state import initial_state

pytestmark = pytest.mark.xdist_group("meso_small_scene")  # see tests/test_meso_neighbours.py


def _pair(p_lim, delta_res, temperature=0.05):
    micro = square_grid_microstructure(2, 1, 2e-6, periodic=False, base=False)
    laws = LawSet(bond=jw.CZMParams(k0=1e18, p_lim=p_lim, delta_res=delta_res, dD_f_n=0.0))
    return build_model(
        micro,
        None,
        laws=laws,
        relaxation=jw.SmoothRelaxation(temperature),
        dt=1.5e-11,
        driven=np.array([True, False]),
    )


def test_gradient_through_time_loop_matches_central_differences():
    # grain 1 leaves its held neighbour at 8 m/s: the bond passes its peak and softens (the
    # kinetic energy exceeds the elastic energy at the peak, 6.4e-7 J/m, but not G_c l,
    # 1.6e-6 J/m), so the velocity after 64 steps depends on p_lim and delta_res through the
    # smoothly relaxed law. Reverse mode through 4 checkpointed blocks of 16 steps against
    # central differences (relative step 1e-5: truncation ~1e-10, rounding ~1e-11 of the
    # derivative; 1e-6 relative agreement is asked).
    v0 = np.array([[0.0, 0.0], [8.0, 0.0]])

    base = _pair(800e6, 2e-9)
    state = initial_state(base, velocity=v0)

    def final_velocity(p_lim, delta_res):
        model = eqx.tree_at(
            lambda m: (m.laws.bond.p_lim, m.laws.bond.delta_res), base, (p_lim, delta_res)
        )
        return meso_rollout(model, state, 4, 16).velocity[1, 0]

    f = jax.jit(final_velocity)
    g = jax.jit(jax.grad(final_velocity, argnums=(0, 1)))
    p0, d0 = jnp.asarray(800e6), jnp.asarray(2e-9)
    v_end = float(f(p0, d0))
    assert v_end < 7.0  # the bond pulled it back (softened but not broken)
    gp, gd = g(p0, d0)
    hp, hd = 1e-5 * float(p0), 1e-5 * float(d0)
    fd_p = (float(f(p0 + hp, d0)) - float(f(p0 - hp, d0))) / (2 * hp)
    fd_d = (float(f(p0, d0 + hd)) - float(f(p0, d0 - hd))) / (2 * hd)
    assert abs(fd_p) > 0 and abs(fd_d) > 0
    np.testing.assert_allclose(float(gp), fd_p, rtol=1e-6)
    np.testing.assert_allclose(float(gd), fd_d, rtol=1e-6)


def _small_scene():
    # capacity 24: the static settings of the small scene's runs in tests/test_meso_neighbours.py,
    # whose compiled chunk of one step these runs reuse
    micro, lay = small_matrix_and_layer()
    laws = small_laws()
    return build_model(
        micro, lay, laws=laws, bond_damping_ratio=0.1, workpiece_mass=1e-7, capacity=24
    )


def test_restart_from_checkpoint_equals_uninterrupted_run(tmp_path):
    model = _small_scene()
    state = initial_state(model)
    quiet, shown = io.StringIO(), io.StringIO()
    # progress: quiet off a terminal (None: the default of the command line), shown when asked.
    # Every run frame by frame (chunks of one step): one compiled chunk, and the frames are the
    # steps' own forces and workpiece states.
    full = meso_simulate(model, state, 120, save_every=1, progress=None, stream=quiet)
    assert quiet.getvalue() == "" and full.result == RESULTS.successful and full.ok
    path = os.fspath(tmp_path / "run.npz")
    first = meso_simulate(
        model,
        state,
        40,
        save_every=1,
        checkpoint=path,
        scene_digest="abc",
        progress=True,
        stream=shown,
    )
    assert "meso steps" in shown.getvalue() and "40/40" in shown.getvalue()
    with pytest.raises(ValueError, match="belongs to another scene"):
        load_checkpoint(path, state, scene_digest="abd")
    back = load_checkpoint(path, state, scene_digest="abc")
    rest = meso_simulate(model, back, 80, save_every=1)
    for a, b in zip(
        jax.tree_util.tree_leaves(full.state), jax.tree_util.tree_leaves(rest.state), strict=True
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert int(rest.state.step) == 120 and first.frames[-1].step == 40
    # determinism: the same run twice gives the same bits
    again = meso_simulate(model, state, 120, save_every=1)
    np.testing.assert_array_equal(np.asarray(again.state.position), np.asarray(full.state.position))
    # something happened, and the workpiece's motion balances its impulses: step by step,
    # M (v_y,end - v_y,0) = dt sum_k (F_y,k - p L) with F_y,k the debris' contact force
    # (symplectic Euler: exact but for rounding, ~1e-16 per step of the summed impulses); the
    # debris began to push back (their impulse measured 4.8e-3 of the load's: the workpiece is
    # still arriving after 120 steps)
    fy = np.array([f.workpiece_force[1] for f in full.frames])
    assert len(fy) == 120
    dt, pl = float(model.dt), float(model.pressure) * float(model.length)
    m = float(model.workpiece_mass)
    impulse = dt * np.sum(fy - pl)
    vy = float(full.state.workpiece[2]) - float(state.workpiece[2])
    np.testing.assert_allclose(m * vy, impulse, rtol=1e-10, atol=1e-12 * dt * 120 * pl)
    assert np.sum(fy) > 1e-3 * 120 * pl
    assert np.max(np.abs(np.asarray(full.state.position - state.position))) > 1e-12


def test_failures_are_result_codes():
    # a state whose neighbour list overflowed (the sticky flag the detection sets), or that
    # holds a NaN: the run stops at once with the result code and its message (throw=False),
    # or raises (throw=True)
    model = _small_scene()
    state = initial_state(model)
    over = eqx.tree_at(lambda s: s.nlist.overflow, state, jnp.asarray(True))
    bad = eqx.tree_at(lambda s: s.nonfinite, state, jnp.asarray(True))
    both = eqx.tree_at(lambda s: s.nonfinite, over, jnp.asarray(True))
    for s, name in ((over, "neighbour_overflow"), (bad, "nonfinite"), (both, "neighbour_overflow")):
        r = meso_simulate(model, s, 40, save_every=40, throw=False)
        assert not r.ok and result_name(r.result) == name and r.frames == []
        assert r.message.startswith("neighbour list overflow" if "over" in name else "non-finite")
    with pytest.raises(RuntimeError, match="non-finite position or velocity at step 0"):
        meso_simulate(model, bad, 40, save_every=40)

"""Fatigue cycle jumping: the jump on hand-made damage states (numbers computed by hand), the
strategy's validation, the invariants' flags; and (slow) the accelerated run of a tiny scene
against its unaccelerated run."""

import types
import warnings

import numpy as np
import pytest

import jaxwear as jw
from jaxwear._meso.engine.acceleration import (
    CycleJump,
    InvariantLimits,
    extrapolate_damage,
    fatigue_increment,
    run_invariants,
)

# increments are exact binary fractions, so that every N and damage below is exact
D0 = np.array([0.0, 0.5, 0.97, 1.0, 0.2])
INC = np.array([1 / 256, 1 / 128, 1 / 512, 0.0, 0.0])


def test_n_from_the_cap():
    # peak 1/128: N = floor(0.05 * 128) = floor(6.4) = 6; the first break is bond 2's,
    # ceil(0.03 * 512) = ceil(15.36) = 16 passes away, so it does not limit
    for stop in (False, True):
        j = extrapolate_damage(
            D0, INC, CycleJump(max_increment=0.05, stop_at_break=stop, break_margin=0.0)
        )
        assert int(j.n_passes) == 6 and int(j.n_cap) == 6
        np.testing.assert_array_equal(
            np.asarray(j.damage), [6 / 256, 0.5 + 6 / 128, 0.97 + 6 / 512, 1.0, 0.2]
        )
        assert not np.asarray(j.clipped).any()
        assert float(j.peak) == 1 / 128
    assert int(extrapolate_damage(D0, INC, CycleJump(break_margin=0.0)).n_break) == 16
    # to the default ceiling 0.999: ceil(0.029 * 512) = ceil(14.848) = 15
    assert int(extrapolate_damage(D0, INC, CycleJump()).n_break) == 15


def test_clipping_at_break_and_flags():
    d = D0.copy()
    d[2] = 0.995  # crosses 1 after ceil(0.005 * 512) = ceil(2.56) = 3 passes
    # without stop_at_break: N = 6 from the cap; bond 2 reaches 0.995 + 6/512 > 1: set to 1
    j = extrapolate_damage(
        d, INC, CycleJump(max_increment=0.05, stop_at_break=False, break_margin=0.0)
    )
    assert int(j.n_passes) == 6
    np.testing.assert_array_equal(np.asarray(j.damage), [6 / 256, 0.5 + 6 / 128, 1.0, 1.0, 0.2])
    np.testing.assert_array_equal(np.asarray(j.clipped), [False, False, True, False, False])
    # with it: N = 3, bond 2 set to exactly 1 (flagged), the others by 3 increments
    j = extrapolate_damage(
        d, INC, CycleJump(max_increment=0.05, stop_at_break=True, break_margin=0.0)
    )
    assert int(j.n_passes) == 3 and int(j.n_break) == 3
    np.testing.assert_array_equal(np.asarray(j.damage), [3 / 256, 0.5 + 3 / 128, 1.0, 1.0, 0.2])
    np.testing.assert_array_equal(np.asarray(j.clipped), [False, False, True, False, False])
    # with the margin 1/64: ceiling 63/64 = 0.984375; bond 2 reaches it after
    # ceil((0.984375 - 0.995) * 512) < 0, i.e. it is above it already: not extrapolated, and N
    # is the cap's 6; bond 1 (0.5 + 6/128 = 0.546875) stays below
    j = extrapolate_damage(d, INC, CycleJump(max_increment=0.05, break_margin=1 / 64))
    assert int(j.n_passes) == 6
    np.testing.assert_array_equal(np.asarray(j.damage), [6 / 256, 0.5 + 6 / 128, 0.995, 1.0, 0.2])
    assert not np.asarray(j.clipped).any()
    # a bond at 0.98 crossing the ceiling 63/64 after ceil(0.004375 * 512) = ceil(2.24) = 3
    # passes: N = 3, set to exactly 63/64 and flagged
    d2 = D0.copy()
    d2[2] = 0.98
    j = extrapolate_damage(d2, INC, CycleJump(max_increment=0.05, break_margin=1 / 64))
    assert int(j.n_passes) == 3
    np.testing.assert_array_equal(np.asarray(j.damage), [3 / 256, 0.5 + 3 / 128, 63 / 64, 1.0, 0.2])
    np.testing.assert_array_equal(np.asarray(j.clipped), [False, False, True, False, False])
    # the broken bond (D = 1) is never moved, even with an increment
    inc = INC.copy()
    inc[3] = 1 / 64
    j = extrapolate_damage(D0, inc, CycleJump(max_increment=0.05))
    assert int(j.n_passes) == 6 and float(np.asarray(j.damage)[3]) == 1.0


def test_no_jump_when_a_pass_exceeds_the_cap_and_bounds():
    inc = INC.copy()
    inc[0] = 0.1  # > 0.05 per pass: N = 0, nothing changes
    j = extrapolate_damage(D0, inc, CycleJump(max_increment=0.05))
    assert int(j.n_passes) == 0
    np.testing.assert_array_equal(np.asarray(j.damage), D0)
    # a horizon bound and max_passes bound N
    j = extrapolate_damage(D0, INC, CycleJump(), max_passes=2)
    assert int(j.n_passes) == 2 and int(j.n_break) == 15  # the break is not the horizon's
    assert int(extrapolate_damage(D0, INC, CycleJump(max_passes=4)).n_passes) == 4
    # no bond extrapolated: N = the bound
    z = np.zeros(5)
    assert int(extrapolate_damage(D0, z, CycleJump(max_passes=7)).n_passes) == 7


def test_fatigue_increment_leaves_out_softening_and_broken_bonds():
    d0 = np.array([0.0, 0.5, 0.9, 0.3])
    d1 = np.array([0.02, 0.6, 1.0, 0.31])
    mono = np.array([False, True, False, False])
    inc = np.asarray(fatigue_increment(d0, d1, mono, 0.5))
    np.testing.assert_allclose(inc, [0.04, 0.0, 0.0, 0.02], rtol=1e-12)


def test_bad_strategy_and_inputs_are_refused():
    with pytest.raises(ValueError, match="max_increment"):
        CycleJump(max_increment=0.0)
    with pytest.raises(ValueError, match="max_increment"):
        CycleJump(max_increment=0.8)
    with pytest.raises(ValueError, match="measure_passes"):
        CycleJump(measure_passes=0.0)
    with pytest.raises(ValueError, match="settle_passes"):
        CycleJump(settle_passes=-1.0)
    with pytest.raises(ValueError, match="max_passes"):
        CycleJump(max_passes=2.5)
    with pytest.raises(ValueError, match="rate"):
        CycleJump(rate="mean")
    with pytest.raises(ValueError, match="break_margin"):
        CycleJump(break_margin=0.5)
    with pytest.raises(ValueError, match="increment"):
        extrapolate_damage(D0, -INC, CycleJump())
    with pytest.raises(ValueError, match="damage"):
        extrapolate_damage(D0 + 0.5, INC, CycleJump())
    with pytest.raises(ValueError, match="inertial_number"):
        InvariantLimits(inertial_number=(0.1, 0.01))


def test_invariants_flag_each_violation():
    good = types.SimpleNamespace(velocity_ratio=0.08, inertial_number=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        inv = run_invariants(
            good, max_overlap=1e-8, node_spacing=4e-7, damage_per_pass_max=0.01,
            damage_per_pass_mean=0.001,
        )
    assert inv.ok and inv.overlap_ratio == pytest.approx(0.025, rel=1e-12)
    bad = types.SimpleNamespace(velocity_ratio=0.2, inertial_number=0.5)
    with pytest.warns(RuntimeWarning, match="run invariant violated"):
        inv = run_invariants(
            bad, max_overlap=1e-7, node_spacing=4e-7, damage_per_pass_max=0.2,
            damage_per_pass_mean=0.01,
        )
    assert not inv.ok and len(inv.violations) == 4
    assert any("v_t/v_waves" in v for v in inv.violations)
    assert any("overlap" in v for v in inv.violations)
    assert inv.as_dict()["ok"] is False


def test_public_names():
    assert jw.CycleJump is CycleJump and jw.extrapolate_damage is extrapolate_damage


def _tiny_scene():
    """9 matrix grains over a 12 um period under one debris grain, p_lim = 800 MPa (so that the
    first impact does not break bonds), fatigue at dD_f = 1 MPa^-1: a pass is 3390 steps."""
    import equinox as eqx
    from _meso_scene import K0, small_laws

    from jaxwear._meso.engine.model import build_model

    micro = jw.generate_microstructure(
        2, length=12e-6, thickness=4e-6, ks_tolerance=0.3, node_spacing=0.5e-6
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # it places 1 of the 2 grains asked for
        lay = jw.generate_debris_layer(
            2, n_grains=2, length=12e-6, thickness=4e-6, bottom=4.1e-6,
            target_solid_fraction=0.4, spectrum=jw.FourierSpectrum(n_nodes=24, cutoff=6),
        )
    bond = jw.CZMParams(k0=K0, p_lim=800e6, delta_res=2.5 * 800e6 / K0, p_f=1e6, dD_f_n=1e-6)
    laws = eqx.tree_at(lambda law: law.bond, small_laws(), bond)
    model = build_model(micro, lay, laws=laws, bond_damping_ratio=0.1, workpiece_mass=3e-8)
    checks = jw.meso_scene_checks(
        model, matrix_density=8900.0, debris_density=27.0,
        mean_grain_diameter=float(np.mean(micro.diameter)),
        debris_diameter=float(np.mean(lay.diameter)), layer_thickness=4e-6,
    )
    return model, checks


@pytest.mark.slow
def test_cycle_jumping_agrees_with_the_resolved_run():
    from jaxwear._meso.engine.acceleration import cycle_jump_simulate, resolved_simulate

    model, checks = _tiny_scene()
    s0 = jw.meso_initial_state(model)
    strat = CycleJump(max_increment=0.05, warmup_passes=0.75, measure_passes=0.25,
                      settle_passes=0.25)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the first impact's damage per pass
        ref = resolved_simulate(model, s0, 2.5, checks=checks, chunk=250, warmup_passes=0.75,
                                measure_passes=0.25)
        acc = cycle_jump_simulate(model, s0, strat, 2.5, checks=checks, chunk=250)
    assert acc.passes_jumped >= 1 and acc.speedup > 1.3
    assert abs(acc.equivalent_passes - ref.equivalent_passes) < 0.08  # within one chunk
    d_ref = np.asarray(ref.state.bonds.damage)
    d_acc = np.asarray(acc.state.bonds.damage)
    # the mean damage (0.26 here, from the first impacts) agrees within 0.01: a fifth of the
    # cap; the jump adds N x (mean rate) ~ 1e-3, and a rate applied per window instead of per
    # pass, or N passes applied twice, would move it by several 1e-3 to 1e-2 more
    assert abs(d_acc.mean() - d_ref.mean()) < 0.01
    # per bond: the jump adds at most the cap (0.05) to any bond, the trajectories' divergence
    # the rest; twice the cap bounds both
    assert np.max(np.abs(d_acc - d_ref)) < 0.1
    # the extrapolated part is the measured one: the jump record's peak x N is within the cap
    j = [r for r in acc.jumps if r.n_passes][0]
    assert j.peak_extrapolated * j.n_passes <= strat.max_increment

"""The scene's bond stiffnesses and its refusals before anything is built: the interface k0
against the node pair's stiffness, and bodies overlapping at t = 0 (the vectorised check against
a direct loop over grains and nodes)."""

import numpy as np
import pytest

from jaxwear._meso.engine.run import MODULUS_COEFFICIENT
from jaxwear._meso.engine.scene import _inside_many, build_scene, check_no_overlap, load_scene

# a small matrix, no debris: generation only (no model is compiled)
SMALL = {
    "matrix": {"length": 20e-6, "thickness": 4e-6, "node_spacing": 0.5e-6, "ks_tolerance": 0.2},
    "debris": {"n_grains": 0},
}


def _scene(**bond):
    return load_scene({**SMALL, "bond": bond})


def test_bond_stiffnesses_are_the_series_law():
    # k_s = E / (c d_m) gives the matrix E (docs §1); the interface k0 in series with the
    # grains' spring k_e: 1 / k_s = 1 / k0 + 1 / k_e (both to rounding)
    micro, _, model, info = build_scene(_scene(youngs_modulus=2.11e9, k0=1e18))
    d_m = float(np.mean(np.asarray(micro.diameter)))
    k_s = 2.11e9 / (MODULUS_COEFFICIENT * d_m)
    np.testing.assert_allclose(info["k_s"], k_s, rtol=1e-12)
    np.testing.assert_allclose(1.0 / info["k_s"], 1.0 / 1e18 + 1.0 / info["k_e"], rtol=1e-12)
    np.testing.assert_allclose(float(model.laws.bond.series_stiffness), k_s, rtol=1e-12)
    # k0 = 0: one spring, k0 = k_s and no spring in series
    _, _, _, one = build_scene(_scene(youngs_modulus=2.11e9, k0=0.0))
    assert one["k_e"] == np.inf
    np.testing.assert_allclose(one["k0"], k_s, rtol=1e-12)


@pytest.mark.parametrize("factor", [1.0, 0.5])
def test_interface_not_stiffer_than_the_pair_is_refused(factor):
    # the series spring needs k0 > k_s (1 / k_e = 1 / k_s - 1 / k0 > 0): k0 = k_s and below
    # are refused in one line naming [bond] k0, its value and the bound
    micro, _, _, info = build_scene(_scene(youngs_modulus=2.11e9))
    k0 = factor * info["k_s"]
    with pytest.raises(ValueError) as e:
        build_scene(_scene(youngs_modulus=2.11e9, k0=k0))
    msg = str(e.value)
    assert len(msg.splitlines()) == 1
    assert msg.startswith(f"[bond] k0 = {k0:.6g} Pa/m must exceed")
    assert f"{info['k_s']:.6g} Pa/m" in msg


def _loop_overlaps(micro, debris, tol):
    """Every overlapping (debris, other body) pair, by a direct loop: each point of one body
    tested against the other's polygon with the even-odd rule, periodic images in x."""
    L = float(micro.length)
    dv = np.asarray(debris.vertices)
    mv, nv = np.asarray(micro.vertices), np.asarray(micro.n_vertices)

    def deep(points, poly):
        out = []
        for p in points:
            inside = False
            for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
                if (a[1] > p[1]) != (b[1] > p[1]):
                    if p[0] < a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]):
                        inside = not inside
            e = np.roll(poly, -1, axis=0) - poly
            t = np.clip(np.sum((p - poly) * e, 1) / np.sum(e * e, 1), 0, 1)
            d = np.min(np.hypot(*(p - (poly + t[:, None] * e)).T))
            out.append(inside and d > tol)
        return any(out)

    found = set()
    for j in range(dv.shape[0]):
        for s in (-L, 0.0, L):
            q = dv[j] + [s, 0.0]
            for i in range(mv.shape[0]):
                poly = mv[i, : nv[i]]
                if deep(q, poly) or deep(poly, q):
                    found.add(("m", j, i))
            for k in range(j + 1, dv.shape[0]):
                if deep(q, dv[k]):
                    found.add(("d", j, k))
    return found


@pytest.mark.filterwarnings("ignore:generate_debris_layer placed")
def test_overlap_check_finds_what_a_direct_loop_finds():
    import jaxwear as jw

    micro = jw.generate_microstructure(
        3, length=12e-6, thickness=3e-6, ks_tolerance=0.3, node_spacing=0.5e-6
    )
    # debris above the matrix: apart (gap 0.2 um), then lowered into it (gap -0.6 um)
    for gap, want in ((0.2e-6, False), (-0.6e-6, True)):
        lay = jw.generate_debris_layer(
            4, n_grains=3, length=12e-6, thickness=5e-6, bottom=3e-6 + gap,
            target_solid_fraction=0.3, spectrum=jw.FourierSpectrum(n_nodes=16, cutoff=4),
        )
        ref = _loop_overlaps(micro, lay, 1e-9)
        assert bool(ref) == want
        if not want:
            check_no_overlap(micro, lay)
            continue
        with pytest.raises(ValueError) as e:
            check_no_overlap(micro, lay)
        msg = str(e.value)
        assert len(msg.splitlines()) == 1 and msg.startswith("bodies overlap at t = 0: debris")
        # the pair named is one the loop finds
        words = msg.split(":")[1].split()
        if words[1] == "grains":  # "debris grains j and k"
            assert ("d", int(words[2]), int(words[4])) in ref
        else:  # "debris grain j and matrix grain i"
            assert ("m", int(words[2]), int(words[6])) in ref


def test_inside_many_against_a_square():
    # unit square (padded with its last vertex repeated): inside and depth by hand
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 1.0]])
    pts = np.array([[0.5, 0.5], [0.9, 0.2], [1.5, 0.5], [-0.25, 2.0]])
    inside, depth = _inside_many(pts, sq[None])
    np.testing.assert_array_equal(inside[0], [True, True, False, False])
    np.testing.assert_allclose(depth[0], [0.5, 0.1, 0.5, np.hypot(0.25, 1.0)], rtol=1e-14)


def test_base_fatigue_ratio_sets_the_base_bonds_law():
    # [bond] base_fatigue_ratio: the base interface's fatigue rates over the bonds' (1: one
    # law, the step unchanged; 0: no fatigue at the base); out of range refused by name
    _, _, one, _ = build_scene(_scene(dD_f=1e-7))
    assert not one.has_base_law and one.laws.base_bond is None
    _, _, half, _ = build_scene(_scene(dD_f=1e-7, base_fatigue_ratio=0.5))
    assert half.has_base_law
    np.testing.assert_allclose(float(half.laws.base_bond.dD_f_n), 5e-8, rtol=1e-15)
    assert float(half.laws.base_bond.p_lim) == float(half.laws.bond.p_lim)
    with pytest.raises(ValueError, match=r"^\[bond\] base_fatigue_ratio = -1"):
        _scene(base_fatigue_ratio=-1.0)

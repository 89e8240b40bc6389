"""Wear and damage levels, counts and roughness from frames (Fig. C-14 definitions)."""

import numpy as np

from jaxwear._meso.engine.geometry import square_grid_microstructure
from jaxwear._meso.engine.model import build_model
from jaxwear._meso.engine.outputs import wear_history
from jaxwear._meso.engine.run import Frame


def _frame(model, active, damage, t):
    n = model.n_bodies
    return Frame(
        step=0,
        time=t,
        position=np.asarray(model.ref_position),
        angle=np.zeros(n),
        active=active,
        damage=damage,
        workpiece=np.zeros(3),
        work=0.0,
        workpiece_force=np.zeros(2),
        n_contacts=0,
        n_builds=0,
    )


def test_levels_counts_and_roughness_of_a_square_matrix():
    # 4 x 2 grains of side a: ejecting top grain 4 lowers the surface by a over a quarter of the
    # period (z_w = a / 4 exactly with sample points at cell midpoints); breaking every bond of
    # top grain 5 as well lowers the damage front by another a / 4 (z_d = a / 2); Q_d = 2/8
    # (the ejected grain is damaged too), Q_w = 1/8. The profile is a - ... two-level signal
    # whose Ra, Rq, Rsk, Rku follow from its level fractions.
    a = 2e-6
    micro = square_grid_microstructure(4, 2, a)
    model = build_model(micro, None, dt=1e-12)
    nb = model.n_bond_nodes
    ba, bb = np.asarray(model.bond_a), np.asarray(model.bond_b)
    d = np.zeros(nb)
    d[(ba == 4) | (bb == 4) | (ba == 5) | (bb == 5)] = 1.0
    active = np.ones(8, bool)
    active[4] = False
    f0 = _frame(model, np.ones(8, bool), np.zeros(nb), 0.0)
    f1 = _frame(model, active, d, 1e-6)
    h = wear_history(micro, model, [f1], f0, n_samples=400)
    np.testing.assert_allclose(h.wear_level, [0.0, a / 4], atol=1e-18)
    np.testing.assert_allclose(h.damage_level, [0.0, a / 2], atol=1e-18)
    np.testing.assert_allclose(h.damaged_fraction, [0.0, 2 / 8])
    np.testing.assert_allclose(h.ejected_fraction, [0.0, 1 / 8])
    # profile: height a on 1/4 of the samples, 2a on 3/4: deviations -3a/4 (p = 1/4), +a/4 (3/4)
    p, q = 0.25, 0.75
    dev = np.array([-0.75 * a, 0.25 * a])
    w = np.array([p, q])
    rq = np.sqrt(np.sum(w * dev**2))
    np.testing.assert_allclose(h.ra[1], np.sum(w * np.abs(dev)), rtol=1e-12)
    np.testing.assert_allclose(h.rq[1], rq, rtol=1e-12)
    np.testing.assert_allclose(h.rsk[1], np.sum(w * dev**3) / rq**3, rtol=1e-12)
    np.testing.assert_allclose(h.rku[1], np.sum(w * dev**4) / rq**4, rtol=1e-12)
    assert h.ra[0] == 0.0

"""The small random scene the mesoscale engine tests share: 5 matrix grains under 6 debris
grains over a 24 um period, and its contact laws (k0 = 2e15 Pa/m)."""

import numpy as np

import jaxwear as jw
from jaxwear._meso.engine.model import LawSet

K0 = 2e15  # Pa/m


def small_matrix_and_layer():
    """(Microstructure, DebrisLayer): 5 grains, 5 um thick; 6 debris grains in 7 um above."""
    micro = jw.generate_microstructure(
        5, length=24e-6, thickness=5e-6, ks_tolerance=0.2, node_spacing=0.5e-6
    )
    lay = jw.generate_debris_layer(
        6,
        n_grains=6,
        length=24e-6,
        thickness=7e-6,
        bottom=5.1e-6,
        target_solid_fraction=0.4,
        spectrum=jw.FourierSpectrum(n_nodes=32, cutoff=8),
    )
    return micro, lay


def small_laws(debris_debris=None, debris_workpiece=None):
    """CZM bonds (p_lim 50 MPa, fatigue), debris-matrix Mohr-Coulomb (zeta 1), and the impact
    law (zeta 0.1) for debris-debris and debris-workpiece unless given."""
    soft = jw.ImpactMohrCoulombParams(k0=K0, mu=0.3, zeta=0.1)
    return LawSet(
        bond=jw.CZMParams(k0=K0, p_lim=50e6, delta_res=2.5 * 50e6 / K0, p_f=1e6, dD_f_n=1e-6),
        debris_matrix=jw.ImpactMohrCoulombParams(k0=K0, mu=0.3, zeta=1.0),
        debris_debris=soft if debris_debris is None else debris_debris,
        debris_workpiece=soft if debris_workpiece is None else debris_workpiece,
    )


def thrown_layer_state(model, seed=7):
    """The scene's initial state with its debris layer thrown down onto the matrix: random
    velocities of 20 m/s rms plus 50 m/s downwards, the layer lowered by 0.35 um (its lowest
    node 0.08 um above the matrix's highest point), so that contacts are made and lost within a
    few hundred steps."""
    import equinox as eqx

    from jaxwear._meso.engine.state import initial_state

    rng = np.random.default_rng(seed)
    v0 = np.zeros((model.n_bodies, 2))
    deb = np.asarray(model.kind) == 1
    v0[deb] = rng.normal(0.0, 20.0, (int(deb.sum()), 2)) + np.array([0.0, -50.0])  # m/s
    state = initial_state(model, velocity=v0)
    drop = np.where(deb[:, None], np.array([0.0, -0.35e-6]), 0.0)
    return eqx.tree_at(lambda s: s.position, state, state.position + drop)


def penetrating(model, position, angle):
    """(nc, ns) bool: the debris node lies inside the body behind the segment, in the segment's
    detection box (between the outward bisectors at A and B, ``-min(l / 2, h_c) < gap_n < 0``,
    ``h_c`` the distance from the body's centroid to the segment's line), from the model's
    body-frame geometry with numpy alone."""
    pos, ang = np.asarray(position), np.asarray(angle)

    def rot(v, body):
        c, s = np.cos(ang[body]), np.sin(ang[body])
        return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], -1)

    sb, nb = np.asarray(model.seg_body), np.asarray(model.node_body)
    P = pos[nb] + rot(np.asarray(model.node_local), nb)
    A = pos[sb] + rot(np.asarray(model.seg_a), sb)
    ab = rot(np.asarray(model.seg_b), sb) - rot(np.asarray(model.seg_a), sb)
    bA, bB = rot(np.asarray(model.seg_bis_a), sb), rot(np.asarray(model.seg_bis_b), sb)
    L = model.length
    dx = P[:, None, 0] - A[None, :, 0]
    dx -= L * np.round(dx / L)
    dy = P[:, None, 1] - A[None, :, 1]
    ln = np.hypot(ab[:, 0], ab[:, 1])[None]
    a, b = np.asarray(model.seg_a), np.asarray(model.seg_b)
    h_c = ((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]) / np.hypot(*(b - a).T))[None]
    gap = (dx * ab[None, :, 1] - dy * ab[None, :, 0]) / ln
    return (
        (bA[None, :, 0] * dy - bA[None, :, 1] * dx >= 0)
        & (bB[None, :, 0] * (dy - ab[None, :, 1]) - bB[None, :, 1] * (dx - ab[None, :, 0]) < 0)
        & (gap > -np.minimum(0.5 * ln, h_c))
        & (gap < 0)
    )

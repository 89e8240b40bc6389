"""The small random scene the mesoscale engine tests share: 5 matrix grains under 6 debris
grains over a 24 um period, and its contact laws (k0 = 2e15 Pa/m)."""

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

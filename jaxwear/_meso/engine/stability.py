"""The stable step of the explicit scheme: one estimate of the bodies' largest natural frequency.

Symplectic Euler is stable for ``dt omega_max < 2``. Each body's stiffness is summed from what
holds it, translational ``k_lin`` (N/m per m of depth) and rotational ``k_rot``:

- every bond node pair of the body: its stiffest response, the interface's ``k0`` in series with
  the grains' spring ``k_e`` (:attr:`jaxwear.CZMParams.series_stiffness`, the largest over the
  bonds), times its tributary length, and for the rotation times the squared lever arm of the
  node about the body's centroid;
- a debris grain: the largest debris contact stiffness (debris-matrix or debris-workpiece) over
  a tenth of its perimeter (a few contact patches), lever arm its radius;
- a matrix grain under the scratch indenter: the indenter's contact stiffness over a half of
  its perimeter (the most of a convex grain a disc of larger radius can press), lever arm its
  radius. The indenter's own vertical mode (its mass on the contact) is far slower and is not
  counted.

``omega = sqrt(max(k_lin / m, k_rot / J))`` per body, the largest over the bodies that move (a
driven body's motion is imposed; all bodies if none moves). :func:`build_meso_model` takes its
default step from it and :func:`jaxwear.meso_scene_checks` reports ``dt omega_max``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["critical_frequency"]


def critical_frequency(model) -> float:
    """Largest natural-frequency estimate ``omega_max`` (rad/s) of a :class:`MesoModel`'s bodies
    on their bonds and contacts (the stable step is ``2 / omega_max``).

    **Arguments:**

    - `model`: the :class:`MesoModel` (its `dt` is not used).

    **Returns:** ``omega_max`` in rad/s (0 when nothing holds any body).
    """
    m = np.asarray(model.mass)
    inertia = np.asarray(model.inertia)
    n = m.size
    if n == 0:
        return 0.0
    k_lin = np.zeros(n)
    k_rot = np.zeros(n)
    if model.has_bonds:
        k_b = float(np.max(np.asarray(model.laws.bond.series_stiffness)))
        a, b = np.asarray(model.bond_a), np.asarray(model.bond_b)
        tr = np.asarray(model.bond_trib)
        ra, rb = np.asarray(model.bond_ra), np.asarray(model.bond_rb)
        np.add.at(k_lin, a, k_b * tr)
        np.add.at(k_rot, a, k_b * tr * (ra**2).sum(1))
        inner = b >= 0
        np.add.at(k_lin, b[inner], k_b * tr[inner])
        np.add.at(k_rot, b[inner], k_b * tr[inner] * (rb[inner] ** 2).sum(1))
    if model.has_debris:
        kd = max(
            float(np.max(np.asarray(model.laws.debris_matrix.k0))),
            float(np.max(np.asarray(model.laws.debris_workpiece.k0))),
        )
        per = np.zeros(n)
        np.add.at(per, np.asarray(model.node_body), np.asarray(model.node_trib))
        r = np.asarray(model.radius)
        k_lin += kd * 0.1 * per
        k_rot += kd * 0.1 * per * r**2
    if model.has_indenter:
        ki = float(np.max(np.asarray(model.indenter_law.k0)))
        per = np.zeros(n)
        np.add.at(per, np.asarray(model.tip_body), np.asarray(model.tip_trib))
        r = np.asarray(model.radius)
        k_lin += ki * 0.5 * per
        k_rot += ki * 0.5 * per * r**2
    om = np.sqrt(np.maximum(k_lin / m, k_rot / np.maximum(inertia, 1e-300)))
    free = ~np.asarray(model.driven)
    om = om[free] if free.any() else om
    return float(np.max(om))

"""The rigid circular indenter of the numerical scratch test (thesis C.3.2, Fig. C-35).

A rigid disc of radius ``R_s`` slides over the matrix at the imposed velocity ``v_s`` (x) under
a constant normal load ``F_s`` (N/m, downwards), free to move vertically; it does not rotate.
It touches the matrix through *tip nodes*: every contour edge of every matrix grain is cut into
pieces no longer than ``spacing``, a node at the middle of each piece with the piece's length as
its tributary length, so that a grain exposed by wear or torn out meets the indenter along all
its sides. The contact law is the purely cohesive Mohr-Coulomb law of C.3.2.2 (no Coulomb
friction, ``mu = 0``; the tangential traction capped by the cohesion ``Gamma``), applied with
the impact law's history at ``zeta = 1`` (the plain law, exactly): the apparent friction
``mu_s = F_t / F_s`` (C.24) is an output.

The indenter's pose lives in the state's workpiece slot: ``workpiece = (x, y_tip, v_y)``, with
``x`` the x of its centre (unwrapped, ``x = v_s t``), ``y_tip`` the height of its lowest point
(centre at ``y_tip + R_s``) and ``v_y`` its vertical velocity; the load is the model's
``pressure * length`` and its mass ``workpiece_mass`` (the step integrates it as it does the
workpiece).

Geometry of a node P against the disc of centre C: ``d = P - C`` (minimum image in x),
``gap_n = |d| - R_s`` (< 0 inside), outward normal ``n = d / |d|`` (from the indenter to the
node), tangent ``t = (-n_y, n_x)`` (``+x`` under the indenter), slip rate
``(v_P - (v_s, v_y)) . t``. Force on the node ``-(p_n n + p_t t) l_trib`` (``p_n < 0`` in
compression pushes it out), its opposite on the indenter.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..._validation import check_nonnegative, check_positive
from ..contact.mohr_coulomb import ImpactMohrCoulombParams, impact_mohr_coulomb
from .kinematics import rotate_xy

__all__ = [
    "Indenter",
    "critical_damping",
    "tip_nodes",
    "indenter_terms",
    "indenter_touch_height",
]


def critical_damping(ratio: float, mass: float, modulus: float) -> float:
    """Dashpot coefficient (N s/m^2) of damping ratio `ratio` for the indenter's vertical mode:
    ``2 ratio sqrt(k m)`` with the contact's stiffness per unit depth ``k = 2 E`` (`modulus` E,
    Pa, the matrix's): a line contact's stiffness is of the order of the modulus (2D Hertz);
    measured on a 168-grain matrix of E = 211 GPa, the undamped bounce's period gives
    ``k = 2.1 E``."""
    check_nonnegative("damping ratio", ratio, "-")
    return 2.0 * ratio * math.sqrt(2.0 * modulus * mass)


@dataclasses.dataclass(frozen=True)
class Indenter:
    """A rigid circular indenter under a constant normal load (thesis C.3.2, Tab. C-8, C-10).

    **Arguments:**

    - `radius`: R_s, m (thesis: 100 um).
    - `load`: F_s, normal load per unit depth, N/m, pressing down (thesis, jaxwear's Tab. C-8:
      4.93e5 N/m).
    - `velocity`: v_s, scratch velocity along +x, m/s (thesis: 200 m/s).
    - `mass`: kg/m per unit depth (> 0): its vertical inertia.
    - `k0`: contact stiffness per unit interface, Pa/m (Tab. C-10: 1e8 MPa/um = 1e20 Pa/m).
    - `cohesion`: Gamma, the tangential traction's cap, Pa (Tab. C-10: 3, 4.5, 6 GPa).
    - `mu`: Coulomb friction coefficient (-), 0 for the thesis's purely cohesive law.
    - `spacing`: longest piece of a matrix grain's contour carried by one tip node, m.
    - `ramp_time`: the load grows linearly from 0 to F_s over this time, s (0: all at once,
      which overshoots to about twice the static depth).
    - `damping`: a vertical dashpot on the indenter, N s/m^2 per unit depth (force
      ``-damping v_y``), so that its bounce on the matrix dies out and the depth is the
      quasi-static one; 0: none. :func:`critical_damping` gives the value of a damping ratio.
    """

    radius: float
    load: float
    velocity: float
    mass: float
    k0: float = 1e20
    cohesion: float = 4.5e9
    mu: float = 0.0
    spacing: float = 0.25e-6
    ramp_time: float = 0.0
    damping: float = 0.0

    def __post_init__(self):
        check_positive("indenter radius", self.radius, "m")
        check_nonnegative("indenter load", self.load, "N/m")
        check_positive("indenter velocity", self.velocity, "m/s")
        check_positive("indenter mass", self.mass, "kg/m")
        check_positive("indenter k0", self.k0, "Pa/m")
        check_nonnegative("indenter cohesion", self.cohesion, "Pa")
        check_nonnegative("indenter mu", self.mu, "-")
        check_positive("indenter spacing", self.spacing, "m")
        check_nonnegative("indenter ramp_time", self.ramp_time, "s")
        check_nonnegative("indenter damping", self.damping, "N s/m^2")

    @property
    def law(self) -> ImpactMohrCoulombParams:
        """The contact law: Mohr-Coulomb with cohesion Gamma (impact form, ``zeta = 1``)."""
        return ImpactMohrCoulombParams(k0=self.k0, mu=self.mu, gamma=self.cohesion, zeta=1.0)


def tip_nodes(polygons, bodies, spacing):
    """The tip nodes of the matrix grains' contours.

    **Arguments:** `polygons`: a list of (V_i, 2) arrays, each grain's contour about its
    centroid (m, counter-clockwise); `bodies`: the grain index of each; `spacing` m.

    **Returns:** ``(body, local, trib)``: (nt,) grain of each node, (nt, 2) its position in the
    grain's frame (m), (nt,) its tributary length (m); the tributary lengths of a grain add up
    to its perimeter.
    """
    body, local, trib = [], [], []
    for b, p in zip(bodies, polygons, strict=True):
        q = np.roll(p, -1, axis=0)
        for a, c in zip(p, q, strict=True):
            ln = float(np.hypot(*(c - a)))
            if ln <= 0:
                continue
            m = max(1, math.ceil(ln / spacing - 1e-9))
            s = (np.arange(m) + 0.5) / m
            local.append(a + s[:, None] * (c - a))
            body += [b] * m
            trib.append(np.full(m, ln / m))
    if not body:
        return np.zeros(0, int), np.zeros((0, 2)), np.zeros(0)
    return np.asarray(body, int), np.concatenate(local), np.concatenate(trib)


def _tip_kinematics(model, state, fr):
    tb = model.tip_body
    pos, vel, om = state.position, state.velocity, state.omega
    rx, ry = rotate_xy(model.tip_local[:, 0], model.tip_local[:, 1], fr.c[tb], fr.s[tb])
    px, py = pos[tb, 0] + rx, pos[tb, 1] + ry
    return tb, rx, ry, px, py, vel[tb, 0] - om[tb] * ry, vel[tb, 1] + om[tb] * rx


def indenter_terms(model, state, fr):
    """Contact forces between the indenter and the tip nodes.

    **Returns:** ``(fx, fy, torque, tip_body, new_tip_state, indenter_force, n_acting)``: the
    force (N/m) on each tip node's grain and its torque (N), the new contact histories (nt,),
    the total force on the indenter (2,) N/m, and the number of nodes in contact (inside the
    disc, or with a non-zero traction).
    """
    L, R = model.length, model.indenter_radius
    tb, rx, ry, px, py, vx, vy = _tip_kinematics(model, state, fr)
    cx = state.workpiece[0]
    cy = state.workpiece[1] + R
    dx = px - cx
    dx = dx - L * jnp.round(dx / L)
    dy = py - cy
    dist = jnp.sqrt(dx * dx + dy * dy)
    safe = jnp.maximum(dist, 1e-300)
    nx, ny = dx / safe, dy / safe
    tx, ty = -ny, nx
    gap_n = dist - R
    v_rel_t = (vx - model.velocity) * tx + (vy - state.workpiece[2]) * ty
    engaged = state.active[tb] & (gap_n < 0.0)
    gap_t = state.tip.gap_t_prev + model.dt * v_rel_t
    pn, pt, new = jax.vmap(impact_mohr_coulomb, in_axes=(None, 0, 0, 0, None))(
        model.indenter_law, state.tip, gap_n, gap_t, model.relaxation
    )
    trib = jnp.where(engaged, model.tip_trib, 0.0)
    fx = -(pn * nx + pt * tx) * trib  # on the node
    fy = -(pn * ny + pt * ty) * trib
    z = jnp.zeros_like(gap_n)
    new = jax.tree_util.tree_map(lambda x: jnp.where(engaged, x, z), new)
    n_acting = jnp.sum(engaged, dtype=jnp.int32)
    return fx, fy, rx * fy - ry * fx, tb, new, jnp.stack([-jnp.sum(fx), -jnp.sum(fy)]), n_acting


def indenter_touch_height(model, position, angle, x_centre=0.0):
    """Lowest tip height y_tip (m) at which no tip node of an active grain is inside the disc
    of centre ``(x_centre, y_tip + R_s)``: the indenter resting on the surface, just touching."""
    R, L = model.indenter_radius, model.length
    tb = model.tip_body
    rx, ry = rotate_xy(
        model.tip_local[:, 0], model.tip_local[:, 1], jnp.cos(angle[tb]), jnp.sin(angle[tb])
    )
    dx = position[tb, 0] + rx - x_centre
    dx = dx - L * jnp.round(dx / L)
    under = jnp.abs(dx) < R
    # the disc's lower boundary at dx lies R - sqrt(R^2 - dx^2) above its tip
    lift = jnp.sqrt(jnp.maximum(R * R - dx * dx, 0.0)) - R
    return jnp.max(jnp.where(under, position[tb, 1] + ry + lift, -jnp.inf))

"""Rigid-body kinematics in 2D: rotations, world positions of nodes and segments, images."""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["rotate", "cross", "node_positions", "segment_world", "min_image"]


def rotate(v, angle):
    """Rotate vectors ``v`` (..., 2) by ``angle`` (...) rad."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def cross(a, b):
    """z-component of ``a x b`` for (..., 2) vectors."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def perp_velocity(omega, r):
    """Velocity ``omega x r`` of a point at offset ``r`` (..., 2) of a body spinning at omega."""
    return jnp.stack([-omega * r[..., 1], omega * r[..., 0]], axis=-1)


def min_image(d, length):
    """Minimum-image x component of displacement vectors ``d`` (..., 2) for period ``length``."""
    return d.at[..., 0].add(-length * jnp.round(d[..., 0] / length))


def node_positions(model, position, angle):
    """World positions (nc, 2) m of the debris contour nodes."""
    b = model.node_body
    return position[b] + rotate(model.node_local, angle[b])


def segment_world(model, position, angle, idx=None):
    """World end points A, B (..., 2) m and outward bisectors at A and B of segments ``idx``."""
    if idx is None:
        idx = jnp.arange(model.seg_body.shape[0])
    b = model.seg_body[idx]
    th = angle[b]
    c = position[b]
    return (
        c + rotate(model.seg_a[idx], th),
        c + rotate(model.seg_b[idx], th),
        rotate(model.seg_bis_a[idx], th),
        rotate(model.seg_bis_b[idx], th),
    )

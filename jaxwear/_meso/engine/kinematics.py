"""Rigid-body kinematics in 2D: rotations, world positions of nodes and segments, images."""

from __future__ import annotations

import jax.numpy as jnp

__all__ = [
    "rotate",
    "rotate_cs",
    "rotate_xy",
    "cross",
    "node_positions",
    "segment_world",
    "min_image",
]


def rotate(v, angle):
    """Rotate vectors ``v`` (..., 2) by ``angle`` (...) rad."""
    return rotate_cs(v, jnp.cos(angle), jnp.sin(angle))


def rotate_cs(v, c, s):
    """Rotate vectors ``v`` (..., 2) by the angle whose cosine and sine are ``c``, ``s`` (...).

    The same arithmetic as :func:`rotate`: with ``c, s`` computed once per body and gathered
    (one cosine and one sine per body and step instead of per node or node pair), the result
    is the same to the last bit."""
    return jnp.stack(rotate_xy(v[..., 0], v[..., 1], c, s), axis=-1)


def rotate_xy(x, y, c, s):
    """Components ``(x', y')`` of the vector ``(x, y)`` rotated by the angle of cosine ``c`` and
    sine ``s`` (the component form of :func:`rotate_cs`, for structure-of-arrays kernels)."""
    return c * x - s * y, s * x + c * y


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
    """World end points A, B (..., 2) m and outward bisectors at A and B of segments ``idx``.

    Every segment is placed once (one cosine and sine per body, gathered per segment), then
    ``idx`` (any shape, e.g. a node-to-segment list) gathers the results: the same values as
    placing each entry of ``idx`` on its own, at the cost of the segments instead of the
    entries."""
    b = model.seg_body
    c, s = jnp.cos(angle)[b], jnp.sin(angle)[b]
    p = position[b]
    out = (
        p + rotate_cs(model.seg_a, c, s),
        p + rotate_cs(model.seg_b, c, s),
        rotate_cs(model.seg_bis_a, c, s),
        rotate_cs(model.seg_bis_b, c, s),
    )
    return out if idx is None else tuple(x[idx] for x in out)

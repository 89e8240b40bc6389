"""Broad phase: a periodic cell list of segments and a compact list of (node, segment) pairs.

Segments (every contour edge of every active body) are binned by their midpoints into cells of
side ``>= skin + l_max / 2`` (``l_max`` the longest segment), periodic in x, clipped in y to the
grid ``[y_lo, y_hi]`` (a body outside it lands in the border cells: more candidates, never fewer).
A debris node looks at the 3 x 3 cells around its own and keeps, nearest first, up to
``capacity`` segments of *other* bodies within ``skin`` (true point-to-segment distance, minimum
image in x), and every segment whose body it has entered, inside the segment's detection box
(:func:`_penetrating`, down to ``min(l / 2, h_c)`` below the segment, ``h_c`` the body
centroid's depth: :func:`_entry_depth`): the step pushes such a node back whatever its distance,
so a build must not drop it when it lies deeper than the skin (before 2026-12-21 it did: in the
160 um RVE, 6-31 debris nodes sat 0.46-2.3 um inside matrix grains after 1000-5000 steps,
unlisted and pushed by nothing). The cell search finds such a node to a depth of at least
``sqrt(skin (skin + l))`` below a segment of length ``l`` (the 3 x 3 cells reach ``skin + l_max
/ 2`` from the segment's midpoint; 2 um for the longest matrix segments of the RVE); the runs'
overlap invariant reports the deepest contact.

The kept pairs of all nodes are then packed, node by node, into one flat list of at most
``pair_capacity(model)`` pairs (``capacity x n_nodes / PAIR_FRACTION``), and the step evaluates
the contact laws on these pairs only, not on every slot of a (node, capacity) array (a node has
1-2 candidates on average in the reduced RVE, where capacity is 24: the dense array was 5.7-7.5
% filled). A cell with more segments than ``cell_capacity``, a node with more candidates than
``capacity`` or more pairs than the pair capacity set the sticky ``overflow`` flag: some contact
may have been missed, and :func:`jaxwear.meso_simulate` raises (or reports, with
``throw=False``). Nothing is ever dropped silently.

The list is rebuilt when two bodies may together have moved their points by the skin since the
last build (the two largest motions ``|dx| + |dtheta| r_max`` add up to more than the skin):
every pair joins two different bodies, so no pair can come into contact unseen.
Contact histories follow their (node, segment) pair across a rebuild.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..contact.mohr_coulomb import impact_mohr_coulomb_initial_state
from .kinematics import min_image, node_positions, segment_world

__all__ = ["build_neighbour_list", "needs_rebuild", "pair_capacity", "PAIR_FRACTION"]

# the flat pair list holds capacity x n_nodes / PAIR_FRACTION pairs: 6 a node on average with
# the scene's capacity 24, where the reduced RVE's nodes have 1.2-1.8 (3-5x headroom)
PAIR_FRACTION = 4
# debris nodes per block of a build (a block above the matrix's reach skips the matrix table)
BUILD_BLOCK = 128


def pair_capacity(model) -> int:
    """Length of the flat (node, segment) pair list of ``model``: ``ceil(capacity n_nodes /
    PAIR_FRACTION)``, at least ``capacity`` (one node may hold a full row)."""
    return max(int(model.capacity), -(-int(model.capacity) * int(model.n_nodes) // PAIR_FRACTION))


def _point_segment_distance(p, a, b):
    ab = b - a
    t = jnp.clip(jnp.sum((p - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-300), 0.0, 1.0)
    d = p - (a + t[..., None] * ab)
    return jnp.sqrt(jnp.sum(d * d, -1))


def _image_offset(px, py, ax, ay, length):
    """``P - A`` (m) from A's image nearest P (period ``length`` in x)."""
    dx = px - ax
    return dx - length * jnp.round(dx / length), py - ay


def _image_distance(px, py, ax, ay, abx, aby, length):
    """Distance (m) from the point ``(px, py)`` to the image nearest it (period ``length`` in x)
    of the segment from ``(ax, ay)`` along ``(abx, aby)``: :func:`_point_segment_distance` of
    the image, written component by component (the same operations, in the same order)."""
    dx, dy = _image_offset(px, py, ax, ay, length)
    a_x, a_y = px - dx, py - dy  # the image of A
    sx, sy = (a_x + abx) - a_x, (a_y + aby) - a_y
    t = jnp.clip(
        ((px - a_x) * sx + (py - a_y) * sy) / jnp.maximum(sx * sx + sy * sy, 1e-300), 0.0, 1.0
    )
    ex, ey = px - (a_x + t * sx), py - (a_y + t * sy)
    return jnp.sqrt(ex * ex + ey * ey)


def _entry_depth(model):
    """(ns,) depth (m) below each segment down to which a node counts as inside the segment's
    body: ``min(l / 2, h_c)``, with ``h_c = (a x b) / l`` the distance from the body's centroid
    (its frame's origin) to the segment's line (contours run counter-clockwise). The step's box
    reaches ``l / 2`` inwards; behind a grain thinner than that, the box leaves the grain, and a
    node there (outside the grain, beyond its far face) would be taken for a node ``l / 2``
    deep. A node above the centroid's depth is inside a convex body (the triangle of the
    segment and the centroid lies inside it)."""
    a, b = model.seg_a, model.seg_b
    ln = jnp.sqrt(jnp.sum((b - a) ** 2, -1))
    h_c = (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]) / jnp.maximum(ln, 1e-300)
    return jnp.minimum(0.5 * ln, h_c)


def _penetrating(px, py, ax, ay, abx, aby, bax, bay, bbx, bby, depth, length):
    """True where the point lies inside the body behind the segment, in the segment's detection
    box (the step's box, :func:`jaxwear._meso.engine.step._pair_terms`: between the outward
    bisectors ``b_A``, ``b_B`` at A and B) and less than ``depth`` (m, :func:`_entry_depth`)
    below it: a node pushed into a grain, which the step pushes back whatever its distance."""
    dx, dy = _image_offset(px, py, ax, ay, length)
    ln = jnp.sqrt(abx * abx + aby * aby)
    gap_n = (dx * aby - dy * abx) / jnp.maximum(ln, 1e-300)  # along n = (t_y, -t_x)
    return (
        (bax * dy - bay * dx >= 0)
        & (bbx * (dy - aby) - bby * (dx - abx) < 0)
        & (gap_n > -depth)
        & (gap_n < 0)
    )


def _grid(model, cell_size):
    L = model.length
    nx = max(1, int(L // cell_size))
    ny = max(1, int((model.y_hi - model.y_lo) // cell_size))
    return nx, ny, L / nx, (model.y_hi - model.y_lo) / ny


def _table(model, mid, valid, grid, cap):
    """Cell table (ncell, cap) of segment indices (-1 empty) and the overflow flag."""
    nx, ny, cw, ch = grid
    ncell = nx * ny
    L = model.length
    cx = jnp.clip(jnp.floor(jnp.mod(mid[:, 0], L) / cw).astype(jnp.int32), 0, nx - 1)
    cy = jnp.clip(jnp.floor((mid[:, 1] - model.y_lo) / ch).astype(jnp.int32), 0, ny - 1)
    cid = jnp.where(valid, cy * nx + cx, ncell)
    order = jnp.argsort(cid)
    sorted_cid = cid[order]
    counts = jnp.bincount(cid, length=ncell + 1)
    starts = jnp.cumsum(counts) - counts
    slot = jnp.arange(cid.shape[0]) - starts[sorted_cid]
    table = (
        jnp.full((ncell + 1, cap), -1, jnp.int32)
        .at[sorted_cid, slot]
        .set(order.astype(jnp.int32), mode="drop")
    )
    return table[:ncell], jnp.max(counts[:ncell]) > cap, jnp.max(counts[:ncell])


def _cells_around(model, p, grid):
    """Indices (9,) of the 3 x 3 cells around point p and whether each is to be scanned (inside
    the grid in y, each cell once)."""
    nx, ny, cw, ch = grid
    L = model.length
    offs = jnp.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)], jnp.int32)
    ncx = jnp.clip(jnp.floor(jnp.mod(p[0], L) / cw).astype(jnp.int32), 0, nx - 1)
    ncy = jnp.clip(jnp.floor((p[1] - model.y_lo) / ch).astype(jnp.int32), 0, ny - 1)
    gx = jnp.mod(ncx + offs[:, 0], nx)
    gy = ncy + offs[:, 1]
    ok = (gy >= 0) & (gy < ny)
    cells = jnp.where(ok, gy * nx + gx, 0)
    if nx < 3:  # the 3 x 3 block wraps onto itself: count each cell once
        dup = (
            (cells[:, None] == cells[None, :])
            & (jnp.arange(9)[:, None] > jnp.arange(9)[None, :])
            & ok[None, :]
        )
        ok = ok & ~jnp.any(dup, axis=1)
    return cells, ok


def _neighbour_cells(model, p, grid, table):
    """Segment indices (9 cap,) of the 3 x 3 cells around point p (each cell once)."""
    cells, ok = _cells_around(model, p, grid)
    return jnp.where(ok[:, None], table[cells], -1).reshape(-1)


def _cumsum(x):
    """Inclusive cumulative sum along the last axis as a log-depth scan (``jnp.cumsum`` lowers
    to a windowed reduction on the CPU, quadratic in the length)."""
    return jax.lax.associative_scan(jnp.add, x, axis=-1)


def _nearest_first(cand, dist, keep, K):
    """The kept candidates of one node, nearest first, in ``K`` slots (-1 empty).

    The kept candidates (few: at most ``K`` unless the list overflows) are first compacted,
    in candidate order, into ``K`` slots (a cumulative sum and a scatter), then ordered by
    distance by ranking the ``K`` slots among themselves (ties: the earlier candidate first).
    This is the order ``lax.top_k`` of the negated distances gives, without sorting every
    candidate of the 3 x 3 cells (``lax.top_k`` over them was nearly all of a build's time).
    With more than ``K`` kept (the list overflows, which the run reports) the first ``K`` in
    candidate order are kept instead of the ``K`` nearest.

    **Returns:** ``(segments (K,) int32, number of kept candidates)``.
    """
    n_keep = jnp.sum(keep)
    slot = jnp.where(keep, _cumsum(keep.astype(jnp.int32)) - 1, K)
    # one scatter of (distance, candidate) rows (a candidate index is exact in float64)
    rows = jnp.stack([dist, cand.astype(dist.dtype)], -1)
    empty = jnp.array([jnp.inf, -1.0], dist.dtype)
    packed = jnp.broadcast_to(empty, (K, 2)).at[slot].set(rows, mode="drop")
    d, seg = packed[:, 0], packed[:, 1].astype(jnp.int32)
    i = jnp.arange(K)
    before = (d[None, :] < d[:, None]) | ((d[None, :] == d[:, None]) & (i[None, :] < i[:, None]))
    rank = jnp.sum(before & (seg[None, :] >= 0), axis=1)
    out = jnp.full((K,), -1, jnp.int32).at[jnp.where(seg >= 0, rank, K)].set(seg, mode="drop")
    return out, n_keep


def build_neighbour_list(model, state, old, old_contacts):
    """Build the node-to-segment list for ``state``'s poses.

    Matrix segments (long, few) and debris segments (short, many) are binned in two cell lists
    with their own cell sizes (``skin + l_max / 2`` of each class) and capacities.

    The kept segments of each node (nearest first, at most ``capacity``) are packed node by
    node into the flat pair list of ``old``'s length (``pair_capacity(model)``); a pair present
    in the old list and the new one keeps its contact history (matched by its key ``node x
    n_segments + segment`` in the sorted keys of the old list), a new pair starts fresh.

    **Returns:** ``(NeighbourList, contacts)``: the new list and the carried contact histories.
    """
    L = model.length
    K = model.capacity
    pos, ang = state.position, state.angle
    A, B, bis_a, bis_b = segment_world(model, pos, ang)
    mid = 0.5 * (A + B)
    seg_body = model.seg_body
    valid = model.seg_valid & state.active[seg_body]
    is_matrix = model.kind[seg_body] == 0
    grids, tables, overflow, fill, deep = [], [], jnp.asarray(False), [], []
    for cls, size, cap in (
        (True, model.cell_size_matrix, model.cell_capacity_matrix),
        (False, model.cell_size, model.cell_capacity),
    ):
        if (cls and model.n_matrix == 0) or (not cls and model.n_debris == 0):
            continue
        g = _grid(model, size)
        t, o, mx = _table(model, mid, valid & (is_matrix == cls), g, cap)
        grids.append(g), tables.append(t), fill.append(mx)
        overflow = overflow | o
        # a class whose half segment length (the cell side less the skin) is below the skin
        # needs no penetration test: a node inside its box is within the skin of the segment
        deep.append(size - model.skin > model.skin)

    P = node_positions(model, pos, ang)
    nb = model.node_body
    skin = model.skin
    Ax, Ay = A[:, 0], A[:, 1]
    abx, aby = B[:, 0] - Ax, B[:, 1] - Ay
    # the geometry of each cell's segments, laid out like the cell tables (ncell, cap): a node
    # gathers 9 rows of each instead of 9 cap scattered segments; the bisectors and entry
    # depths only for a class that needs the penetration test
    base_geo = (Ax, Ay, abx, aby, seg_body)
    box_geo = (bis_a[:, 0], bis_a[:, 1], bis_b[:, 0], bis_b[:, 1], _entry_depth(model))
    geo = [
        tuple(x[jnp.maximum(t, 0)] for x in base_geo + (box_geo if d else ()))
        for t, d in zip(tables, deep, strict=True)
    ]

    def scan_tables(which):
        def one(args):
            p, body = args
            cand, keep, dist = [], [], []
            for k in which:
                cells, ok = _cells_around(model, p, grids[k])
                c = jnp.where(ok[:, None], tables[k][cells], -1).reshape(-1)
                ax, ay, sx, sy, sbody, *box = (x[cells].reshape(-1) for x in geo[k])
                d = _image_distance(p[0], p[1], ax, ay, sx, sy, L)
                near = d < skin
                if box:
                    near = near | _penetrating(p[0], p[1], ax, ay, sx, sy, *box, L)
                cand.append(c), dist.append(d)
                keep.append((c >= 0) & (sbody != body) & near)
            cand, dist, keep = (jnp.concatenate(x) for x in (cand, dist, keep))
            return _nearest_first(cand, dist, keep, K)

        return one

    every = tuple(range(len(tables)))
    nc = P.shape[0]
    blk = max(1, min(int(BUILD_BLOCK), int(model.node_batch)))
    if len(tables) < 2 or nc <= blk:
        seg, n_cand = jax.lax.map(
            scan_tables(every), (P, nb), batch_size=min(model.node_batch, max(1, nc))
        )
    else:
        # blocks of nodes taken by height: a block whose nodes all lie above the highest point
        # of every active matrix segment by more than the skin cannot keep a matrix segment,
        # and scans the debris table only (the same kept candidates in the same order: the
        # same list). The nodes are ordered by height first, so that the few that reach the
        # matrix (about 10 % in the RVE) fill the first blocks, instead of one low node making
        # its grain's whole block scan both tables.
        top = jnp.max(jnp.where(valid & is_matrix, jnp.maximum(A[:, 1], B[:, 1]), -jnp.inf))
        reach = top + skin * (1.0 + 1e-6)
        full, debris_only = jax.vmap(scan_tables(every)), jax.vmap(scan_tables(every[1:]))
        nblk = -(-nc // blk)
        pad = nblk * blk - nc  # the last block is completed with copies of the highest node
        by_height = jnp.argsort(P[:, 1])

        def blocks(x):
            x = x[by_height]
            x = jnp.concatenate([x, jnp.broadcast_to(x[-1], (pad,) + x.shape[1:])])
            return x.reshape((nblk, blk) + x.shape[1:])

        def one_block(_, args):
            near = jnp.min(args[0][:, 1]) < reach
            return None, jax.lax.cond(near, full, debris_only, args)

        # one compiled copy of each branch, looped over the blocks; back to node order
        _, (seg_h, n_h) = jax.lax.scan(one_block, None, (blocks(P), blocks(nb)))
        seg = jnp.zeros((nc, K), jnp.int32).at[by_height].set(seg_h.reshape(-1, K)[:nc])
        n_cand = jnp.zeros(nc, n_h.dtype).at[by_height].set(n_h.reshape(-1)[:nc])
    node_overflow = jnp.max(n_cand) > K
    cell_overflow = overflow

    # pack the kept pairs node by node into the flat list (empty slots of a row are at its end)
    npair = old.segment.shape[0]
    kept = (seg >= 0).reshape(-1)
    n_pairs = jnp.sum(kept, dtype=jnp.int32)
    at = jnp.where(kept, _cumsum(kept.astype(jnp.int32)) - 1, npair)
    rows = jnp.repeat(jnp.arange(seg.shape[0], dtype=jnp.int32), K)
    node = jnp.zeros(npair, jnp.int32).at[at].set(rows, mode="drop")
    segment = jnp.full(npair, -1, jnp.int32).at[at].set(seg.reshape(-1), mode="drop")
    pair_overflow = n_pairs > npair

    # carry the histories of pairs present before and after, node by node: the old list's
    # rows (its pairs are packed node by node, so a node's pairs are contiguous) are laid out
    # as (nc, K) like the new kept segments, and each new pair is looked up in its node's old
    # row (K x K comparisons a node, no sort of the whole list)
    old_filled = old.segment >= 0
    old_node = jnp.where(old_filled, old.node, nc)
    start = jnp.searchsorted(old_node, jnp.arange(nc, dtype=old_node.dtype))
    count = jnp.searchsorted(old_node, jnp.arange(nc, dtype=old_node.dtype), side="right") - start
    col = jnp.arange(K)
    slot_old = jnp.minimum(start[:, None] + col[None, :], npair - 1)  # (nc, K)
    old_seg = jnp.where(col[None, :] < count[:, None], old.segment[slot_old], -1)
    same = (seg[:, :, None] == old_seg[:, None, :]) & (seg[:, :, None] >= 0)  # (nc, K, K)
    has = jnp.any(same, axis=-1).reshape(-1)
    j = jnp.take_along_axis(slot_old, jnp.argmax(same, axis=-1), axis=1).reshape(-1)
    fresh = impact_mohr_coulomb_initial_state((npair,))

    def carried(o, f):
        rows = jnp.where(has, o[j], jnp.zeros((), o.dtype))
        return f.at[at].set(rows, mode="drop")

    contacts = jax.tree_util.tree_map(carried, old_contacts, fresh)

    new = type(old)(
        node=node,
        segment=segment,
        ref_position=pos,
        ref_angle=ang,
        overflow=old.overflow | cell_overflow | node_overflow | pair_overflow,
        n_builds=old.n_builds + 1,
        max_candidates=jnp.maximum(old.max_candidates, jnp.max(n_cand).astype(jnp.int32)),
        max_pairs=jnp.maximum(old.max_pairs, n_pairs),
        max_cell=jnp.maximum(
            old.max_cell, jnp.stack(fill + [jnp.asarray(0)] * (2 - len(fill))).astype(jnp.int32)
        ),
    )
    return new, contacts


def needs_rebuild(model, state):
    """True when two bodies may together have moved their points by more than the skin since
    the last build: the sum of the two largest motions ``|dx| + |dtheta| r_max`` exceeds the
    skin.

    Every listed pair joins two different bodies (a debris node and a segment of another
    body), so a pair's distance changes by at most the sum of its two bodies' motions, and
    that sum is at most the sum of the two largest motions of all bodies. This bound is never
    looser than ``2 max |motion|`` (each pair at most twice the largest motion), and it is
    tighter when one body moves faster than the others (in the 160 um RVE, where many debris
    move alike, 43 builds against 46 in the first 1000 steps).
    """
    nl = state.nlist
    d = min_image(state.position - nl.ref_position, model.length)
    move = jnp.sqrt(jnp.sum(d * d, -1)) + jnp.abs(state.angle - nl.ref_angle) * model.radius
    move = jnp.where(state.active, move, 0.0)
    if move.shape[0] < 2:
        return jnp.asarray(False)
    first = jnp.max(move)
    i = jnp.argmax(move)
    second = jnp.max(jnp.where(jnp.arange(move.shape[0]) == i, -jnp.inf, move))
    return first + second > model.skin

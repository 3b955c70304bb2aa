"""The motion graph: clips are nodes, an edge C1 -> C2 when C1 flows into C2.

Transition cost, the paper's Eq. 5 (default)::

    S(C1, C2) = 1/k * sum_{n=1..k} D(f_n^{C1, last k reversed}, f_n^{C2, first k})

where D is the sum of joint-position distances after aligning both frames'
root x, z and heading: each window is expressed in the frame of its boundary
frame (C1's last, C2's first), so the alignment is exact at the junction.
``method="kovar"`` uses Kovar's optimal 2D alignment of the two windows
instead (closed form, atan2), with squared distances, C1's last k frames in
forward order against C2's first k.

All pairs are computed with array operations, in row blocks to bound memory.
Edges are kept below a threshold relative to the database's own statistics
(the ``quantile`` of the action's pair costs); then each action's graph is
repaired, not pruned: every clip keeps its best edges in and out and is joined
to the action's strongly connected core, so a small database loses no clip
(a warning names the poor transitions this keeps).

Glossary: ``W (N, k, J, 3)`` aligned windows; ``cost (N, N) float64``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from ..arrays import Bools, Floats, Ints, Positions
from ..errors import Diagnostic, warning
from .database import ClipDatabase, facing
from .skeleton import qrot, qyaw

POOR_QUANTILE = 0.9     # a kept edge is poor above this quantile of the action's pairs
POOR_FACTOR = 2.0       # ... and above this many times the threshold (the median)


def poor_limit(sub: Floats, threshold: float) -> float:
    """The cost above which a kept transition of an action is called poor."""
    return max(POOR_FACTOR * threshold, float(np.quantile(sub, POOR_QUANTILE)))


def _aligned(pos: Positions, anchor: int, frames: Ints, head: float) -> Positions:
    """Frames ``frames`` of ``pos (F, J, 3)`` in the frame of frame ``anchor``:
    root x, z at 0 and heading along +Z."""
    w = pos[frames] - np.array([pos[anchor, 0, 0], 0.0, pos[anchor, 0, 2]])
    return qrot(qyaw(-head)[None, None], w)


def windows(db: ClipDatabase, k: int) -> tuple[Positions, Positions]:
    """(start windows, end windows), each ``(N, k, J, 3)``; end windows run
    backwards from the last frame, as Eq. 5 pairs them."""
    starts, ends = [], []
    for c in db.clips:
        f = c.frames
        kk = min(k, f)
        head = facing(db.skeleton, c.pos, c.motion.rot)
        idx_s = np.arange(kk)
        idx_e = f - 1 - np.arange(kk)
        ws = _aligned(c.pos, 0, idx_s, float(head[0]))
        we = _aligned(c.pos, f - 1, idx_e, float(head[-1]))
        if kk < k:                       # pad short clips by repeating the boundary frame
            ws = np.concatenate([ws, np.repeat(ws[-1:], k - kk, 0)])
            we = np.concatenate([we, np.repeat(we[-1:], k - kk, 0)])
        starts.append(ws)
        ends.append(we)
    return np.stack(starts), np.stack(ends)


def cost_matrix(db: ClipDatabase, k: int = 10, method: str = "paper",
                block: int = 4) -> Floats:
    """``(N, N)``: cost of going from clip i (rows) into clip j (columns)."""
    ws, we = windows(db, k)
    n = len(db.clips)
    out = np.empty((n, n))
    if method == "paper":
        # coordinates first, (3, N, k*J): the per-pair work is three flat
        # subtractions and a square root over contiguous memory (memory bound:
        # this layout is about 5x faster than reducing a trailing axis of 3)
        m = ws.shape[1] * ws.shape[2]
        S = np.ascontiguousarray(np.moveaxis(ws.reshape(n, m, 3), -1, 0))   # (3, N, m)
        E = np.ascontiguousarray(np.moveaxis(we.reshape(n, m, 3), -1, 0))
        for a in range(0, n, block):
            e = E[:, a:a + block, None, :]                                   # (3, b, 1, m)
            d2 = (e[0] - S[0][None]) ** 2
            d2 += (e[1] - S[1][None]) ** 2
            d2 += (e[2] - S[2][None]) ** 2                                   # (b, N, m)
            # sum over joints, mean over the k frame pairs: sum over m, / k
            out[a:a + block] = np.sqrt(d2).sum(axis=-1) / ws.shape[1]
        return out
    if method == "kovar":
        # C1's last k frames in forward order against C2's first k
        we_fwd = we[:, ::-1]
        return _kovar(we_fwd, ws, block)
    raise ValueError(f"unknown transition cost '{method}'")


def _kovar(a: Positions, b: Positions, block: int) -> Floats:
    """Kovar, Gleicher & Pighin's frame distance: min over theta, x0, z0 of
    sum ||p - T p'||^2, T a rotation about y then a ground translation (uniform
    weights)."""
    n = a.shape[0]
    A = a.reshape(n, -1, 3)
    B = b.reshape(n, -1, 3)
    m = A.shape[1]
    sa = A.sum(axis=1)           # (N, 3)
    sb = B.sum(axis=1)
    sq_a = (A ** 2).sum(axis=(1, 2))
    sq_b = (B ** 2).sum(axis=(1, 2))
    out = np.empty((n, n))
    Bx, By, Bz = (np.ascontiguousarray(B[..., c].T) for c in range(3))     # (m, N)
    rows = max(block, 256)
    for s in range(0, n, rows):
        Ai = A[s:s + rows]
        ax, ay, az = (np.ascontiguousarray(Ai[..., c]) for c in range(3))   # (b, m)
        # the cross sums over points are matrix products (BLAS): (b, N)
        xz = ax @ Bz                    # sum x_i z'_i
        zx = az @ Bx                    # sum z_i x'_i
        xx = ax @ Bx
        zz = az @ Bz
        yy = ay @ By
        xa, za = sa[s:s + rows, 0][:, None], sa[s:s + rows, 2][:, None]
        xb, zb = sb[None, :, 0], sb[None, :, 2]
        theta = np.arctan2((xz - zx) - (xa * zb - xb * za) / m,
                           (xx + zz) - (xa * xb + za * zb) / m)
        c, si = np.cos(theta), np.sin(theta)
        x0 = (xa - xb * c - zb * si) / m
        z0 = (za + xb * si - zb * c) / m
        # sum p . T p' with T p' = (c x' + s z' + x0, y', -s x' + c z' + z0)
        dot = c * xx + si * xz - si * zx + c * zz + yy + x0 * xa + z0 * za
        tb_sq = sq_b[None] + m * (x0 ** 2 + z0 ** 2) + 2 * (
            x0 * (c * xb + si * zb) + z0 * (-si * xb + c * zb))
        out[s:s + rows] = np.maximum(sq_a[s:s + rows, None] + tb_sq - 2 * dot, 0.0) / m
    return out


@dataclass(frozen=True, slots=True, eq=False)
class MotionGraph:
    db: ClipDatabase
    cost: Floats                       # (N, N) transition costs
    edges: Bools                       # (N, N) bool, within one action, pruned
    alive: Bools                       # (N,) bool: in its action's largest SCC
    thresholds: tuple[tuple[str, float], ...]
    warnings: tuple[Diagnostic, ...]

    def successors(self, i: int) -> Ints:
        return np.nonzero(self.edges[i])[0]


def build_graph(db: ClipDatabase, k: int = 10, method: str = "paper",
                quantile: float = 0.5) -> MotionGraph:
    """The graph of ``db``: per action, the edges cheaper than the ``quantile`` of
    the action's pair costs, then repaired so that no clip is lost.

    Pruning keeps what it can: every clip keeps its cheapest edge out and its
    cheapest edge in (within its action), and a clip still outside the action's
    largest strongly connected component is joined to it by the cheapest edge
    each way, so every clip of every action is played.  Edges kept above the
    threshold, dearer than ``POOR_QUANTILE`` of the action's pairs and than
    ``POOR_FACTOR`` times the threshold are *poor* transitions: a warning names the
    worst of them.
    """
    cost = cost_matrix(db, k, method)
    n = len(db.clips)
    edges = np.zeros((n, n), bool)
    alive = np.zeros(n, bool)
    warns: list[Diagnostic] = []
    thresholds = []
    for action in db.actions():
        idx = db.indices(action)
        sub = cost[np.ix_(idx, idx)]
        thr = float(np.quantile(sub, quantile)) if len(idx) > 1 else float(sub.max())
        thresholds.append((action, thr))
        e = _repaired(sub, sub <= thr)
        poor = e & (sub > poor_limit(sub, thr))
        if poor.any():
            i, j = np.unravel_index(int(np.argmax(np.where(poor, sub, -np.inf))), sub.shape)
            warns.append(warning(
                f"motion graph: {int(poor.sum())} '{action}' transition"
                f"{'s are' if poor.sum() > 1 else ' is'} poor (kept so that every clip is "
                f"played); the worst, {db.clips[idx[i]].name} -> {db.clips[idx[j]].name}, "
                f"costs {sub[i, j]:.3g} against the action's threshold {thr:.3g}",
                hint="more clips of this action give smoother transitions"))
        edges[np.ix_(idx, idx)] = e
        alive[idx] = True
    return MotionGraph(db, cost, edges, alive, tuple(thresholds), tuple(warns))


def _repaired(cost: Floats, e: Bools) -> Bools:
    """``e (n, n)`` with the edges added that make every clip reachable from and
    able to reach every other: each row's and column's cheapest edge, then the
    cheapest edge each way between the largest strongly connected component and
    every clip outside it (the cheapest such clip first), until one component
    holds them all."""
    n = len(cost)
    e = e.copy()
    if n == 1:
        e[0, 0] = True
        return e
    rows = np.arange(n)
    e[rows, np.argmin(cost, axis=1)] = True
    e[np.argmin(cost, axis=0), rows] = True
    while True:
        ncomp, labels = connected_components(csr_matrix(e), directed=True,
                                             connection="strong")
        if ncomp == 1:
            return e
        main = np.bincount(labels).argmax()
        inside = labels == main
        out = np.nonzero(~inside)[0]
        ins = np.nonzero(inside)[0]
        # the outside clip whose cheapest round trip with the component is cheapest
        to = cost[np.ix_(ins, out)]           # component -> clip
        back = cost[np.ix_(out, ins)]         # clip -> component
        trip = to.min(axis=0) + back.min(axis=1)
        c = int(np.argmin(trip))
        e[ins[int(np.argmin(to[:, c]))], out[c]] = True
        e[out[c], ins[int(np.argmin(back[c]))]] = True

"""Groups that move as a formation: the members follow their leader's route,
side by side, turning with it.

A group statement ``{a, b, c}`` places its members side by side at the start and
at the target (:meth:`padlc.plan.planner._Planner._formation`).  Planned alone,
each member would then take its own shortest route, and around an obstacle in
the group's way the members would split to either side.  Instead the middle
member leads: its route is planned as any route, and each other member walks
the leader's route shifted sideways by its place in the formation (mitred at
the turns, so the formation turns with the path), from its own place at the
start to its own place at the target.  Where that shifted route does not keep
the member's MIN pose clear, or turns where the rotation pose does not fit (a
door, a corridor), the member walks the leader's own route (single file, with a
warning): the space-time stage (:mod:`padlc.plan.crowd`) then times it behind
the leader.  Where neither fits, the member keeps its own route.
"""

from __future__ import annotations

import math

import numpy as np

from ..arrays import Points2
from ..scene.grid import Grid
from .correct import Poses, check_turns, segment_ok


def follow(leader: Points2, start: tuple[float, float], goal: tuple[float, float],
           offset: float, grid: Grid, poses: Poses, shift_steps: int) -> Points2 | None:
    """A member's route: ``leader (k, 2)`` shifted ``offset`` units to its left
    (negative: right) at every interior vertex, from ``start`` to ``goal``; None
    when it does not keep the MIN pose clear or cannot turn where it must."""
    if len(leader) < 3:
        return None                     # a straight route: the member's own is parallel
    d = np.diff(leader, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    if np.any(seg <= 0):
        return None
    u = d / seg[:, None]                                    # (k - 1, 2) unit directions
    t = u[:-1] + u[1:]                                      # bisectors at interior vertices
    tn = np.hypot(t[:, 0], t[:, 1])
    if np.any(tn < 1e-9):                                   # a U-turn: no formation
        return None
    t /= tn[:, None]
    cos_half = np.einsum("ij,ij->i", t, u[:-1])
    if np.any(cos_half < 0.5):                              # sharper than 120 degrees
        return None
    left = np.stack([-t[:, 1], t[:, 0]], axis=1)
    inner = leader[1:-1] + left * (offset / cos_half)[:, None]
    route = np.vstack([np.array(start, np.float64), inner, np.array(goal, np.float64)])
    need = poses.min / 2 + grid.cell / 2
    for a, b in zip(route[:-1], route[1:], strict=True):
        if math.dist(a, b) <= 0 or not segment_ok(grid, a, b, need):
            return None
    fixed, _, cut = check_turns(route, grid, poses, shift_steps)
    if cut is not None or len(fixed) != len(route):
        return None
    return route

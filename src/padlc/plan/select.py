"""Selecting the best candidate (Algorithm 4).

1. Candidates that reach the goal go to the comparison list C, the others to
   the spare list A.
2. In each list the path with the most JUMP cells wins.  padlc's JUMP cells are
   the rotation points of the corrected, straightened path: its turns (the
   paper's experiment picks "the path that turns most").  Ties are broken by
   the seeded generator (``--seed``), the only randomness of the planner (the
   clearance rule first gives a tie to the shortest of the tied candidates).
   Before that, candidates longer than ``max_detour`` (default 1.5) times the
   shortest goal-reaching one are dropped: the paper prefers salience, but
   not a loop around the whole scene.
3. C's winner if C is not empty, else A's winner (a partial path: the
   planner warns).  Among partial paths, the one that ends nearest the goal
   wins before turns are compared: a partial path is a fallback, not a show.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..arrays import Cells, Points2
from .correct import Cut


@dataclass(frozen=True, slots=True, eq=False)
class Candidate:
    index: int                   # 1-based, in search order
    cells: Cells                 # (n, 2) int64 corrected cell path
    polyline: Points2            # (k, 2) float64 world (x, z) straightened path
    turns: int                   # JUMP cells = interior vertices of the polyline
    tight: int                   # cells that needed the rotation pose (JUMP list of step 3)
    reached: bool
    length: float                # world units along the polyline
    min_clearance: float         # smallest clearance along the cells, world units
    raw_length: int              # moves of the raw A* path
    goal_distance: float         # from the path's end to the goal, world units
    cut: Cut | None = None       # where correction had to stop it (clearance rule)


def select(cands: Sequence[Candidate], rng: np.random.Generator,
           max_detour: float = 0.0, shorter_on_ties: bool = False) -> Candidate:
    """The best candidate; ``rng`` is drawn from only to break exact ties.

    ``max_detour > 0`` (padlc's guard; the paper has none) first drops goal-reaching
    candidates longer than that many times the shortest one, so that "most turns"
    cannot pick a loop around the whole scene.  ``shorter_on_ties`` (the clearance
    rule's choice) gives a tie in turns to the shortest of the tied candidates
    before the generator is asked: in a fixed frame window a longer path means a
    faster, less natural gait.
    """
    if not cands:
        raise ValueError("no candidates")
    reached = [c for c in cands if c.reached]
    if reached:
        pool = reached
        if max_detour > 0:
            shortest = min(c.length for c in pool)
            pool = [c for c in pool if c.length <= max_detour * shortest + 1e-9]
        best = max(c.turns for c in pool)
        tied = [c for c in pool if c.turns == best]
        if shorter_on_ties:
            short = min(round(c.length, 6) for c in tied)
            tied = [c for c in tied if round(c.length, 6) == short]
    else:
        nearest = min(round(c.goal_distance, 6) for c in cands)
        pool = [c for c in cands if round(c.goal_distance, 6) == nearest]
        best = max(c.turns for c in pool)
        tied = [c for c in pool if c.turns == best]
    if len(tied) == 1:
        return tied[0]
    return tied[int(rng.integers(len(tied)))]

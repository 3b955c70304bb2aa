"""The planning stage: a checked story + its scene -> a PCAL document.

Per subject, in time order, each statement starts where the previous one
ended (or at its own initial position, a cut).  A statement with a target is
planned with multi-path A* (Algorithm 2) over the cells that hold the
subject's MIN pose, each candidate corrected (Algorithm 3) and straightened,
and the best one selected (Algorithm 4).  Its frames are spread along the
chosen polyline by arc length; each straight run becomes one PCAL path.
A statement without a target gives one stationary path.

Group statements ``{a, b}`` plan each member, side by side: members' places
are spread across the direction of travel, one MAX pose apart.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from .. import pcal
from ..arrays import Bools, CellCosts, Cells, Floats, Mask, Points2
from ..config import DEFAULT, Config
from ..errors import Diagnostic, PlanError, error, warning
from ..model import Body
from ..padl.story import Absolute, Action, Here, Position, RelativeTo, Story
from ..scene.grid import DEFAULT_CELL, Grid, auto_margin, build_grid, story_cell
from ..scene.load import load_scene
from ..scene.model import Scene
from . import crowd
from .corners import fillet, sharp_corners
from .correct import (
    Cut,
    Poses,
    check_turns,
    correct,
    cost_map,
    line_clearance,
    polyline_cells,
    segment_ok,
    straighten,
)
from .resolve import GridCache, Resolved, Resolver
from .search import Prefetch, Searcher, multi_path
from .select import Candidate, select
from .timing import FrameError, Timing, natural_seconds, natural_timing, spread_frames

RUNS = ("run", "jog")          # actions timed with the run's natural speeds
#: How a statement meets its neighbours: (arrives moving, goes on moving, degrees the
#: way turns into it, degrees it turns out of it, the speed it arrives at: units/s)
Flags = tuple[bool, bool, float, float, float]
WAIT_ACTION = crowd.WAIT_ACTION    # the action of a wait (an early arrival, a yield)
SECONDS_PER_CELL = 1e-7        # a search visiting every cell (bench/planner.py, 1024² grids)


def poses_of(body: Body, config: Config, scale: float = 1.0) -> Poses:
    """MAX / rotation / MIN pose sizes (§2.3): 24 / 14 / 6 for the paper's body."""
    pc = config.plan
    return Poses((pc.pose_max or 2 * body.arm + body.width) * scale,
                 (pc.pose_rot or body.arm + body.width) * scale,
                 (pc.pose_min or 1.5 * body.width) * scale)


@dataclass(frozen=True, slots=True, eq=False)
class StatementPlan:
    action: Action
    subject: str
    start: tuple[int, int]
    goal: tuple[int, int] | None
    candidates: tuple[Candidate, ...]
    chosen: Candidate | None
    polyline: Points2                    # (k, 2) world (x, z); k = 1 when stationary
    start_frame: int
    end_frame: int


@dataclass(frozen=True, slots=True, eq=False)
class Plan:
    story: Story
    scene: Scene
    grid: Grid
    statements: tuple[StatementPlan, ...]
    document: pcal.Document
    warnings: tuple[Diagnostic, ...] = field(default=())
    config: Config = DEFAULT
    #: what the space-time stage did: each conflict between two subjects' first
    #: plans and how it was resolved (or not), and each pair's closest approach
    conflicts: tuple[crowd.Conflict, ...] = ()
    closest: dict[tuple[str, str], float] = field(default_factory=dict)


def load_story_scene(story: Story, config: Config) -> Scene:
    if story.scene is None:
        return Scene("(no scene)", ())
    return load_scene(story.scene, str(story.scene), config)


def _absolute_points(story: Story) -> Points2:
    pts = [(p.point[0], p.point[2]) for a in story.actions for p in (a.initial, a.target)
           if isinstance(p, Absolute)]
    return np.array(pts, np.float64).reshape(-1, 2)


def story_grid(story: Story, scene: Scene, config: Config = DEFAULT) -> Grid:
    """The grid a story is planned on: its scene, its absolute points, and (without
    terrain) a border wide enough for "very far" of its tallest character."""
    tall = max(story.characters, key=lambda c: c.body.height, default=None)
    margin = auto_margin(config, tall.body.height if tall else None)
    try:
        seeds = _seeds(story, scene)
        focus = None
        if seeds:
            xs, zs = [s[0] for s in seeds], [s[2] for s in seeds]
            focus = (min(xs), min(zs), max(xs), max(zs))
        pts = _absolute_points(story)
        if config.plan.cell is None:
            # (None: the cell the characters ask for, recorded in the PCAL as it is)
            narrow = _narrowest_walker(story)
            config = replace(config, plan=replace(
                config.plan, cell=story_cell(scene, config, narrow, pts, margin, focus)))
        # (the story's absolute positions come first among the seeds, as in pts)
        return build_grid(scene, config, pts, margin, seeds,
                          tall.body.height if tall else None, focus, own_seeds=len(pts))
    except PlanError as exc:
        if tall is None or any(o.kind == "terrain" for o in scene.objects):
            raise
        d = exc.first
        pts = _absolute_points(story)
        if _cells(pts, None, config) > config.plan.max_cells:
            # the story's own positions are too far apart: name the farthest one
            raise PlanError.at(_farthest(story, pts).span, d.message, "the story's positions "
                               "are too far apart for the grid; use a larger cell size "
                               "(--cell)") from None
        if _cells(pts, scene, config) > config.plan.max_cells:
            raise                   # the scene's extent: its message names the largest object
        # Without terrain the border grows with the tallest character: say so, there.
        raise PlanError.at(tall.span, d.message, f"the scene gets a border of {margin:,.0f} units "
                           f"for '{tall.name}' (height {tall.body.height:,.0f}) to move in; "
                           "use a larger cell size (--cell)") from None


def _narrowest_walker(story: Story) -> float | None:
    """The narrowest width (times its statement's ``scale``) of a subject that goes
    somewhere (a statement with a target); None: no one does.  A character declared
    and never used, or one that only stands (a prop), asks for no cell of its own (a
    0.01-wide pebble beside the square's walkers made their grid 425 times larger)."""
    widths = [story.character(name).body.width * (a.scale or 1.0)
              for a in story.actions if a.target is not None for name in a.subjects]
    return min(widths) if widths else None


def _cells(pts: Points2, scene: Scene | None, config: Config) -> float:
    """Cells of a grid around ``pts`` (and the scene's objects) without a border."""
    boxes = [(pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(), pts[:, 1].max())] \
        if len(pts) else []
    if scene is not None and scene.objects:
        boxes.append(scene.bounds())
    if not boxes:
        return 0.0
    cell = config.plan.cell or DEFAULT_CELL
    return float(((max(b[2] for b in boxes) - min(b[0] for b in boxes)) / cell + 2)
                 * ((max(b[3] for b in boxes) - min(b[1] for b in boxes)) / cell + 2))


def _farthest(story: Story, pts: Points2) -> Absolute:
    """The absolute position farthest from the story's first one (``pts[0]``)."""
    mid = pts[0]
    absolute = [p for a in story.actions for p in (a.initial, a.target)
                if isinstance(p, Absolute)]
    return max(absolute, key=lambda p: float(np.hypot(p.point[0] - mid[0],
                                                      p.point[2] - mid[1])))


def _seeds(story: Story, scene: Scene) -> list[tuple[float, float, float]]:
    """Where the walkable-surface model starts walking from: the story's absolute
    positions (at their height) and, around each object the story names, the
    ground at the object's base (its footprint's corners pushed out by a little,
    its lowest point's height)."""
    out: list[tuple[float, float, float]] = []
    names: set[str] = set()
    for a in story.actions:
        for p in (a.initial, a.target):
            if isinstance(p, Absolute):
                out.append(p.point)
            elif isinstance(p, RelativeTo):
                names.add(p.object)
        if a.object:
            names.add(a.object)
    names |= {target for alias, target in scene.aliases if alias in names}
    for o in scene.objects:
        if o.name not in names or o.kind != "obstacle":
            continue
        fp = o.footprint
        cx, cz = fp.center
        pts = fp.corners() if hasattr(fp, "corners") else np.array(
            [(cx + fp.radius * dx, cz + fp.radius * dz) for dx, dz in
             ((1, 0), (0, 1), (-1, 0), (0, -1))])
        for x, z in pts:
            dx, dz = x - cx, z - cz
            k = 1.0 + 1.0 / max(math.hypot(dx, dz), 1e-9)
            out.append((cx + dx * k * 1.05, o.y_min, cz + dz * k * 1.05))
    return out


class _Planner:
    def __init__(self, story: Story, scene: Scene, config: Config, seed: int,
                 candidates: int | None) -> None:
        self.story, self.scene, self.config = story, scene, config
        self.rng = np.random.default_rng(seed)
        self.n = candidates or config.plan.candidates
        self.seed = seed
        self.grid = story_grid(story, scene, config)
        if config.plan.cell is None:        # the PCAL records the cell the grid has
            self.config = config = replace(config, plan=replace(config.plan,
                                                                cell=self.grid.cell))
        self.resolver = Resolver(self.grid, scene, config)
        self.searcher = Searcher(self.grid.shape)
        self.diags: list[Diagnostic] = []
        self.plans: list[StatementPlan] = []
        self.exact: dict[tuple[int, int], tuple[float, float]] = {}
        self._costs: GridCache[Poses, CellCosts] = GridCache(config.limits.mask_cache_bytes)
        self._estimate()
        self.formations: dict[tuple[int, str], list[tuple[int, int]]] = {}
        self.conflicts: tuple[crowd.Conflict, ...] = ()
        self.closest: dict[tuple[str, str], float] = {}
        # the searches of the statements whose places are known before planning, run
        # ahead on a second thread (:meth:`_prefetch`), and those places
        self.prefetch: Prefetch | None = None
        self._resolved: dict[tuple[Position, float, float], Resolved] = {}

    def _estimate(self) -> None:
        """Warn, before the work, when planning may take long: each moving statement
        runs up to N searches that may visit every cell of the grid (about
        ``SECONDS_PER_CELL`` each, measured on this project's benches; open ground
        takes far less)."""
        moves = sum(len(a.subjects) for a in self.story.actions if a.target is not None)
        h, w = self.grid.shape
        worst = moves * self.n * h * w * SECONDS_PER_CELL
        if worst > 120.0:
            self.diags.append(warning(
                f"planning may take up to about {worst / 60:.0f} minutes: {moves} moves x "
                f"{self.n} candidates over a {w} x {h} grid", None,
                "use a larger cell size (--cell), fewer candidates (-n), or split the story; "
                "`padlc batch --timeout S` bounds a story's time"))

    def cost(self, poses: Poses) -> CellCosts | None:
        """The clearance-aware search's cell costs for ``poses`` (None: the paper's
        unit-cost search over the MIN cells)."""
        pc = self.config.plan
        if pc.correction == "paper":
            return None
        return self._costs.get(poses, lambda: cost_map(self.grid, poses, pc.cost_rot,
                                                       pc.cost_min))

    # positions ------------------------------------------------------------
    def place(self, pos: Position, body: Body, poses: Poses, offset: tuple[float, float],
              slot: _Slot | None = None) -> tuple[int, int] | None:
        """The cell of ``pos``; an absolute position's exact point is remembered in
        ``self.exact`` so that paths start and end exactly where the story says."""
        if isinstance(pos, RelativeTo) and self.story.scene is None:
            self.diags.append(error(f"'{pos.describe()}' needs a scene to resolve",
                                    pos.span, 'declare one: scene "village.toml".'))
            return None
        r = self._resolve(pos, poses.min, body.height)
        if isinstance(r, Diagnostic):
            self.diags.append(r)
            return None
        if r.warning and not any(d.span == pos.span and d.message == r.warning
                                 for d in self.diags):
            self.diags.append(warning(r.warning, pos.span, "the nearest free place in that "
                                      "direction is used; `padlc check` shows where"))
        x, _, z = r.point
        if slot is not None:
            cell = self._member_cell(slot, pos, (x, z), offset, poses)
            if cell == r.cell and offset == (0.0, 0.0) and isinstance(pos, Absolute):
                self.exact[r.cell] = (x, z)
            return cell
        if offset == (0.0, 0.0):
            if isinstance(pos, Absolute):
                self.exact[r.cell] = (x, z)
            return r.cell
        near = self.resolver.nearest(self.resolver.fits(poses.min), x + offset[0], z + offset[1])
        return near or r.cell

    def _resolve(self, pos: Position, min_pose: float, height: float
                 ) -> Resolved | Diagnostic:
        """:meth:`Resolver.resolve`, or what :meth:`_prefetch` already resolved."""
        try:
            known = self._resolved.get((pos, min_pose, height))
        except TypeError:                                 # pragma: no cover - unhashable
            known = None
        return known if known is not None else self.resolver.resolve(pos, min_pose, height)

    def formation(self, a: Action, name: str, here: tuple[int, int] | None
                  ) -> tuple[tuple[float, float], tuple[_Slot | None, _Slot | None]]:
        """A member's offset from its group's place and its slots in the formation at
        the initial place and at the target (no slots for a single subject)."""
        if len(a.subjects) == 1:
            return (0.0, 0.0), (None, None)
        body = self.story.character(name).body
        poses = poses_of(body, self.config, a.scale or 1.0)
        spacing = max(poses_of(self.story.character(n).body, self.config,
                               a.scale or 1.0).max for n in a.subjects)
        direction = self._travel(a, body, poses, here)
        k = a.subjects.index(name)
        return (formation_offset(a, name, spacing, direction),
                (_Slot((a.index, "from"), k, len(a.subjects), spacing, direction),
                 _Slot((a.index, "to"), k, len(a.subjects), spacing, direction)))

    def _member_cell(self, slot: _Slot, pos: Position, place: tuple[float, float],
                     offset: tuple[float, float], poses: Poses) -> tuple[int, int]:
        """A group member's cell.  The whole formation is laid out when its first
        member is placed: side by side across the direction of travel, each member
        at least ``slot.spacing`` from the others; where that does not fit (a member
        would stand more than half a spacing from its place), single file behind
        the leader along the direction of travel, with a warning."""
        if slot.key not in self.formations:
            self.formations[slot.key] = self._formation(slot, pos, place, poses)
        cells = self.formations[slot.key]
        return cells[min(slot.index, len(cells) - 1)]

    def _formation(self, slot: _Slot, pos: Position, place: tuple[float, float],
                   poses: Poses) -> list[tuple[int, int]]:
        g = self.grid
        n, sp = slot.size, slot.spacing
        dx, dz = slot.direction
        fit = self.resolver.fits(poses.min)
        xs = g.x0 + (np.arange(g.shape[1]) + 0.5) * g.cell
        zs = g.z0 + (np.arange(g.shape[0]) + 0.5) * g.cell
        reach = int(math.ceil(sp / g.cell)) + 1

        def layout(offsets: list[tuple[float, float]]
                   ) -> tuple[list[tuple[int, int]] | None, float]:
            free = fit.copy()
            cells: list[tuple[int, int]] = []
            worst = 0.0
            for ox, oz in offsets:
                want = (place[0] + ox, place[1] + oz)
                cell = self.resolver.nearest(free, *want)
                if cell is None:
                    return None, math.inf
                worst = max(worst, math.dist(g.to_world(*cell), want))
                cells.append(cell)
                tx, tz = g.to_world(*cell)          # nobody else within a spacing of it
                r, c = cell
                r0, c0 = max(r - reach, 0), max(c - reach, 0)
                sub = free[r0:r + reach + 1, c0:c + reach + 1]
                ddz = zs[r0:r + reach + 1][:, None] - tz
                ddx = xs[c0:c + reach + 1][None, :] - tx
                sub &= ddx * ddx + ddz * ddz >= (sp * 0.999) ** 2
            return cells, worst

        side = [((k - (n - 1) / 2) * sp * -dz, (k - (n - 1) / 2) * sp * dx) for k in range(n)]
        cells, worst = layout(side)
        if cells is None or worst > sp / 2:
            behind = [(-dx * k * sp, -dz * k * sp) for k in range(n)]
            alt, alt_worst = layout(behind)
            if alt is not None and alt_worst < worst:
                cells = alt
                self.diags.append(warning(
                    f"no room for the group side by side at ({place[0]:.1f}, {place[1]:.1f}): "
                    "its members line up one behind the other", pos.span,
                    "pick a more open place for the group"))
        if cells is None:
            here = self.resolver.nearest(fit, *place) or g.to_cell(*place)
            self.diags.append(warning("no free place for the group's members apart from one "
                                      "another: they overlap", pos.span,
                                      "pick a more open place for the group"))
            cells = [here] * n
        return cells

    def _travel(self, a: Action, body: Body, poses: Poses, here: tuple[int, int] | None
                ) -> tuple[float, float]:
        """Unit (dx, dz) of a group's travel, from its initial place to its target;
        (1, 0) when it has none (an in-place action) or they cannot be resolved."""
        pts: list[tuple[float, float]] = []
        for pos in (a.initial, a.target):
            if pos is None:
                return (1.0, 0.0)
            if isinstance(pos, Here):
                if here is None:
                    return (1.0, 0.0)
                pts.append(self.grid.to_world(*here))
                continue
            if isinstance(pos, RelativeTo) and self.story.scene is None:
                return (1.0, 0.0)
            r = self.resolver.resolve(pos, poses.min, body.height)
            if isinstance(r, Diagnostic):
                return (1.0, 0.0)
            pts.append((r.point[0], r.point[2]))
        dx, dz = pts[1][0] - pts[0][0], pts[1][1] - pts[0][1]
        n = math.hypot(dx, dz)
        return (dx / n, dz / n) if n > 0 else (1.0, 0.0)

    # one statement ----------------------------------------------------------
    def statement(self, a: Action, name: str, here: tuple[int, int] | None
                  ) -> tuple[int, int] | None:
        body = self.story.character(name).body
        poses = poses_of(body, self.config, a.scale or 1.0)
        offset, slots = self.formation(a, name, here)
        if isinstance(a.initial, Here):
            start = here
        else:
            start = self.place(a.initial, body, poses, offset, slots[0])
        if start is None:
            return None
        start_pt = self.exact.get(start)
        if a.target is None:
            end = a.end if a.end is not None else \
                a.start + max(int(round(self.config.plan.idle_seconds * self.story.fps)), 1) - 1
            if not self._end_in_limits(a, end):
                return None
            pt = self._ends(self.grid.cells_to_world(np.array([start])), start_pt, None)
            self.plans.append(StatementPlan(a, name, start, None, (), None, pt, a.start, end))
            return start
        goal = self.place(a.target, body, poses, offset, slots[1])
        if goal is None:
            return None
        chosen, cands = self.route(a, name, start, goal, poses)
        poly = chosen.polyline if chosen is not None else self.grid.cells_to_world(
            np.array([start]))
        reached = chosen is not None and chosen.reached
        poly = self._ends(poly, start_pt, self.exact.get(goal) if reached else None)
        end = a.end if a.end is not None else self._natural_end(a, body, chosen)
        if not self._end_in_limits(a, end):
            return None
        self._check_speed(a, name, body, chosen, end)
        self.plans.append(StatementPlan(a, name, start, goal, tuple(cands), chosen, poly,
                                        a.start, end))
        if chosen is None:
            return start
        last = chosen.cells[-1]
        return (int(last[0]), int(last[1]))

    @staticmethod
    def _ends(poly: Points2, start: tuple[float, float] | None,
              goal: tuple[float, float] | None) -> Points2:
        """Replace cell centres at the ends by the story's exact absolute points
        (they lie in the same cells, so clearance holds to within half a cell)."""
        poly = np.array(poly, np.float64, copy=True)
        if start is not None:
            poly[0] = start
        if goal is not None:
            if len(poly) > 1:
                poly[-1] = goal
            elif tuple(poly[0]) != tuple(goal):     # start and target in one cell
                poly = np.vstack([poly, np.array(goal, np.float64)])
        return poly

    def route(self, a: Action, name: str, start: tuple[int, int], goal: tuple[int, int],
              poses: Poses, free: Mask | None = None
              ) -> tuple[Candidate | None, list[Candidate]]:
        """The chosen candidate and all of them, over the cells of ``free`` (default:
        where the MIN pose fits)."""
        g = self.grid
        free = self.resolver.fits(poses.min) if free is None else free
        spread = int(round(self.config.plan.spread * poses.max / 2 / g.cell))
        cost = self.cost(poses)
        paths = self.prefetch.take(free, start, goal, self.n, self.config.plan.connectivity,
                                   spread, cost) if self.prefetch is not None else None
        if paths is None:
            paths = multi_path(free, start, goal, self.n, self.config.plan.connectivity,
                               self.searcher, spread, cost)
        toward = goal
        if not paths:
            # No route at all: head for the reachable cell nearest the goal.
            from scipy import ndimage
            mask = free.copy()
            mask[start] = True
            labels, _ = ndimage.label(mask)
            comp = labels == labels[start]
            gx, gz = g.to_world(*goal)
            near = self.resolver.nearest(comp, gx, gz)
            if near is not None and near != start:
                toward = near
                paths = multi_path(free, start, near, self.n, self.config.plan.connectivity,
                                   self.searcher, spread, cost)
        # "reached" is about the statement's goal: a path to the nearest reachable
        # cell is a partial path, whatever its correction says about its own end.
        cands = [self._candidate(i, p, goal, poses, toward == goal)
                 for i, p in enumerate(paths, 1)]
        if cands and toward == goal and not any(c.reached for c in cands) and cost is not None:
            cands += self._roomy_candidates(start, goal, poses, len(cands), spread)
        if not cands:
            self.diags.append(warning(f"'{name}' cannot move from its place toward the target "
                                      "at all: it stays where it is", a.target.span
                                      if a.target else a.span))
            return None, []
        best = select(cands, self.rng, self.config.plan.max_detour,
                      shorter_on_ties=self.config.plan.correction != "paper")
        if not best.reached:
            gx, gz = g.to_world(*goal)
            why = "no free route reaches it" if toward != goal else \
                "the way is too narrow for the character to turn"
            if toward == goal and best.cut is not None:
                why = self.describe_cut(best.cut)
            self.diags.append(warning(
                f"'{name}' cannot reach the target of this {a.action} ({why}); it stops "
                f"{best.goal_distance:.1f} units short", a.target.span if a.target else a.span,
                f"the target is at ({gx:.1f}, {gz:.1f}); pick a more open place"))
        return best, cands

    def _roomy_candidates(self, start: tuple[int, int], goal: tuple[int, int], poses: Poses,
                          after: int, spread: int) -> list[Candidate]:
        """Candidates over the cells where the rotation pose fits (and the MIN cells
        within a rotation pose of the start and goal, to leave and arrive), for
        when every cheaper route had to turn where it could not: a path that can
        turn anywhere reaches the goal whenever the roomy cells connect."""
        g = self.grid
        # (a detour plans on a grid of its own: its clearance counts other bodies)
        fits = self.resolver.fits if self.grid is self.resolver.grid else self.grid.fits
        fit_rot = fits(poses.rot)
        near = np.zeros(g.shape, bool)
        k = int(math.ceil(poses.rot / g.cell)) + 1
        h, w = g.shape
        for r, c in (start, goal):
            r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
            rr, cc = np.ogrid[r0:r1, c0:c1]
            near[r0:r1, c0:c1] |= (rr - r) ** 2 + (cc - c) ** 2 <= k * k
        roomy = fit_rot | (near & fits(poses.min))
        paths = multi_path(roomy, start, goal, self.n, self.config.plan.connectivity,
                           self.searcher, spread, self.cost(poses))
        return [self._candidate(after + i, p, goal, poses, True)
                for i, p in enumerate(paths, 1)]

    def describe_cut(self, cut: Cut) -> str:
        """Where a path was cut, in words: the place, what is on either side, the
        width there against the width turning needs."""
        names = self.objects_near(cut.cell, cut.need)
        beside = (f" between '{names[0]}' and '{names[1]}'" if len(names) > 1 else
                  f" beside '{names[0]}'" if names else "")
        return (f"it would have to turn at ({cut.point[0]:.1f}, {cut.point[1]:.1f}){beside}, "
                f"where the way is {cut.width:.1f} units wide and turning needs "
                f"{cut.need:.1f}")

    def objects_near(self, cell: tuple[int, int], radius: float) -> list[str]:
        """Names of the (up to two) obstacles nearest ``cell`` within ``radius``."""
        g = self.grid
        k = int(math.ceil(radius / g.cell)) + 1
        r0, c0 = max(cell[0] - k, 0), max(cell[1] - k, 0)
        win = g.owner[r0:cell[0] + k + 1, c0:cell[1] + k + 1]
        rows, cols = np.nonzero(win >= 0)
        if len(rows) == 0:
            return []
        d = (rows + r0 - cell[0]) ** 2 + (cols + c0 - cell[1]) ** 2
        out: list[str] = []
        for j in np.argsort(d, kind="stable"):
            o = int(win[rows[j], cols[j]])
            name = self.scene.objects[o].name if 0 <= o < len(self.scene.objects) else None
            if name is not None and name not in out:
                out.append(name)
                if len(out) == 2:
                    break
        return out

    def _candidate(self, index: int, raw: Cells, goal: tuple[int, int],
                   poses: Poses, to_goal: bool) -> Candidate:
        if self.config.plan.correction != "paper":
            return self._candidate_clearance(index, raw, goal, poses, to_goal)
        g = self.grid
        cor = correct(raw, g, poses, self.config.plan.shift_steps)
        if self.config.plan.simplify:
            poly = straighten(cor.cells, g, poses)
        else:
            poly = g.cells_to_world(cor.cells)
        seg = np.diff(poly, axis=0)
        length = float(np.hypot(seg[:, 0], seg[:, 1]).sum()) if len(seg) else 0.0
        end = cor.cells[-1]
        gx, gz = g.to_world(*goal)
        ex, ez = g.to_world(int(end[0]), int(end[1]))
        return Candidate(index, cor.cells, poly, max(len(poly) - 2, 0), len(cor.jump),
                         cor.reached and to_goal, length, _line_clearance(g, poly), len(raw) - 1,
                         math.hypot(gx - ex, gz - ez))

    def _candidate_clearance(self, index: int, raw: Cells, goal: tuple[int, int],
                             poses: Poses, to_goal: bool) -> Candidate:
        """The clearance rule: straighten the raw path, then make every turn one the
        rotation pose fits (:func:`check_turns`)."""
        g = self.grid
        pc = self.config.plan
        poly = straighten(raw, g, poses) if pc.simplify else g.cells_to_world(raw)
        poly, fixed, cut = check_turns(poly, g, poses, pc.shift_steps)
        cells = polyline_cells(g, poly)
        seg = np.diff(poly, axis=0)
        length = float(np.hypot(seg[:, 0], seg[:, 1]).sum()) if len(seg) else 0.0
        gx, gz = g.to_world(*goal)
        ex, ez = float(poly[-1, 0]), float(poly[-1, 1])
        reached = cut is None and to_goal
        if reached:                      # the last point is the goal's cell centre
            cells[-1] = goal
        return Candidate(index, cells, poly, max(len(poly) - 2, 0), fixed, reached, length,
                         _line_clearance(g, poly), len(raw) - 1, math.hypot(gx - ex, gz - ez),
                         cut)

    def _end_in_limits(self, a: Action, end: int) -> bool:
        """A statement without an end frame ends when its path is done; that frame
        must stay within the frame limit too."""
        lim = self.config.limits.max_frame
        if end <= lim:
            return True
        self.diags.append(error(
            f"this {a.action} would end at frame {end}, beyond the limit of {lim} frames",
            a.time_span, f"give it an end frame of at most {lim}: {a.start}-{lim}"))
        return False

    def _nominal_speed(self, a: Action, body: Body) -> float:
        pc = self.config.plan
        return (pc.run_speed if a.action in RUNS else pc.walk_speed) * body.height

    def _natural_end(self, a: Action, body: Body, chosen: Candidate | None) -> int:
        length = chosen.length if chosen else 0.0
        pc = self.config.plan
        accel = (pc.run_accel if a.action in RUNS else pc.accel) * body.height
        seconds = (natural_seconds(length, self._nominal_speed(a, body), accel, 2)
                   if pc.timing == "natural" else
                   length / self._nominal_speed(a, body))
        frames = max(int(math.ceil(seconds * self.story.fps)), 1)
        return a.start + frames - 1

    def _check_speed(self, a: Action, name: str, body: Body, chosen: Candidate | None,
                     end: int) -> None:
        if chosen is None or chosen.length == 0:
            return
        seconds = (end - a.start + 1) / self.story.fps
        need = chosen.length / seconds
        nominal = self._nominal_speed(a, body)
        factor = self.config.plan.max_speed_factor
        if need > factor * nominal:
            frames = int(math.ceil(chosen.length / nominal * self.story.fps))
            pace = (f"a {a.action} is about" if a.action in ("walk", "run") else
                    f"padlc judges a {a.action} at walking pace,")
            run_ok = (a.action != "run" and
                      need <= factor * self.config.plan.run_speed * body.height)
            self.diags.append(warning(
                f"'{name}' must {a.action} at {need:.0f} units/s ({need / body.height:.1f} "
                f"heights/s) to cover {chosen.length:.0f} units in {end - a.start + 1} "
                f"frame{'s' if end > a.start else ''}",
                a.time_span, f"{pace} {nominal:.0f} units/s: give it about {frames} frames"
                + (", or make it a run" if run_ok else "")))

    def _check_natural(self, sp: StatementPlan, body: Body, timing: Timing,
                       slowest: float, fastest: float, lateral: float, arrive: float) -> None:
        """Warn of a window shorter than the statement needs within its natural limits
        (``timing.natural``), naming what gives: its cruise past the fastest natural
        pace (``arrive``: the speed it comes in at, from which it may slow), its corners
        past their lateral acceleration (relaxed so that the rest need not go faster),
        or every acceleration (ramps and corners) where even that was short.  A
        statement past ``max_speed_factor`` times its pace has :meth:`_check_speed`'s
        warning instead (the same test, on the same length)."""
        a, fps = sp.action, self.story.fps
        window = sp.end_frame - sp.start_frame + 1
        if timing.natural * fps <= (window - 1) * (1 + 1e-9):
            return
        length = sp.chosen.length if sp.chosen is not None and sp.chosen.length > 0 else \
            float(np.hypot(*np.diff(timing.knots, axis=0).T).sum())
        if length / (window / fps) > self.config.plan.max_speed_factor \
                * self._nominal_speed(a, body):
            return                  # (too fast to animate: _check_speed's warning)
        h = body.height
        what = []
        if timing.top > max(fastest, arrive) * (1 + 1e-6):
            what.append(f"{timing.top / h:.1f} heights/s, past a natural {a.action}'s "
                        f"{slowest / h:.1f}-{fastest / h:.1f}")
        if timing.relax != 1.0:
            what.append("corners at full speed" if timing.relax == 0.0 else
                        f"corners at {timing.relax:.2g}x a natural {a.action}'s sideways "
                        f"acceleration ({lateral / h:g} heights/s²)")
        if timing.squeeze > 1.05:
            what.append(f"starts, stops and turns at {timing.squeeze:.2g}x a natural "
                        f"{a.action}'s accelerations")
        if not what:
            what.append("faster than its natural limits")
        frames = int(math.ceil(timing.natural * fps - 1e-9)) + 1
        message = (f"'{sp.subject}' cannot {a.action} naturally in {window} frames: "
                   + "; ".join(what))
        if not any(d.span == a.time_span and d.message == message for d in self.diags):
            self.diags.append(warning(message, a.time_span,
                                      f"a natural {a.action} takes about {frames} frames "
                                      "over this path"))

    # whole story ------------------------------------------------------------
    def run(self) -> Plan:
        self.prefetch = self._prefetch()
        done = False
        try:
            for ch in self.story.characters:
                here: tuple[int, int] | None = None
                for a in self.story.timeline(ch.name):
                    here = self.statement(a, ch.name, here)
            done = True
        finally:
            if self.prefetch is not None:       # (a time limit does not wait for the worker)
                self.prefetch.close(wait=done)
            self.prefetch = None
            self._resolved.clear()
        if self.config.plan.crowd == "spacetime":
            self._formations()
        doc = self.document()
        if any(d.severity == "error" for d in self.diags):
            raise PlanError(sorted(self.diags, key=_pos))
        return Plan(self.story, self.scene, self.grid, tuple(self.plans), doc,
                    tuple(self.story.warnings) + tuple(sorted(self.diags, key=_pos)),
                    self.config, self.conflicts, self.closest)

    def _prefetch(self) -> Prefetch | None:
        """The first searches of the statements whose start and target are known
        before any is planned (one subject, its own initial place, both places
        resolved), in planning order, for :class:`Prefetch` to run ahead.  A
        statement whose places come out otherwise when it is planned simply
        searches then: the plan is the same either way."""
        tasks: list[tuple[object, ...]] = []
        conn = self.config.plan.connectivity
        for ch in self.story.characters:
            for a in self.story.timeline(ch.name):
                if a.target is None or len(a.subjects) != 1 or isinstance(a.initial, Here):
                    continue
                if self.story.scene is None and any(isinstance(p, RelativeTo)
                                                    for p in (a.initial, a.target)):
                    continue
                body = self.story.character(ch.name).body
                poses = poses_of(body, self.config, a.scale or 1.0)
                cells = []
                for pos in (a.initial, a.target):
                    r = self._resolve(pos, poses.min, body.height)
                    if isinstance(r, Diagnostic):
                        break
                    try:
                        self._resolved[(pos, poses.min, body.height)] = r
                    except TypeError:                     # pragma: no cover - unhashable
                        pass
                    cells.append(r.cell)
                if len(cells) < 2:
                    continue
                spread = int(round(self.config.plan.spread * poses.max / 2 / self.grid.cell))
                tasks.append((self.resolver.fits(poses.min), cells[0], cells[1], self.n, conn,
                              spread, self.cost(poses)))
        return Prefetch(tasks, self.grid.shape, self.searcher) if len(tasks) >= 2 else None

    def _formations(self) -> None:
        """Group members follow their leader's route side by side
        (:mod:`padlc.plan.formation`) where there is room."""
        from .formation import follow

        for a in self.story.actions:
            n = len(a.subjects)
            if n < 2 or a.target is None:
                continue
            sps = {sp.subject: (i, sp) for i, sp in enumerate(self.plans) if sp.action is a}
            lead_name = a.subjects[(n - 1) // 2]
            if lead_name not in sps:
                continue
            lead = sps[lead_name][1]
            if lead.chosen is None or not lead.chosen.reached or len(lead.polyline) < 3:
                continue
            spacing = max(poses_of(self.story.character(m).body, self.config,
                                   a.scale or 1.0).max for m in a.subjects)
            lead_k = a.subjects.index(lead_name)
            for name, (i, sp) in sps.items():
                if name == lead_name or sp.chosen is None or not sp.chosen.reached:
                    continue
                poses = poses_of(self.story.character(name).body, self.config, a.scale or 1.0)
                side = (a.subjects.index(name) - lead_k) * spacing
                for offset in (side, 0.0):       # beside the leader, else behind it
                    route = follow(lead.polyline, tuple(sp.polyline[0]), tuple(sp.polyline[-1]),
                                   offset, self.grid, poses, self.config.plan.shift_steps)
                    if route is not None:
                        break
                if route is None:
                    continue
                self.plans[i] = replace(sp, polyline=route)
                if offset == 0.0:
                    self.diags.append(warning(
                        f"no room for the group side by side along its way: '{name}' follows "
                        f"'{lead_name}' in single file", a.span,
                        "give the group a more open way, or fewer members"))

    def document(self) -> pcal.Document:
        names = [c.name for c in self.story.characters if self.story.timeline(c.name)]
        ids = {n: i for i, n in enumerate(names, 1)}
        subjects = tuple(pcal.Subject(ids[n], n, self.story.character(n).body) for n in names)
        order = sorted(self.plans, key=lambda p: (ids[p.subject], p.start_frame))
        moving_in = False                   # the subject arrives at this plan still moving
        turn_in = 0.0                       # ... round this many degrees
        arrive = 0.0                        # ... at this speed (units/s)
        got: list[tuple[pcal.Path, ...]] = []
        flags: list[Flags] = []
        for k, sp in enumerate(order):
            before = order[k - 1] if k else None
            after = order[k + 1] if k + 1 < len(order) else None
            if before is None or before.subject != sp.subject \
                    or before.end_frame + 1 != sp.start_frame:
                moving_in = False
            turn_out = _turn(sp.polyline, after.polyline) if after is not None \
                and len(after.polyline) > 1 else 0.0
            goes_on = (after is not None and after.subject == sp.subject
                       and after.start_frame == sp.end_frame + 1 and len(after.polyline) > 1
                       and turn_out <= self.config.plan.carry_turn)
            flags.append((moving_in, goes_on, turn_in if moving_in else 0.0,
                          turn_out if goes_on else 0.0, arrive if moving_in else 0.0))
            paths, moving_in = self._paths(sp, ids[sp.subject], *flags[-1])
            turn_in = turn_out
            arrive = _end_speed(paths, self.story.fps)
            got.append(tuple(paths))
        if self.config.plan.crowd == "spacetime" and len(names) > 1:
            got = self._crowd(order, got, flags, ids)
        return pcal.Document(self.story.fps, subjects, tuple(p for ps in got for p in ps),
                             self.story.source.name, self.seed,
                             options=pcal.options_of(self.config))

    # space-time -------------------------------------------------------------------
    def _track(self, k: int, sp: StatementPlan, paths: tuple[pcal.Path, ...],
               moving_in: bool) -> crowd.Track:
        body = self.story.character(sp.subject).body
        scale = sp.action.scale or 1.0
        pc = self.config.plan
        run = sp.action.action in RUNS
        lo, hi = ((pc.run_speed_min, pc.run_speed_max) if run else
                  (pc.walk_speed_min, pc.walk_speed_max))
        frames = [f for p in paths for f in (p.start_frame, p.end_frame)] or [sp.start_frame]
        return crowd.Track(k, sp.subject, sp.action.index,
                           poses_of(body, self.config, scale).min / 2, body.height * scale,
                           paths, min(frames), max(frames),
                           (lo * body.height, hi * body.height),
                           (pc.run_accel if run else pc.accel) * body.height, not moving_in,
                           poses_of(body, self.config).min / 2)

    def _crowd(self, order: list[StatementPlan], got: list[tuple[pcal.Path, ...]],
               flags: list[Flags], ids: dict[str, int]
               ) -> list[tuple[pcal.Path, ...]]:
        """Every subject keeps clear of every other (:mod:`padlc.plan.crowd`)."""
        pc = self.config.plan
        tracks = [self._track(k, sp, ps, flags[k][0])
                  for k, (sp, ps) in enumerate(zip(order, got, strict=True)) if ps]
        frames = max((t.end_frame for t in tracks), default=-1) + 1

        def reroute(t: crowd.Track, discs: Floats
                    ) -> tuple[Points2, tuple[pcal.Path, ...]] | None:
            k = t.key
            moving_in, goes_on = flags[k][0], flags[k][1]
            return self._reroute(order[k], ids[t.subject], flags[k], discs,
                                 order[k - 1].polyline if moving_in else None,
                                 order[k + 1].polyline if goes_on else None)

        opts = crowd.Options(pc.crowd_margin, weights=crowd.Weights(
            c_stop=pc.crowd_stop_cost, c_slow=pc.crowd_slow_cost, w_dev=pc.crowd_delay_cost))
        def chord(t: crowd.Track, p: Points2, q: Points2) -> bool:
            return segment_ok(self.grid, p, q, t.radius + self.grid.cell / 2)

        res = crowd.solve(tracks, frames, self.story.fps, opts, reroute, chord)
        out = list(got)
        for k, paths in res.paths.items():
            out[k] = paths
        for k, poly in res.routes.items():
            old = order[k]
            i = next(j for j, p in enumerate(self.plans) if p is old)
            self.plans[i] = replace(old, polyline=poly)
        self.conflicts = res.conflicts
        self.closest = res.closest
        for c in res.conflicts:
            if c.how != "unsolved":
                continue
            sp = order[c.key] if c.key >= 0 else None
            span = sp.action.span if sp is not None else None
            if c.at:
                verb = "starts" if c.at == "start" else "ends"
                self.diags.append(warning(
                    f"'{c.subject}' {verb} {c.closest:.1f} units from '{c.other}' (their "
                    f"bodies need {c.need:.1f}) at frame "
                    f"{c.frames[0] if c.at == 'start' else c.frames[1]} near "
                    f"({c.place[0]:.1f}, {c.place[1]:.1f}): they overlap there whatever the "
                    "timing", span, f"move the place where '{c.subject}' {verb[:-1]}s, or "
                    f"'{c.other}''s, apart by at least {c.need:.1f} units"))
                continue
            self.diags.append(warning(
                f"'{c.subject}' and '{c.other}' come within {c.closest:.1f} units of each "
                f"other (their bodies need {c.need:.1f}) at frames {c.frames[0]}-{c.frames[1]} "
                f"near ({c.place[0]:.1f}, {c.place[1]:.1f}): no wait, change of speed or "
                "detour inside their frame windows keeps them apart", span,
                "give one of them more frames, another route or another time"))
        return out

    def _reroute(self, sp: StatementPlan, sid: int, flags: Flags, discs: Floats,
                 before: Points2 | None = None, after: Points2 | None = None
                 ) -> tuple[Points2, tuple[pcal.Path, ...]] | None:
        """``sp`` routed again with the discs ``(n, 3)`` (x, z, radius: the other
        body's and this one's together) as obstacles: a detour around the bodies
        in its way, corrected and timed as any route (on a grid whose clearance
        counts the discs); None when no detour reaches the goal.  ``before``,
        ``after``: the polylines of the statements it runs on from and into (the
        junctions' turns are taken again against the detour's ends)."""
        if sp.goal is None or not len(discs):
            return None
        body = self.story.character(sp.subject).body
        poses = poses_of(body, self.config, sp.action.scale or 1.0)
        g = self.grid
        clear = np.array(g.clearance, copy=True)
        xs = g.x0 + (np.arange(g.shape[1]) + 0.5) * g.cell
        zs = g.z0 + (np.arange(g.shape[0]) + 0.5) * g.cell
        reach = poses.max + g.cell
        for x, z, r in discs:
            c0, c1 = np.searchsorted(xs, [x - r - reach, x + r + reach])
            r0, r1 = np.searchsorted(zs, [z - r - reach, z + r + reach])
            d = np.hypot(xs[None, c0:c1] - x, zs[r0:r1, None] - z)
            # the disc as an obstacle of radius r - MIN/2, measured as cells are
            np.minimum(clear[r0:r1, c0:c1], d - r + poses.min / 2 + g.cell / 2,
                       out=clear[r0:r1, c0:c1])
        for cell in (sp.start, sp.goal):        # never block where it starts and ends
            clear[cell] = max(clear[cell], g.clearance[cell])
        detour = replace(g, clearance=clear.astype(g.clearance.dtype))
        saved = (self.grid, self._costs, len(self.diags))
        self.grid, self._costs = detour, GridCache(self.config.limits.mask_cache_bytes)
        try:
            free = detour.fits(poses.min) & self.resolver.fits(poses.min)
            free[sp.start] = free[sp.goal] = True
            chosen, cands = self.route(sp.action, sp.subject, sp.start, sp.goal, poses, free)
            if chosen is None or not chosen.reached:
                return None
            poly = self._ends(chosen.polyline, self.exact.get(sp.start),
                              self.exact.get(sp.goal))
            new = replace(sp, candidates=tuple(cands), chosen=chosen, polyline=poly)
            turns = (_turn(before, poly) if before is not None else flags[2],
                     _turn(poly, after) if after is not None else flags[3])
            paths, _ = self._paths(new, sid, flags[0], flags[1], *turns, flags[4])
        finally:
            self.grid, self._costs = saved[0], saved[1]
            del self.diags[saved[2]:]
        return (poly, tuple(paths)) if paths else None

    def _paths(self, sp: StatementPlan, sid: int, moving_in: bool = False,
               goes_on: bool = False, turn_in: float = 0.0, turn_out: float = 0.0,
               arrive: float = 0.0) -> tuple[list[pcal.Path], bool]:
        """The PCAL paths of one statement, and whether the subject is still moving
        at its end.  ``moving_in``: it arrives moving from the statement before, at
        ``arrive`` units/s (0: unknown), and changes speed from there at its ramps'
        acceleration; ``goes_on``: a moving statement follows on the next frame;
        ``turn_in``, ``turn_out``: degrees the way turns there."""
        a = sp.action
        params = _params(a)
        poly = sp.polyline
        if len(poly) == 1:
            pt = self._point3(poly[0])
            return [pcal.Path(sid, pt, pt, sp.start_frame, sp.end_frame, a.action, params)], False
        body = self.story.character(sp.subject).body
        pc = self.config.plan
        pace = (pc.run_speed_max if a.action in RUNS else pc.walk_speed_max) * body.height
        seconds = max(sp.end_frame - sp.start_frame, 1) / self.story.fps
        need = float(np.hypot(*np.diff(poly, axis=0).T).sum()) / seconds
        sharp = corners = None
        if pc.timing == "natural" and pc.corner_radius > 0 and need <= pace:
            # (a statement already faster than the fastest pace cannot slow at corners)
            need = poses_of(body, self.config, a.scale or 1.0).min / 2 + self.grid.cell / 2
            radius = pc.run_corner_radius if a.action in RUNS else pc.corner_radius
            rounded = fillet(poly, radius * body.height * (a.scale or 1.0),
                             self._fits_min(body, a.scale or 1.0), 0.0,
                             lambda p, q: segment_ok(self.grid, p, q, need))
            corners = sharp_corners(poly, rounded)      # (the arcs are walked through)
            if pc.corner_jump_seconds > 0:             # (off by default)
                sharp = corners
            poly = rounded
        elif pc.timing == "natural" and need <= pace and pc.corner_jump_seconds > 0:
            sharp = sharp_corners(poly, poly)          # no rounding asked: every corner
        tol = pc.drape_tolerance * body.height
        draped = drape(self.grid, poly, tol)
        timing = None
        if pc.timing == "natural":
            lo, hi = ((pc.run_speed_min, pc.run_speed_max) if a.action in RUNS else
                      (pc.walk_speed_min, pc.walk_speed_max))
            lateral = (pc.run_turn_accel if a.action in RUNS else pc.turn_accel) * body.height
            v_in, v_out = (_junction(t, lateral, pc.junction_seconds)
                           for t in (turn_in, turn_out))
            for line in (draped, poly) if len(draped) > len(poly) else (poly,):
                timing = natural_timing(line, sp.start_frame, sp.end_frame, self.story.fps,
                                        (lo * body.height, hi * body.height),
                                        (pc.run_accel if a.action in RUNS else pc.accel)
                                        * body.height, not moving_in, not goes_on,
                                        pc.knot_tolerance * body.height, lateral, sharp,
                                        pc.corner_jump_seconds, v_in, v_out,
                                        pc.turn_relax_max, corners,
                                        np.array([self._point3(p)[1] for p in line]),
                                        arrive if moving_in and arrive > 0 else None)
                if timing is not None:
                    break
        if timing is not None:
            self._check_natural(sp, body, timing, lo * body.height, hi * body.height,
                                lateral, arrive if moving_in else 0.0)
            # (heights linear along the line between its vertices: the draped ones follow
            # the ground)
            pts = [(_round(float(p[0])), _round(float(y)), _round(float(p[1])))
                   for p, y in zip(timing.knots, timing.heights, strict=True)]
            f = timing.frames
            out = [pcal.Path(sid, pts[k], pts[k + 1], int(f[k]),
                             int(f[k + 1]) - (1 if k + 2 < len(pts) else 0), a.action, params)
                   for k in range(len(pts) - 1)]
            if timing.arrive < sp.end_frame:           # early: wait, standing, until the end
                out.append(pcal.Path(sid, pts[-1], pts[-1], timing.arrive + 1, sp.end_frame,
                                     WAIT_ACTION, params))
            return out, not timing.eased_out
        try:
            frames = spread_frames(poly, sp.start_frame, sp.end_frame)
        except FrameError as exc:
            self.diags.append(error(str(exc), a.time_span, "give the statement more frames"))
            return [], False
        if len(draped) > len(poly):
            try:                        # the runs follow the ground when the frames allow
                frames = spread_frames(draped, sp.start_frame, sp.end_frame)
                poly = draped
            except FrameError:
                pass
        pts = [self._point3(p) for p in poly]
        return [pcal.Path(sid, pts[k], pts[k + 1], f0, f1, a.action, params)
                for k, (f0, f1) in enumerate(frames)], goes_on

    def _fits_min(self, body: Body, scale: float) -> Callable[[Points2], Bools]:
        """Whether points (n, 2) hold the statement's MIN pose (a rounded corner
        must: it cuts the inside of the turn)."""
        g = self.grid
        need = poses_of(body, self.config, scale).min / 2 + g.cell / 2
        h, w = g.shape

        def fits(pts: Points2) -> Bools:
            cols = np.floor((pts[:, 0] - g.x0) / g.cell).astype(np.int64)
            rows = np.floor((pts[:, 1] - g.z0) / g.cell).astype(np.int64)
            inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
            ok = np.zeros(len(pts), bool)
            ok[inside] = g.clearance[rows[inside], cols[inside]] >= need
            return ok

        return fits

    def _point3(self, xz: Floats) -> tuple[float, float, float]:
        x, z = float(xz[0]), float(xz[1])
        return (_round(x), _round(self.grid.ground_at(x, z)), _round(z))


@dataclass(frozen=True, slots=True)
class _Slot:
    """A group member's place in its formation: ``key`` (statement, "from"/"to"),
    its index in the group and the group's size, the spacing (the group's largest MAX pose) and the
    unit direction of travel."""

    key: tuple[int, str]
    index: int
    size: int
    spacing: float
    direction: tuple[float, float]


def formation_offset(a: Action, name: str, spacing: float,
                     direction: tuple[float, float] | None = None) -> tuple[float, float]:
    """Where a group member stands relative to the group's place: side by side,
    ``spacing`` (the MAX pose) apart, across the direction of travel
    (``direction``, unit (dx, dz); by default from an absolute initial place to an
    absolute target, else along x)."""
    n = len(a.subjects)
    if n == 1:
        return (0.0, 0.0)
    k = a.subjects.index(name)
    side = (k - (n - 1) / 2) * spacing
    dx, dz = 1.0, 0.0
    if direction is not None:
        return (side * -direction[1], side * direction[0])
    if isinstance(a.target, Absolute) and isinstance(a.initial, Absolute):
        vx = a.target.point[0] - a.initial.point[0]
        vz = a.target.point[2] - a.initial.point[2]
        norm = math.hypot(vx, vz)
        if norm > 0:
            dx, dz = -vz / norm, vx / norm
    return (side * dx, side * dz)


def drape(g: Grid, poly: Points2, tol: float) -> Points2:
    """``poly`` with points added where the ground along a straight run leaves the
    straight line between its ends' ground heights by more than ``tol`` (a valley
    crossed, a hill climbed), so that PCAL's linear heights follow the ground:
    each run is split at its worst cell centre until none is off by more."""
    from .correct import segment_cells

    h, w = g.shape

    def ground(p: Floats) -> float:
        r, c = g.to_cell(float(p[0]), float(p[1]))
        if not g.inside(r, c):
            return float(g.ground[min(max(r, 0), h - 1), min(max(c, 0), w - 1)])
        return g.ground_at(float(p[0]), float(p[1]))

    out = [poly[0]]
    for a, b in zip(poly[:-1], poly[1:], strict=True):
        stack = [(a, b)]
        pieces: list[Floats] = []
        while stack:
            p, q = stack.pop()
            rows, cols = segment_cells(g, p, q)
            ok = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
            rows, cols = rows[ok], cols[ok]
            if len(rows) < 3:
                pieces.append(q)
                continue
            centres = g.cells_to_world(np.stack([rows, cols], axis=1))
            d = q - p
            L2 = float(d @ d)
            t = np.clip(((centres - p) @ d) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(rows))
            line = ground(p) + t * (ground(q) - ground(p))
            off = np.abs(g.ground[rows, cols] - line)
            # split only a cell or more inside the run: a point by an end would
            # split the same run again and again
            L = math.sqrt(L2)
            inner = (t * L >= g.cell) & ((1.0 - t) * L >= g.cell)
            off = np.where(inner, off, 0.0)
            k = int(np.argmax(off))
            if off[k] <= tol:
                pieces.append(q)
                continue
            m = p + t[k] * d                    # on the run: the xz path is unchanged
            stack.append((m, q))
            stack.append((p, m))
        out.extend(pieces)
    return np.array(out, np.float64)


def _line_clearance(g: Grid, poly: Points2) -> float:
    """Smallest clearance of the cells the polyline itself passes through."""
    h, w = g.shape
    if len(poly) == 1:
        r, c = g.to_cell(float(poly[0, 0]), float(poly[0, 1]))
        return float(g.clearance[min(max(r, 0), h - 1), min(max(c, 0), w - 1)])
    return line_clearance(g, poly)


def _junction(turn: float, lateral: float, seconds: float) -> float | None:
    """The speed limit (units/s) where a walk turns ``turn`` degrees into the next
    statement: its velocity changes by ``2 v sin(turn / 2)`` there, kept within what
    ``lateral`` (units/s²) gives in ``seconds``; None: no limit."""
    half = math.sin(math.radians(turn) / 2)
    if seconds <= 0 or lateral <= 0 or half < 1e-6:
        return None
    return lateral * seconds / (2 * half)


def _end_speed(paths: list[pcal.Path], fps: float) -> float:
    """Units/s the last of ``paths`` (PCAL's straight runs at constant speed) walks:
    the speed a statement ends at (0 where it stands or waits)."""
    if not paths:
        return 0.0
    p = paths[-1]
    frames = p.end_frame - p.start_frame
    if frames <= 0:
        return 0.0
    # (horizontal, as the timing's arc lengths: a draped run's height left out)
    return math.hypot(p.end[0] - p.start[0], p.end[2] - p.start[2]) / frames * fps


def _turn(before: Points2, after: Points2) -> float:
    """Degrees the way turns from the end of ``before (k, 2)`` into the start of
    ``after (m, 2)`` (0 where either has no length there)."""
    u, v = before[-1] - before[-2] if len(before) > 1 else None, after[1] - after[0]
    if u is None or not np.any(u) or not np.any(v):
        return 0.0
    c = float(np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v)))
    return math.degrees(math.acos(min(max(c, -1.0), 1.0)))


def _round(v: float) -> float:
    # a fixed precision keeps PCAL short and immune to float noise (-0.0 too)
    return round(v, 4) + 0.0


def _params(a: Action) -> tuple[tuple[str, pcal.ParamValue], ...]:
    out: list[tuple[str, pcal.ParamValue]] = [("statement", float(a.index))]
    if a.object:
        out.append(("object", a.object))
    if a.repeat != 1:
        out.append(("repeat", float(a.repeat)))
    if a.scale is not None:
        out.append(("scale", a.scale))
    if a.colour:
        out.append(("colour", a.colour))
    if a.transparency is not None:
        out.append(("transparency", a.transparency))
    for e in a.extra:
        v = e.value
        if isinstance(v, tuple) and len(v) != 3:
            v = " ".join(f"{c:g}" for c in v)      # PCAL vectors have 3 numbers
        out.append((e.key, v.describe() if hasattr(v, "describe") else v))
    return tuple(out)


def _pos(d: Diagnostic) -> tuple[int, int]:
    return (d.span.line, d.span.col) if d.span else (1 << 30, 0)


def plan_story(story: Story, config: Config = DEFAULT, seed: int = 0,
               candidates: int | None = None, scene: Scene | None = None) -> Plan:
    """Plan every statement of ``story``.  Raises :class:`PlanError` with all problems."""
    if candidates is not None:          # one source of truth: it is recorded in the PCAL
        config = replace(config, plan=replace(config.plan, candidates=candidates))
    scene = scene if scene is not None else load_story_scene(story, config)
    return _Planner(story, scene, config, seed, None).run()

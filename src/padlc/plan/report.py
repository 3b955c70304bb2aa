"""Words and tables about a plan: how phrases resolved (``padlc check``) and the
candidate table (``--explain``)."""

from __future__ import annotations

import numpy as np

from ..config import Config
from ..errors import Diagnostic, PlanError
from ..padl.story import Here, RelativeTo, Story
from ..scene.model import Scene
from .planner import Plan, _Planner, poses_of, story_grid
from .resolve import Resolver, cell_text, point
from .select import Candidate


def resolutions(story: Story, scene: Scene, config: Config) -> dict[int, list[str]]:
    """Per statement index, one line per resolved phrase and subject.

    Raises :class:`PlanError` with every phrase that cannot be resolved.
    """
    grid = story_grid(story, scene, config)
    resolver = Resolver(grid, scene, config)
    planner = _Planner(story, scene, config, 0, None)     # places group members as planning does
    out: dict[int, list[str]] = {}
    errors: list[Diagnostic] = []
    seen: set[tuple[int, int]] = set()
    for a in story.actions:
        lines: list[str] = []
        for name in a.subjects:
            body = story.character(name).body
            poses = poses_of(body, config, a.scale or 1.0)
            who = f" for {name}" if len(a.subjects) > 1 else ""
            for what, pos in (("from", a.initial), ("to", a.target)):
                if pos is None or isinstance(pos, Here):
                    continue
                if story.scene is None and isinstance(pos, RelativeTo):
                    continue        # no scene: the front end has warned already
                r = resolver.resolve(pos, poses.min, body.height)
                if isinstance(r, Diagnostic):
                    key = (pos.span.line, pos.span.col)
                    if key not in seen:
                        seen.add(key)
                        errors.append(r)
                    continue
                x, y, z = r.point
                offset, slots = planner.formation(a, name, None)
                if slots[0] is not None and isinstance(a.initial, Here):
                    # the formation turns with the direction of travel, which starts
                    # where each member stands: known once the story is planned
                    lines.append(f"{what} {pos.describe()}{who} -> beside the group's place "
                                 f"{point(x, y, z)}, side by side across the way it comes "
                                 "from (padlc STORY --explain shows where)")
                    continue
                if slots[0] is not None:        # as the planner places group members
                    cell = planner.place(pos, body, poses, offset,
                                         slots[0] if what == "from" else slots[1]) or r.cell
                    x, z = grid.to_world(*cell)
                    y = float(grid.ground[cell])
                    lines.append(f"{what} {pos.describe()}{who} -> {point(x, y, z)}, "
                                 f"{cell_text(cell)}, beside the group's place "
                                 f"{point(*r.point)}")
                    continue
                lines.append(f"{what} {pos.describe()}{who} -> {point(x, y, z)}, {r.note}")
        out[a.index] = lines
    if errors:
        raise PlanError(sorted(errors, key=lambda d: (d.span.line, d.span.col) if d.span
                               else (1 << 30, 0)))
    return out


def explain(plan: Plan) -> str:
    """The candidate table of every planned statement.  ``detour`` marks a candidate
    that reached the goal but was left out of the choice for being longer than
    ``max_detour`` times the shortest one (``--max-detour``); ``(= K)`` one whose
    straightened path is candidate K's."""
    out = [f"plan of {plan.story.source.name}: grid {plan.grid.shape[1]} x "
           f"{plan.grid.shape[0]} cells of {plan.grid.cell:g}, origin "
           f"({plan.grid.x0:g}, {plan.grid.z0:g})"]
    for sp in plan.statements:
        a = sp.action
        head = (f"statement {a.index} (line {a.line}) {a.action} {sp.subject} "
                f"frames {sp.start_frame}-{sp.end_frame}")
        if sp.goal is None:
            out.append(f"{head}: in place at {cell_text(sp.start)}")
            continue
        out.append(f"{head}: {cell_text(sp.start)} -> {cell_text(sp.goal)}, "
                   f"{len(sp.candidates)} candidate(s)")
        rows = [["cand", "A* moves", "length", "turns", "tight", "reached", "min clear",
                 "chosen", "cut"]]
        detour = plan.config.plan.max_detour
        reached = [c.length for c in sp.candidates if c.reached]
        limit = detour * min(reached) + 1e-9 if reached and detour > 0 else float("inf")
        for k, c in enumerate(sp.candidates):
            mark = "*" if c is sp.chosen else ("detour" if c.reached and c.length > limit
                                               else "")
            # different A* routes often straighten into the same polyline: say so
            same = next((e.index for e in sp.candidates[:k]
                         if e.polyline.shape == c.polyline.shape
                         and np.array_equal(e.polyline, c.polyline)), None)
            if same is not None:
                mark = (mark + " " if mark else "") + f"(= {same})"
            rows.append([str(c.index), str(c.raw_length), f"{c.length:.1f}", str(c.turns),
                         str(c.tight), "yes" if c.reached else "no",
                         f"{c.min_clearance:.1f}", mark, _cut_text(c)])
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        out += ["  " + "  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)).rstrip()
                for r in rows]
    if plan.conflicts:
        out.append("space-time: conflicts between the subjects' first plans, in priority order "
                   "(story order, then subject name):")
        out += [f"  {c.describe()}" for c in plan.conflicts]
    elif len(plan.document.subjects) > 1 and plan.config.plan.crowd == "spacetime":
        out.append("space-time: the subjects' first plans never come too close: nobody yields")
    from .proximity import approaches, format_approaches
    table = format_approaches(approaches(plan.document, plan.config))
    if table:
        out.append(table.rstrip("\n"))
    return "\n".join(out) + "\n"


def _cut_text(c: Candidate) -> str:
    """Where and why correction cut a candidate short ("" if it did not)."""
    if c.cut is None:
        return ""
    x, z = c.cut.point
    return f"turn at ({x:.1f}, {z:.1f}): {c.cut.width:.1f} wide < {c.cut.need:.1f}"

"""The render stage composed: PCAL + clip database -> one BVH per subject."""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ..config import DEFAULT, Limits, RenderConfig
from ..errors import Diagnostic, MotionError
from ..pcal import Document
from .bvh import MAX_FRAMES
from .database import ClipDatabase, load_database
from .floor import GroundField
from .graph import MotionGraph, build_graph
from .skeleton import Motion
from .synth import render_subject

if TYPE_CHECKING:
    from ..plan.proximity import Approach
    from .stats import QualityReport


def output_paths(doc: Document, output: str | None, pcal_path: str) -> dict[str, Path]:
    """Where each subject's BVH goes.

    One subject: ``output`` (default: the PCAL file with ``.bvh``).  Several:
    ``output`` ending in ``/`` or naming a folder gets ``<folder>/<subject>.bvh``;
    otherwise ``<stem>_<subject>.bvh`` beside it.
    """
    names = [s.name for s in doc.subjects]
    base = Path(output) if output else Path(pcal_path).with_suffix(".bvh")
    if len(names) == 1 and not (output and (output.endswith(("/", "\\")) or base.is_dir())):
        return {names[0]: base}
    if output and (output.endswith(("/", "\\")) or base.is_dir()):
        return {n: base / f"{_safe(n)}.bvh" for n in names}
    return {n: base.with_name(f"{base.stem}_{_safe(n)}{base.suffix or '.bvh'}") for n in names}


def _safe(name: str) -> str:
    return re.sub(r"[^\w.-]", "_", name)


def prepare(db_folder: str | None, window: int = 10, method: str = "paper", cache: bool = True,
            up: str | None = None) -> tuple[ClipDatabase, MotionGraph]:
    """The clip database at ``db_folder`` (None: the built-in library) and its graph;
    ``up`` forces the clips' up axis."""
    if db_folder is None:
        from .library import builtin_database
        db = builtin_database()
    else:
        db = load_database(db_folder, min_frames=window, cache=cache, up=up)
    return db, build_graph(db, window, method)


def check_length(doc: Document, source: str | None = None) -> None:
    """Refuse, before any work, an animation longer than the BVH frame limit: memory
    grows with frames x joints, and a BVH longer than readers (padlc's own
    included) accept would be of no use."""
    if doc.frame_count > MAX_FRAMES:
        raise MotionError.in_file(source or doc.story or "PCAL", None,
                                 f"the animation has {doc.frame_count} frames; padlc renders "
                                 f"at most {MAX_FRAMES} (the BVH frame limit)",
                                 "render a shorter story, or split it")


def check_size(doc: Document, joints: int, source: str | None = None,
               limits: Limits = DEFAULT.limits) -> None:
    """Refuse, before the synthesis, a render whose memory would not be bounded:
    frames x joints for one subject, and for all subjects together (their motions
    are kept until written); see :class:`padlc.config.Limits`."""
    frames, n = doc.frame_count, len(doc.subjects)
    one, total = frames * joints, frames * joints * n
    for have, cap, what in ((one, limits.max_render_joint_frames, "one subject"),
                            (total, limits.max_render_total_joint_frames,
                             f"its {n} subjects")):
        if have > cap:
            most = cap // max(joints * (1 if what == "one subject" else n), 1)
            raise MotionError.in_file(
                source or doc.story or "PCAL", None,
                f"the animation has {frames:,} frames of a {joints}-joint skeleton for "
                f"{what} ({have:,} joint-frames); padlc renders at most {cap:,} (about 4 GB "
                "of memory)", f"render at most {most:,} frames at a time (split the story), "
                "or fewer subjects at once")


def render(doc: Document, db: ClipDatabase, graph: MotionGraph,
           config: RenderConfig | None = None, source: str | None = None,
           progress: Callable[[str], None] | None = None, ground: GroundField | None = None
           ) -> tuple[list[tuple[str, Motion]], list[Diagnostic]]:
    """One motion per subject of ``doc`` (``source``: the PCAL file, for errors);
    ``progress(name)`` is called after each subject; ``ground``: the scene's ground
    for the feet (:func:`padlc.motion.synth.render_subject`)."""
    if not doc.subjects:
        raise MotionError("the PCAL document has no subjects to render")
    check_length(doc, source)
    check_size(doc, db.skeleton.size, source)
    out: list[tuple[str, Motion]] = []
    warns: list[Diagnostic] = list(db.warnings) + list(graph.warnings)
    for s in doc.subjects:
        m, w = render_subject(db, graph, doc, s.id, config, ground)
        out.append((s.name, m))
        warns.extend(w)
        if progress is not None:
            progress(s.name)
    return out, warns


def report_json(reports: Sequence[QualityReport], near: Sequence[Approach] = ()) -> str:
    """The report as JSON; ``near``: the subjects' closest approaches (``padlc stats``)."""
    data: dict[str, object] = {"subjects": [r.to_dict() for r in reports]}
    if near:
        data["closest"] = [{"subject": a.subject, "statement": a.statement,
                            "frames": list(a.frames), "nearest": a.other, "frame": a.frame,
                            "distance": round(a.distance, 6), "need": round(a.need, 6),
                            "clear": a.clear} for a in near]
    return json.dumps(data, indent=2, ensure_ascii=False, allow_nan=False) + "\n"

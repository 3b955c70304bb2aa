"""One configuration object for every tunable number of padlc.

Stages take a :class:`Config` argument instead of reading literals; the
defaults below are documented in the README.  ``Config`` is frozen: derive a
variant with :func:`dataclasses.replace`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .model import Body


@dataclass(frozen=True, slots=True)
class Limits:
    """Caps that keep bad or hostile input from using unbounded time or memory."""

    max_input_bytes: int = 64 * 1024 * 1024
    max_statements: int = 100_000
    max_subjects: int = 10_000
    max_frame: int = 10_000_000
    max_fps: float = 1000.0
    # per-pose grid masks and cost maps kept by the planner (least recently used
    # dropped beyond this): statements with many different `scale:` values
    mask_cache_bytes: int = 256 * 1024 * 1024
    # rendering: one subject's synthesis peaks at about 420 bytes per frame and
    # joint (measured: 1.8 GB for 200,000 frames of a 21-joint skeleton), and every
    # subject's motion and what is measured of it is kept until written (measured
    # with the CMU clips, 43 joints at 120 fps: 2.6 GB for one subject at the
    # one-subject cap, 3.4 GB for two, out of memory at 4 GB for four): these keep
    # a render under 4 GB
    max_render_joint_frames: int = 6_000_000          # frames x joints, one subject
    max_render_total_joint_frames: int = 12_000_000   # frames x joints x subjects
    # clips in a database: the motion graph compares every pair (N x N costs, 8 bytes
    # each, and about N² x window x joints work): 5,000 clips take 200 MB and minutes
    max_clips: int = 5_000
    # and their motion together (frames x joints over every clip): each clip is kept in
    # memory whole, 80 bytes a joint and frame (translations, rotations, positions), so
    # 25,000,000 is 2 GB of clip arrays (from the array sizes; not measured at the cap):
    # 81 minutes of 120 fps capture on a 43-joint skeleton
    max_clip_joint_frames: int = 25_000_000


def _default_bodies() -> tuple[Body, ...]:
    # human: the paper's experiment (height 30, torso width 4, arm 10).
    # animal / object: padlc's own choice, a low wide body and a box.
    return (Body("human", 30.0, 4.0, 10.0),
            Body("animal", 12.0, 6.0, 4.0),
            Body("object", 10.0, 10.0, 0.0))


@dataclass(frozen=True, slots=True)
class SceneConfig:
    """How mesh scenes are read (see :mod:`padlc.scene.load`)."""

    up: str = "y"                                   # "y" (glTF) or "z" (Z-up sources)
    terrain_patterns: tuple[str, ...] = ("ground*", "terrain*", "floor*")
    flat_ratio: float = 0.05        # vertical extent / smaller horizontal extent
    cover_ratio: float = 0.25       # share of the scene's footprint a ground plane covers
    # Mesh scenes: "surface" finds where a character can walk from the triangles
    # (padlc.scene.surface: spans, headroom, steps); "hull" blocks each object's
    # convex footprint, whatever is inside or above it (the old behaviour).
    footprints: str = "surface"
    # Mesh scenes without terrain: "auto" lays a ground plane at the meshes' foot
    # unless the story's own positions all stand on the meshes' own floors (a game
    # level, a room's shell: nothing around them is floor); "always", "never".
    ground_plane: str = "auto"
    max_slope: float = 45.0         # degrees: steeper surfaces are walls
    step_ratio: float = 0.09        # highest step climbed, x the tallest character's height
                                    # (about a third of the knee height)


@dataclass(frozen=True, slots=True)
class PlanConfig:
    """Every number of the planner (Hao & Lin section 2), with its default."""

    # Grid cell size in scene units.  None: the paper's 1x1, or a finer cell where a
    # character is narrower than cells_per_width cells (a metre-scale scene's 0.4 m
    # wide human on 1 m cells: the paths clipped walls' corners by up to 0.15 m),
    # coarser again (never above 1) where the grid would pass auto_cells
    # (padlc.scene.grid.story_cell).  The PCAL records the cell used.
    cell: float | None = None
    cells_per_width: float = 2.0
    auto_cells: int = 4_000_000     # ... and no finer than keeps the grid within this
    candidates: int = 3             # N of the multi-path A* (the paper's experiment)
    connectivity: int = 4           # 4 (the paper) or 8 (octile option)
    # Candidates 2..N avoid a band of spread x MAX/2 around earlier ones (0: the
    # paper's rule, only the earlier cells themselves are blocked).
    spread: float = 1.0
    # Selection drops goal-reaching candidates longer than max_detour x the
    # shortest before "most turns" decides (0: the paper's rule alone).
    max_detour: float = 1.5
    margin: float | None = None     # free border around a scene without terrain; None: room
                                    # for "very far" of the tallest character plus its height
    max_cells: int = 25_000_000     # grid size limit (about 5000 x 5000)
    # A scene more than focus_ratio times the area the story uses (its places and
    # the objects it names, padded by focus_pad x the region's larger side) is
    # gridded over that region only (0: always the whole scene).
    focus_ratio: float = 4.0
    focus_pad: float = 0.5
    # Pose sizes from the body (§2.3): the paper's 24 / 14 / 6 for height 30,
    # width 4, arm 10: MAX = 2 arm + width, rotation = arm + width, MIN = 1.5 width.
    # A value > 0 overrides the formula.
    pose_max: float = 0.0
    pose_rot: float = 0.0
    pose_min: float = 0.0
    # Distance words: gap between the object's footprint and the character's
    # centre, in multiples of the character's height; no word means "close".
    very_close: float = 0.15
    close: float = 0.4
    far: float = 1.2
    very_far: float = 2.5
    sector_degrees: float = 45.0    # half-angle of the direction sector of a relation
    shift_steps: int = 64           # most cells a path cell is shifted (Algorithm 3 step 5)
    # Correction (Algorithm 3): "clearance" needs the rotation pose only where the
    # path turns and walks a straight passage wider than MIN facing along it;
    # "paper" is the literal rule (every cell shifted to rotation clearance, the
    # path cut at the first cell that cannot be).
    correction: str = "clearance"
    # Clearance-aware search (correction "clearance"): entering a cell costs 1 where
    # the MAX pose fits, 1 + cost_rot where only the rotation pose fits, 1 + cost_min
    # where only MIN fits.  A path takes a detour of up to cost_min times the length
    # of a tight stretch to avoid it (0 and 0: the shortest path, as the paper).
    cost_rot: int = 1
    cost_min: int = 8
    simplify: bool = True           # straighten cell paths into runs between turns
    # Plausible speeds, in character heights per second (a warning beyond max).
    walk_speed: float = 0.8
    run_speed: float = 2.2
    max_speed_factor: float = 2.5   # warn when a path needs more than factor x speed
    # Natural timing (plan/timing.py) of walks and runs: "natural" ramps up from
    # rest and down to a stop at `accel` (runs: `run_accel`) heights/s² and
    # cruises within the action's natural range (heights/s); PCAL's knots sample
    # that profile on whole frames, as few as keep every frame within
    # `knot_tolerance` heights of it (a knot every frame or few where the speed
    # changes or the way bends; 3 a second, before, stepped a run's speed by 1.3
    # heights/s at each, 11 heights/s^2 read over 0.2 s); a window longer than the
    # slowest pace needs arrives early and waits (a stationary "stand" path).
    # "even": the paper's constant speed over the whole window.  A run starts at 3
    # heights/s² (about 5 m/s²; at 4, with the run's own sway on top, the hips of the
    # courtyard's cat read 1.01x the CMU runs' 1.5 x p99 and the square's alice, on
    # the PyMO walk, 1.04x; at 3 both pass, on windows 6-10 % longer).
    timing: str = "natural"
    walk_speed_min: float = 0.6
    walk_speed_max: float = 1.4
    run_speed_min: float = 1.4
    run_speed_max: float = 3.2
    accel: float = 1.2
    run_accel: float = 3.0
    knot_tolerance: float = 0.002
    # a walk or run that the subject's next statement continues on the next frame goes
    # on moving into it, unless the way turns more than this (degrees) there: then it
    # stops and starts again (people stop to turn back)
    carry_turn: float = 90.0
    # corners are rounded into arcs of this radius (heights; runs: run_corner_radius;
    # smaller where runs are short or the arc would leave the MIN pose's room; 0:
    # sharp corners), walked no faster than a lateral acceleration of turn_accel
    # (runs: run_turn_accel) heights/s².  A run's arc is wider: at 0.35 a run slowed
    # to 1.45 heights/s at its corners, and a short window had it sweep them at 6-7
    # heights/s², the bar of the sources' own (bench/quality.py)
    corner_radius: float = 0.35
    run_corner_radius: float = 1.0
    turn_accel: float = 1.0
    run_turn_accel: float = 3.0
    # where the window needs more speed than the corners allow, their lateral limit is
    # relaxed at most this many times (1.5: a run corners at 4.5 heights/s²);
    # beyond that the walk goes faster than its fastest natural pace instead (before:
    # x4, then off: square's run turned 96 degrees at 12 heights/s², 2 g; then x2,
    # 6 heights/s², which the render's own sway took past the sources' 1.5 x p99)
    turn_relax_max: float = 1.5
    # > 0: a corner left sharp (no arc fits) is passed no faster than keeps the
    # velocity's change there within what turn_accel gives in this many seconds (0.25:
    # a walk's right angle at 0.18 heights/s).  Off by default: on the 256 maze of
    # bench/mapf.py it slowed so many corners that the space-time stage left 2 pairs of
    # 50 subjects colliding, which it resolves without it
    corner_jump_seconds: float = 0.0
    # a walk or run that goes on into the subject's next statement round a turn of d
    # degrees (at most carry_turn) passes that junction no faster than keeps its
    # velocity's change there (2 v sin(d / 2)) within what turn_accel (runs:
    # run_turn_accel) gives in this many seconds (0.5: a walk's right angle at 0.35
    # heights/s, where it swept round at full pace, 8 heights/s^2 in the render; the
    # turn reads 4.7 heights/s^2 over 0.2 s in the PCAL, for a few frames: 0.25 halved
    # that, but slowed a 68-degree junction to 0.2 heights/s, all but a stop, and moved
    # no bar of the matrix); relaxed with the corners where the window needs the
    # speed; 0: off
    junction_seconds: float = 0.5
    idle_seconds: float = 2.0       # length of an in-place action with an open end
    # PCAL heights are linear along each path: runs are split where the ground
    # leaves that line by more than this x the character's height (draping)
    drape_tolerance: float = 0.02
    # Space-time planning (plan/crowd.py): "spacetime" makes every subject keep clear
    # of every other at every frame (bodies are discs of the MIN pose; a later
    # statement re-times, waits, detours or swaps with an earlier one); "off" plans
    # each subject alone, as the paper.  crowd_margin: heights of room added to the
    # sum of the radii while planning.  The re-timing's costs: crowd_stop_cost per
    # wait, crowd_slow_cost per fifth of a second below the slowest natural pace,
    # crowd_delay_cost per height behind (or ahead of) the first timing per fifth
    # of a second.
    crowd: str = "spacetime"
    crowd_margin: float = 0.0
    crowd_stop_cost: float = 0.5
    crowd_slow_cost: float = 0.05
    crowd_delay_cost: float = 0.02


@dataclass(frozen=True, slots=True)
class RenderConfig:
    """Every number of the render stage (motion graph, synthesis, foot lock)."""

    window: int = 10                    # frames compared at a transition (the paper's 10)
    cost: str = "paper"                 # transition cost: "paper" (Eq. 5) or "kovar"
    blend_seconds: float = 0.3          # seam blending (Kovar: about 1/3 s)
    smooth_seconds: float = 1.0         # window of the source root's smoothed trajectory
    turn_radius: float = 0.35           # heading smoothing, in body heights of arc length
    # clip choice: transition cost + speed_weight x |log(clip speed / statement speed)|
    # (how far from 1x the clip would play: 1.25x and 0.8x count alike)
    speed_weight: float = 8.0
    cover: float = 1.15                 # clips cover this many times the path's length
    max_rate: float = 2.0               # in-place actions play at most this much faster/slower
    # an in-place action without a repeat count plays whole times at a rate in this
    # band of its own pace where they fit its frames, else within it (ending mid-play)
    inplace_band: tuple[float, float] = (0.8, 1.25)
    min_play_rate: float = 0.8          # a walk's or run's clips never play slower than
                                        # this (starts and stops keep a cadence, the foot
                                        # lock shortens the steps: it pins feet planted in
                                        # the clip); 0: the pure time warp, which played the
                                        # first and last steps at 0.1-0.3x
    # ... nor faster than this: a path faster than the clips lengthens the stride
    # instead (the body travels the path, the foot lock holds the planted feet and the
    # leg IK reaches the longer step), up to max_stride times the clip's own step;
    # beyond that the clips play faster (a database without runs asked to run)
    max_play_rate: float = 1.25
    max_stride: float = 1.3
    # motion matching's stride warp lengthens no step past this (its search picks the
    # clips whose pace fits the path within match_rate_band; where none does, a database
    # without runs asked to run, its feet keep the clip's steps, the foot lock holding
    # them): at max_stride's 1.3, a walk stretched into a run popped (the PyMO rig's run,
    # the courtyard's cat and the square's alice: 1.03-1.06x the pop bar) and the run
    # skated 0.390 against 0.356; at 1.0, 0.89-0.94x and 0.353 (bench/quality.py; the
    # CMU and built-in rows move by under 0.05 of steps, none past a bar)
    match_max_stride: float = 1.0
    # steps as long as the body's travel (padlc.motion.stride): the feet moved along the
    # body's forward by the path's travel over the clip's, before the foot lock
    stride_warp: bool = True
    # a walk plays of each walk or run clip its longest stretch whose speed stays within
    # this band of the clip's median (when that is most of the clip): a take that slows
    # down at its end is not played fast there
    steady_band: tuple[float, float] = (0.8, 1.25)
    min_rate: float = 0.5               # a gait slower than this share of its pace arrives
                                        # early and stands instead
    lock_feet: bool = True              # pin planted feet by leg IK after synthesis
    # with the scene's ground (render finds the PCAL's story): each foot stands on the
    # ground under it, not under the body, the pelvis lowered for the downhill foot
    # (smoothed over this many seconds either side; padlc.motion.terrain); 0: off
    terrain_seconds: float = 0.25
    # a body turning on the spot (a walk setting off in a new direction after standing)
    # steps round, a foot at a time, no more than turn_step_degrees of the turn a step,
    # each step lifted turn_step_lift heights (padlc.motion.turnstep; with lock_feet);
    # off: the turn carries its feet round across the floor
    step_turns: bool = True
    turn_step_degrees: float = 60.0
    turn_step_lift: float = 0.07
    clip_up: str | None = None          # the BVH clips' up axis ("z", "-y", ...); None: found
    # the path's kinks (PCAL's knots: ramp steps, arc chords, corners) rounded by a
    # Gaussian of this many seconds (sigma) before the heading and the foot lock; 0: off
    root_smooth_seconds: float = 0.08
    max_turn_rate: float = 150.0        # degrees per second the body's heading may turn
                                        # (5 a frame at 30 fps); 0: no limit
    # foot lock: blend in and out of a pin over this many seconds at the clips' own
    # pace (a gait played faster gets a shorter blend); contacts are found more
    # generously than the report's (these factors x MeasureConfig's thresholds) so
    # that the report's contact frames fall inside the pinned run, not in the blend
    lock_blend_seconds: float = 0.15
    # a contact shorter than this many seconds (rounded to frames, 2 at least) is not
    # pinned: a run's stance at 24 fps lasts 2-3 frames, and at 3 frames (before) the
    # courtyard cat's feet slid through theirs on the CMU runs, 0.150 of its steps
    # against 0.146 (0.099 at 2).  At 30 fps it stays 3: pinned at 2 there, the PyMO
    # rig's heel strikes held its start-and-stop's ankles 1.4 % H over its sources'
    lock_min_seconds: float = 0.09
    lock_height_factor: float = 1.5
    lock_speed_factor: float = 1.6
    # the foot lock's correction of a foot changes, frame to frame, by no more than the
    # foot's own step (times how fully it is pinned: a pin cancels the foot's motion)
    # plus this many heights per second: never a snap from one pin to the next (0: no
    # bound)
    lock_max_speed: float = 0.5
    # two contacts of one foot less than this many seconds apart are one (no swing is
    # that short: a run's lasts 0.25 s and more); a seam or a corner's turn breaks a
    # contact for a frame or two, and a second pin there would pull the leg off the first
    lock_merge_seconds: float = 0.12
    # a pin lets go where holding it would move the foot more than this many heights
    # from where the synthesiser put it (the body has walked on; the leg cannot reach)
    lock_max_reach: float = 0.25
    # How moving segments are made (padlc.motion.matching): "matching" (the default)
    # is motion matching, every clip frame a candidate; "graph" walks the motion
    # graph's clips, time-warped to the path (the paper's method, for reproducing it).
    # Matching: features are the root's travel and turn
    # match_horizons seconds ahead, both ankles' positions and velocities and the hip
    # velocity, weighted per group by match_weights (in that order); a search
    # every match_search_seconds; the playing clip continues unless a candidate is
    # cheaper by match_margin; clips play within match_rate_band of their own pace;
    # switches are inertialised with a spring of match_halflife seconds.
    synthesis: str = "matching"
    match_horizons: tuple[float, ...] = (0.33, 0.67, 1.0)
    match_weights: tuple[float, ...] = (1.0, 0.5, 0.75, 1.0, 1.0)
    match_search_seconds: float = 0.1
    match_margin: float = 0.5
    match_rate_band: tuple[float, float] = (0.8, 1.25)
    # the travel a candidate can follow within match_rate_band costs this share of its
    # plain difference from the path's; beyond the band the cost rises towards the
    # plain difference: a clip that can slow to a corner's pace by playing at 0.8x is
    # not left for another
    match_band_travel: float = 0.5
    match_halflife: float = 0.1
    # a foot that a switch's inertialised rotations take lower than the same decay of
    # its height from the old source to the new, and lower than this many heights over
    # the floor, is lifted to it by leg IK (padlc.motion.footclear; 0: off): a switch
    # mid-swing dragged the PyMO rig's toe along the floor, skating 0.597 of the long
    # straight's steps against its sources' 0.523 (0.472 with the lift)
    match_foot_clearance: float = 0.06
    # ... never where the new source plants the foot, and coming off (and on) about
    # those frames by at most this many heights per second
    match_foot_plant_speed: float = 0.3
    # a clip played faster than captured has its root's sway about the path scaled by
    # 1 / rate: the sway moves at its captured speed, and the time warp does not
    # multiply its acceleration by rate² (motion.stride.sway_scale; both methods)
    calm_sway: bool = True


@dataclass(frozen=True, slots=True)
class MeasureConfig:
    """Thresholds of the quality report and of foot-contact detection
    (:mod:`padlc.motion.contacts`, :mod:`padlc.motion.stats`)."""

    contact_height: float = 0.03        # a foot is low: below this x height above the ground
    contact_speed: float = 0.25         # ... and slow: below this x height per second
    ground_window: float = 1.0          # seconds of the window whose lowest foot is the ground
    speed_window: float = 1.0 / 15.0    # seconds the foot velocities are fitted over
    arrive_tol: float = 0.05            # arrival tolerance, x height
    seam_frames: int = 2                # frames either side of a transition searched for a pop
    clip_step_percentile: float = 99.0  # percentile of the clips' frame steps reported
    # The honest measures (padlc.motion.measures), fractions of the height, on 30 fps
    # samples.  Skating: an ankle or toe joint in ground contact (below skate_height
    # above the floor) sliding more than skate_distance in 1/30 s (8.8 cm and 2.5 cm
    # for a 1.75 m person: the usual foot skating ratio, whose 2.5 cm it keeps);
    # contacts leave only above skate_height + contact_band (hysteresis: round-off
    # cannot flip them).
    skate_height: float = 0.05
    skate_distance: float = 0.014
    contact_band: float = 0.01
    # a leg stands (for cadence: strikes are stance onsets) when its lowest point is
    # in contact and its foot points move slower than stance_speed heights/s (it
    # leaves above stance_speed_leave); stances and swings under min_stance seconds
    # are dropped
    stance_speed: float = 0.5
    stance_speed_leave: float = 1.0
    min_stance: float = 0.1
    floor_tolerance: float = 0.01       # floor_frames: lowest foot point further below
                                        # the floor than this
    frozen_seconds: float = 0.1         # more than this long without the pose changing
    frozen_tolerance: float = 1e-4      # ... by this x height (any joint, root-relative)
    accel_window: float = 0.2           # seconds the root acceleration is fitted over


@dataclass(frozen=True, slots=True)
class Config:
    fps: float = 30.0
    bodies: tuple[Body, ...] = field(default_factory=_default_bodies)
    limits: Limits = field(default_factory=Limits)
    scene: SceneConfig = field(default_factory=SceneConfig)
    plan: PlanConfig = field(default_factory=PlanConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    measure: MeasureConfig = field(default_factory=MeasureConfig)

    def body(self, kind: str = "human") -> Body:
        """The default body of ``kind`` (``human``, ``animal`` or ``object``)."""
        for b in self.bodies:
            if b.kind == kind:
                return b
        raise KeyError(kind)


DEFAULT = Config()

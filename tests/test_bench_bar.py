"""The skating bar's source steps as a render plays them (``bench/quality.py``).

The bar holds a render's skating to the share of its played source frames' own 1/30 s
steps that skate.  ``quality.played_steps`` reads those steps as a render at the
story's frame rate holds them: the source clip sampled at that rate, then measured on
30 fps samples as the render is.  At 30 fps that is the source read at each phase of
its own frames, as before; at 24 fps (the courtyard's) the 30 fps samples fall between
frames at five offsets, 1/120 s apart.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import indep

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
import quality  # noqa: E402

RUN = quality.CMU / "run" / "02_03.bvh"


def test_the_samples_offsets_against_a_frame_rate() -> None:
    assert quality._phases(1 / 30, 1 / 30) == [0.0]
    assert quality._phases(1 / 60, 1 / 30) == [0.0]
    got = quality._phases(1 / 24, 1 / 30)
    assert np.allclose(got, np.arange(5) / 120)
    # a rate with no short cycle: spread evenly across the frame, not bunched
    got = quality._phases(1 / 29.97, 1 / 30)
    assert np.allclose(got, np.arange(8) / 8 / 29.97)


def _src(take: indep.Take) -> dict[str, Any]:
    h = indep.standing_height(take)
    return {"steps": {"run": (take, h, quality.source_floor(take), take.frames + 5)},
            "played": {}}


@pytest.mark.skipif(not RUN.is_file(), reason="the shared mocap set is not here")
def test_at_30_fps_the_played_steps_are_the_takes_own_at_each_phase() -> None:
    take = indep.load(RUN).cut(5)                           # a 120 fps take
    src = _src(take)
    _, h, floor, _ = src["steps"]["run"]
    got = quality.played_steps(src, "run", 30.0)
    assert [round(first * take.fps, 6) for first, _ in got] == [0, 1, 2, 3]
    for k, (_, flags) in enumerate(got):
        own = indep.skating_steps(take, h, floor=floor, band=quality.BAND,
                                  phase=k / take.fps)
        assert np.array_equal(flags, own), k
    assert quality.played_steps(src, "run", 30.0) is got    # remembered
    # at 60 fps the samples fall on every other frame: from any of the take's frames
    at60 = quality.played_steps(src, "run", 60.0)
    assert len(at60) == len(got)
    for (f60, s60), (f30, s30) in zip(at60, got, strict=True):
        assert abs(f60 - f30) < 1e-12 and np.array_equal(s60, s30)


def test_a_take_of_a_round_rate_is_read_to_its_last_frame() -> None:
    """A 60.0 fps take whose last frame the 24 fps grid meets but for round-off
    (107 frames: the grid's last point passes it by 1e-16) reads, not raises."""
    if not RUN.is_file():
        pytest.skip("the shared mocap set is not here")
    take = indep.load(RUN).cut(5)
    take = dataclasses.replace(take, fps=60.0, positions=take.positions[:107],
                               motion=take.motion[:107], rotations=take.rotations[:107],
                               end_positions=take.end_positions[:107], cache={})
    got = quality.played_steps(_src(take), "run", 24.0)
    assert got and all(np.isfinite(flags.astype(float)).all() for _, flags in got)


@pytest.mark.skipif(not RUN.is_file(), reason="the shared mocap set is not here")
def test_at_24_fps_the_steps_are_read_between_the_frames_a_render_holds() -> None:
    """Each series is the take sampled at 24 fps from one of its own frames within a
    24 fps frame (five of a 120 fps take's), read from one of the five sample offsets; its
    samples interpolate the 24 fps frames, not the take's own."""
    take = indep.load(RUN).cut(5)
    src = _src(take)
    _, h, floor, _ = src["steps"]["run"]
    got = quality.played_steps(src, "run", 24.0)
    firsts = sorted(first for first, _ in got)
    own = int(np.ceil(take.fps / 24.0 - 1e-3))
    assert len(got) == own * 5 and own == 5
    assert np.allclose(firsts, sorted(i / take.fps + j / 120 for i in range(own)
                                      for j in range(5)))
    assert max(firsts) < 2 / 24
    shares = [float(flags.mean()) for _, flags in got]
    native = [float(flags.mean()) for _, flags in quality.played_steps(src, "run", 30.0)]
    assert all(0.0 < s < 0.6 for s in shares)
    # (not the same reading: a 24 fps render cannot hold the take's own frames)
    assert not np.isclose(np.mean(shares), np.mean(native), rtol=0.0, atol=1e-6)
    for first, flags in got:                    # about the take's length in 30 fps steps
        assert abs(len(flags) - ((take.frames - 1) / take.fps - first) * 30) <= 2
    assert h > 0 and np.ndim(floor) == 1

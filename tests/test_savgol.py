"""padlc.motion.savgol against scipy.signal.savgol_filter (mode "interp"), which it
follows so that a render need not import scipy.signal (0.6 s)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import savgol_filter

from padlc.cli import cli
from padlc.motion.savgol import savgol

ROOT = Path(__file__).resolve().parents[1]


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**31), half=st.integers(1, 15), order=st.integers(0, 4),
       deriv=st.integers(0, 2), extra=st.integers(0, 60), axis=st.integers(0, 2),
       delta=st.sampled_from([1.0, 1.0 / 30, 1.0 / 120, 0.5]))
def test_the_filter_is_scipys(seed: int, half: int, order: int, deriv: int, extra: int,
                              axis: int, delta: float) -> None:
    """Any odd window over the order, any derivative up to the order, any axis of a 3-D
    array, as long as the samples fill a window: scipy's values, to round-off."""
    window = 2 * half + 1
    if order >= window:
        order = window - 1
    deriv = min(deriv, order)
    rng = np.random.default_rng(seed)
    shape = [3, 2, 4]
    shape[axis] = window + extra
    x = np.cumsum(rng.normal(size=shape), axis=axis) * rng.uniform(0.1, 100.0)
    want = savgol_filter(x, window, order, deriv=deriv, delta=delta, axis=axis, mode="interp")
    got = savgol(x, window, order, deriv, delta, axis)
    assert got.shape == want.shape
    scale = max(float(np.abs(want).max()), float(np.abs(x).max()) / delta ** deriv, 1e-300)
    assert np.abs(got - want).max() <= 1e-9 * scale


def test_a_polynomial_of_the_order_comes_through_exactly() -> None:
    """The fit of a quadratic is the quadratic, at the ends too: its value, slope and
    curvature (the speeds and accelerations the renderer and the report read)."""
    t = np.arange(25) / 30.0
    x = 3.0 - 2.0 * t + 5.0 * t ** 2
    assert np.allclose(savgol(x, 7, 2), x, atol=1e-12)
    assert np.allclose(savgol(x, 7, 2, 1, 1.0 / 30), -2.0 + 10.0 * t, atol=1e-9)
    assert np.allclose(savgol(x, 7, 2, 2, 1.0 / 30), 10.0, atol=1e-6)


def test_bad_windows_are_refused() -> None:
    with pytest.raises(ValueError, match="odd"):
        savgol(np.zeros(10), 4, 2)
    with pytest.raises(ValueError, match="odd"):
        savgol(np.zeros(10), 3, 3)
    with pytest.raises(ValueError, match="fewer than the window"):
        savgol(np.zeros(4), 5, 2)


def test_a_render_does_not_import_scipy_signal(tmp_path: Path) -> None:
    """What the module is for: rendering a PCAL on the built-in library never imports
    scipy.signal, nor scipy.stats through it."""
    pcal = tmp_path / "plan.pcal"
    r = CliRunner().invoke(cli, [str(ROOT / "examples" / "square.padl"), "-o", str(pcal), "-q"])
    assert r.exit_code == 0, r.output
    code = (
        "import sys\n"
        "from padlc import pcal, pipeline\n"
        "rendering = pipeline.render_document(pcal.read(sys.argv[1]))\n"
        "assert 'scipy.signal' not in sys.modules, 'scipy.signal'\n"
        "assert 'scipy.stats' not in sys.modules, 'scipy.stats'\n"
    )
    done = subprocess.run([sys.executable, "-c", code, str(pcal)], capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]

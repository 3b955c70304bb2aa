"""The core's number formatter and version helper, which every stage uses."""

from __future__ import annotations

import math
from importlib.metadata import version

import pytest

from padlc import pcal
from padlc.numbers import fmt_number
from padlc.version import padlc_version


@pytest.mark.parametrize("x, exact, shown", [
    (10, "10", "10"),
    (10.0, "10", "10"),
    (-0.0, "0", "0"),
    (-2.5, "-2.5", "-2.5"),
    (1e-7, "1e-07", "1e-07"),
    (123456789.0, "123456789", "123456789"),     # integral: every digit, also for display
    (1e16, "1e+16", "1e+16"),                    # beyond what a float holds exactly
    (1 / 3, "0.3333333333333333", "0.333333"),
    (0.1 + 0.2, "0.30000000000000004", "0.3"),
    (math.inf, "inf", "inf"),
    (-math.inf, "-inf", "-inf"),
    (math.nan, "nan", "nan"),
])
def test_fmt_number(x: float, exact: str, shown: str) -> None:
    assert fmt_number(x) == exact
    assert fmt_number(x, digits=6) == shown


@pytest.mark.parametrize("x", [0.0, -0.0, 1.0, -2.5, 1e-7, 1e16, 1 / 3, 5e-324, 1.7976931348623157e308])
def test_pcal_writes_finite_numbers_as_the_core_does(x: float) -> None:
    assert pcal.fmt_number(x) == fmt_number(x)
    assert float(fmt_number(x)) == x


def test_padlc_version_is_the_installed_distribution() -> None:
    assert padlc_version() == version("padlc")

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "golden"
MOCAP = ROOT.parent / "shared" / "mocap"


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--update-golden", action="store_true",
                     help="rewrite the expected files of the golden tests from the current output")


@pytest.fixture
def update_golden(request: pytest.FixtureRequest) -> bool:
    return bool(request.config.getoption("--update-golden"))


@pytest.fixture(scope="session", autouse=True)
def _private_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Tests never read or write the user's cache (~/.cache/padlc): one cache for the
    session, so the golden tests run both cold and warm scene loads."""
    import os

    if "PADLC_CACHE" not in os.environ:
        os.environ["PADLC_CACHE"] = str(tmp_path_factory.mktemp("padlc-cache"))
    os.environ.pop("PADLC_NO_CACHE", None)

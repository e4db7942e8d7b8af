"""The tests' helper modules (``tests/_helpers``) are importable by name; progress lines are
off unless a test asks for them."""

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "_helpers"))


@pytest.fixture(autouse=True)
def _no_progress_unless_asked(monkeypatch):
    """The progress bars of the long steps (``launchctl.progress``) start after 2 s; on a slow
    machine a step of a test would then print a line before the one error line a test
    expects. Every test runs with the delay at 10^9 s (no progress at all), and its
    subprocesses inherit it; the tests of the progress lines set it to 0 themselves."""
    if "LAUNCHCTL_PROGRESS_DELAY_S" not in os.environ:
        monkeypatch.setenv("LAUNCHCTL_PROGRESS_DELAY_S", "1e9")

"""Run the ``lvctl`` entry point in-process and capture its exit code and output (the tests'
one CLI runner)."""

from __future__ import annotations

from typing import Any

from launchctl.apps.cli import main


def run_cli(capsys: Any, argv: list[str]) -> tuple[int, str, str]:
    """``(exit code, stdout, stderr)`` of ``lvctl argv``; argparse's own usage errors
    (``SystemExit``) give their code."""
    capsys.readouterr()
    try:
        rc = main(argv)
    except SystemExit as e:
        rc = int(e.code) if e.code is not None else 0
    out, err = capsys.readouterr()
    return rc, out, err

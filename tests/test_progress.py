"""Issue 15: long steps show their progress when stderr is not a terminal.

A real campaign (``lvctl montecarlo run --runs 3 --workers 1``) in a subprocess whose
stderr is a pipe prints progress lines with the count, the rate and the time left
(before, a redirected 20-run campaign printed nothing for 55 s), and none with
``--quiet``. :func:`launchctl.progress.progress_bar` (tqdm) draws a bar on a terminal and
one line every few seconds anywhere else.
"""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from launchctl.progress import progress_bar

LVCTL = [sys.executable, "-m", "launchctl"]
#: one progress line off a terminal, e.g. "campaign S: 3/3 runs (100%), 1.53 runs/s, 00:01 elapsed, 00:00 left"
LINE = re.compile(r"^campaign (?P<name>\S+): (?P<n>\d+)/(?P<total>\d+) runs \(\d+%\), "
                  r"(?P<rate>[0-9.]+|\?) runs/s, (?P<elapsed>\d+:\d\d) elapsed, (?P<left>\d+:\d\d|\?) left$")


def _campaign(tmp_path: Path, *extra: str, delay_s: str = "0") -> subprocess.CompletedProcess[str]:
    # progress is drawn from the start (LAUNCHCTL_PROGRESS_DELAY_S=0): a 3-run campaign may
    # take less than the default 2 s delay on a fast machine
    env = {**os.environ, "LAUNCHCTL_PROGRESS_DELAY_S": delay_s}
    return subprocess.run([*LVCTL, "montecarlo", "run", "--runs", "3", "--workers", "1",
                           "--store", str(tmp_path / "S.sqlite"), *extra],
                          stdin=subprocess.DEVNULL, capture_output=True,  # stderr: a pipe, not a terminal
                          text=True, timeout=600, cwd=tmp_path, env=env)


def test_campaign_progress_lines_on_a_pipe(tmp_path):
    p = _campaign(tmp_path)
    assert p.returncode in (0, 1), p.stderr  # 1: a run failed a requirement; the progress is the same
    assert "\r" not in p.stderr  # lines, not a bar redrawn in place
    lines = [m for m in map(LINE.match, p.stderr.splitlines()) if m]
    assert lines, p.stderr
    assert all(m["name"] == "S" and m["total"] == "3" for m in lines)
    assert lines[0]["n"] == "0" and lines[-1]["n"] == "3"
    # a line with a measured rate and a time left (the last one at least)
    timed = [m for m in lines if m["rate"] != "?" and m["left"] != "?"]
    assert timed and float(timed[-1]["rate"]) > 0
    assert "3/3 runs" in p.stdout  # the summary is still on stdout


def test_campaign_quiet_is_silent(tmp_path):
    p = _campaign(tmp_path, "--quiet")
    assert p.returncode in (0, 1), p.stderr
    assert "runs/s" not in p.stderr and not [ln for ln in p.stderr.splitlines() if LINE.match(ln)]
    assert p.stderr == ""


def test_a_line_every_few_seconds_off_a_terminal():
    out = io.StringIO()  # not a terminal
    t0 = time.perf_counter()
    bar = progress_bar(12, "campaign x", "runs", stream=out, line_interval_s=0.25, delay_s=0.0)
    for _ in range(12):
        time.sleep(0.05)
        bar.update()
    bar.close()
    wall = time.perf_counter() - t0
    lines = out.getvalue().splitlines()
    ms = [LINE.match(ln) for ln in lines]
    assert all(ms), lines
    # >= 0.6 s of work at a line per 0.25 s: the first line, some in between, the last;
    # not one line per update
    assert 3 <= len(lines) <= 2 + wall / 0.25, lines
    assert [m["n"] for m in ms][0] == "0" and ms[-1]["n"] == "12"
    for m in ms[1:]:
        assert 0 < float(m["rate"]) <= 30  # at most 20 runs/s (one per 0.05 s sleep)
        assert m["left"] != "?"
    assert len(set(lines)) == len(lines)  # the closing redraw is not repeated


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_bar_on_a_terminal_and_nothing_when_disabled():
    term = _Terminal()
    bar = progress_bar(4, "campaign x", "runs", stream=term, initial=1, delay_s=0.0)
    for _ in range(3):
        time.sleep(0.12)
        bar.update()
    bar.close()
    text = term.getvalue()
    assert "\r" in text and "4/4" in text and "runs/s" in text and "|" in text
    assert re.search(r"\[\d+:\d\d<\d+:\d\d", text)  # elapsed < time left
    quiet = _Terminal()
    bar = progress_bar(4, "campaign x", "runs", stream=quiet, enabled=False)
    bar.update(4)
    bar.close()
    assert quiet.getvalue() == ""


def test_a_short_step_draws_nothing():
    """A step shorter than the delay (default 2 s) prints nothing: a command that fails at
    once prints its one error line alone (tests/test_exit_codes.py)."""
    for stream in (io.StringIO(), _Terminal()):
        bar = progress_bar(5, "campaign x", "runs", stream=stream, delay_s=2.0)
        bar.update(5)
        bar.close()
        assert stream.getvalue() == ""


def test_target_progress_lines(tmp_path, capsys, monkeypatch):
    """``lvctl target`` (8-12 s of flights) counts its flights with their rate on a
    non-terminal stderr; the solve's length is not known in advance, so no time left."""
    from launchctl.apps import cli

    monkeypatch.setenv("LAUNCHCTL_PROGRESS_DELAY_S", "0")
    rc = cli.main(["target", "--out", str(tmp_path / "p.json")])
    err = capsys.readouterr().err
    assert rc == 0 and (tmp_path / "p.json").is_file()
    lines = [re.match(r"^target: (\d+) flights, ([0-9.]+|\?) flights/s, \d+:\d\d elapsed$", ln)
             for ln in err.splitlines()]
    assert lines and all(lines), err
    assert lines[0][1] == "0" and int(lines[-1][1]) >= 5 and float(lines[-1][2]) > 0

"""Progress of the linearization and of the margin confirmation on a redirected stderr
(issue 15: every step longer than about 2 s shows its count, rate and time left)."""

from __future__ import annotations

import io

from cli_run import run_cli

from launchctl.progress import Steps


def test_steps_bar_is_made_at_the_first_call_with_its_total(monkeypatch):
    import sys

    monkeypatch.setenv("LAUNCHCTL_PROGRESS_DELAY_S", "0")
    buf = io.StringIO()
    monkeypatch.setattr(sys, "stderr", buf)
    with Steps("work", "items") as s:
        for k in range(1, 5):
            s(k, 4)
    text = buf.getvalue()
    assert "work: 4/4 items (100%)" in text and "items/s" in text, text
    with Steps("quiet", "items", enabled=False) as s:
        s(1, 1)
    assert "quiet" not in buf.getvalue()


def test_linearize_shows_its_slices_on_a_redirected_stderr(capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("LAUNCHCTL_PROGRESS_DELAY_S", "0")
    rc, out, err = run_cli(capsys, ["linearize", "--times", "30,60,90", "--out", str(tmp_path / "p.npz")])
    assert rc == 0, err
    assert "linearize: 3/3 slices (100%)" in err and "left" in err, err
    rc, out, err = run_cli(capsys, ["linearize", "--times", "30,60", "--json"])
    assert rc == 0 and "slices" not in err  # --json: one JSON object and nothing on stderr


def test_the_confirmation_counts_its_searches(monkeypatch):
    """``confirm_margins(progress=)`` is called after each search with the total."""
    from launchctl.design.confirm import confirm_margins

    seen = []
    confirm_margins([60.0], laws=["pid"], channels=["x"], kinds=["k_lo"], workers=1,
                    progress=lambda d, n: seen.append((d, n)))
    assert seen == [(1, 1)]

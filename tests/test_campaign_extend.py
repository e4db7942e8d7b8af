"""Extending a campaign (issue 15): ``resume`` with more runs than the store holds keeps the
stored runs and flies the new ones with the seeds of a campaign of that size from the
start, so an extended 5 -> 8 campaign equals an 8-run campaign record for record; a
smaller count is refused, and the configuration must still match."""

from __future__ import annotations

import hashlib
import sqlite3
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

from _campaign_dummy import CONFIG, dummy_run  # noqa: E402

from launchctl.apps.cli import main  # noqa: E402
from launchctl.campaign import CampaignStore, run_campaign, run_seed  # noqa: E402
from launchctl.campaign.store import seed_info  # noqa: E402
from launchctl.errors import ConfigError  # noqa: E402

SEED = 4242


def _records(path: Path) -> list:
    with CampaignStore.open(path) as st:  # verify() on open: the extended store is consistent
        return list(st.runs(histories=True))


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_extended_campaign_equals_full_campaign(tmp_path):
    full = tmp_path / "full.db"
    ext = tmp_path / "ext.db"
    run_campaign(dummy_run, CONFIG, n_runs=8, campaign_seed=SEED, store_path=full, quiet=True)
    run_campaign(dummy_run, CONFIG, n_runs=5, campaign_seed=SEED, store_path=ext, quiet=True)
    first = _records(ext)
    s = run_campaign(dummy_run, CONFIG, n_runs=8, campaign_seed=SEED, store_path=ext, resume=True, quiet=True)
    assert (s.n_runs, s.n_done, s.n_new, s.n_skipped) == (8, 8, 3, 5)
    want, got = _records(full), _records(ext)
    assert [r.index for r in got] == list(range(8))
    assert got == want  # seed, status, metrics, passes and histories, record for record
    for r, w in zip(got, want, strict=True):
        assert r.seed == w.seed == seed_info(run_seed(SEED, r.index))
        assert (r.status, r.result_key()) == (w.status, w.result_key())
    # the first runs kept their stored records (finish times included: not flown again)
    assert [(r.result_key(), r.finished_utc) for r in got[:5]] == [(r.result_key(), r.finished_utc) for r in first]
    with CampaignStore.open(ext) as st:
        assert st.n_runs == 8 and st.verify() == 8 and st.missing_indices() == [] and st.integrity_ok()
    with CampaignStore.open(ext) as st, CampaignStore.open(full) as ref:
        assert st.config_hash == ref.config_hash
    # a resume at the new count runs nothing
    again = run_campaign(dummy_run, CONFIG, n_runs=8, campaign_seed=SEED, store_path=ext, resume=True, quiet=True)
    assert (again.n_new, again.n_skipped) == (0, 8)


def test_extend_refusals_leave_the_store_untouched(tmp_path):
    path = tmp_path / "c.db"
    run_campaign(dummy_run, CONFIG, n_runs=5, campaign_seed=SEED, store_path=path, quiet=True)
    before = _digest(path)
    with pytest.raises(ConfigError, match=r"n_runs=5, got n_runs=3: a campaign cannot be shrunk"):
        run_campaign(dummy_run, CONFIG, n_runs=3, campaign_seed=SEED, store_path=path, resume=True, quiet=True)
    with pytest.raises(ConfigError, match="belongs to another configuration"):
        run_campaign(dummy_run, dict(CONFIG, sigma=2.0), n_runs=8, campaign_seed=SEED, store_path=path,
                     resume=True, quiet=True)
    with pytest.raises(ConfigError, match="campaign_seed"):
        run_campaign(dummy_run, CONFIG, n_runs=8, campaign_seed=SEED + 1, store_path=path, resume=True, quiet=True)
    assert _digest(path) == before
    with CampaignStore.open(path) as st:
        assert st.n_runs == 5 and len(st) == 5
        with pytest.raises(ConfigError, match="n_runs=5, got n_runs=4"):
            st.extend(4)
        with pytest.raises(ConfigError, match="made for n_runs=5, got 6"):  # without extend=True: as before
            st.check_campaign(CONFIG, SEED, 6)
        st.extend(5)  # the same count: nothing written
    assert _digest(path) == before


def test_extend_updates_n_runs_in_one_transaction(tmp_path):
    path = tmp_path / "c.db"
    run_campaign(dummy_run, CONFIG, n_runs=2, campaign_seed=SEED, store_path=path, quiet=True)
    with CampaignStore.open(path) as st:
        st.extend(4)
        assert st.n_runs == 4 and st.missing_indices() == [2, 3]
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        assert con.execute("SELECT n_runs FROM campaign").fetchone()[0] == 4
    finally:
        con.close()
    with CampaignStore.open(path) as st:  # the store as written checks whole
        assert st.n_runs == 4 and st.verify() == 2


def test_cli_extends_a_campaign(tmp_path, capsys):
    store = tmp_path / "mc.sqlite"
    base = ["montecarlo", "run", "--workers", "1", "--store", str(store), "--quiet"]
    assert main([*base[:2], "--runs", "2", *base[2:]]) in (0, 1)
    capsys.readouterr()
    assert main([*base[:2], "--runs", "3", *base[2:], "--resume"]) in (0, 1)
    out = capsys.readouterr().out
    assert "ran 1 new run(s) (skipped 2 already stored)" in out and "3/3 runs" in out
    with CampaignStore.open(store) as st:
        assert st.n_runs == 3 and len(st) == 3
        assert [r.seed for r in st.runs()] == [seed_info(run_seed(st.campaign_seed, i)) for i in range(3)]
    assert main([*base[:2], "--runs", "2", *base[2:], "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "n_runs=3, got n_runs=2" in err, err

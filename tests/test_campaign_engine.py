"""The generic Monte Carlo campaign engine (launchctl.campaign): reproducibility across
serial / process-pool / Dask execution, crash safety (SIGKILL + resume), configuration
checks, bad input, and the statistics against published values."""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

from _campaign_dummy import CONFIG, dummy_run  # noqa: E402

from launchctl.campaign import (  # noqa: E402
    CampaignStore,
    RunFailedError,
    RunRecord,
    clopper_pearson_interval,
    clopper_pearson_lower,
    config_hash,
    percentile_envelopes,
    replay_run,
    run_campaign,
    run_seed,
    summarize,
    zero_failure_runs,
)
from launchctl.errors import ConfigError  # noqa: E402

REPO = TESTS.parent
SEED = 20240611


def _raw_rows(path: Path) -> list[tuple]:
    """Every deterministic column of every run and history, straight from SQLite."""
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        runs = con.execute("SELECT run_index, seed_entropy, status, metrics, passes FROM runs "
                           "ORDER BY run_index").fetchall()
        hist = con.execute("SELECT run_index, name, dtype, n, y_shape, t, y FROM histories "
                           "ORDER BY run_index, name").fetchall()
    finally:
        con.close()
    return runs + hist


def _count(path: Path) -> tuple[int, int]:
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        return con.execute("SELECT COUNT(*), COUNT(DISTINCT run_index) FROM runs").fetchone()
    finally:
        con.close()


def _file_digest(path: Path) -> str:
    """SHA-256 of the store file, with no committed data pending in a WAL side file.

    (The ``-wal``/``-shm`` side files come and go with connections; an empty WAL holds
    nothing, so the store's content is the main file's bytes.)
    """
    wal = path.with_name(path.name + "-wal")
    assert not wal.exists() or wal.stat().st_size == 0
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def serial_store(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("campaign") / "serial.db"
    run_campaign(dummy_run, CONFIG, n_runs=60, campaign_seed=SEED, store_path=path, quiet=True)
    return path


# ----------------------------------------------------------------------- reproducibility
def test_seed_is_spawn_child():
    root = np.random.SeedSequence(SEED).spawn(50)
    for i in (0, 1, 17, 49):
        assert run_seed(SEED, i).generate_state(8).tolist() == root[i].generate_state(8).tolist()
        assert run_seed(SEED, i).spawn_key == root[i].spawn_key == (i,)


def test_serial_pool_and_dask_records_identical(serial_store, tmp_path):
    distributed = pytest.importorskip("distributed")
    pool = tmp_path / "pool.db"
    s_pool = run_campaign(dummy_run, CONFIG, n_runs=60, campaign_seed=SEED, store_path=pool,
                          workers=2, quiet=True)
    assert s_pool.mode == "processes" and s_pool.n_new == 60
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=":0", silence_logs=logging.ERROR) as cluster:
        dask = tmp_path / "dask.db"
        s_dask = run_campaign(dummy_run, CONFIG, n_runs=60, campaign_seed=SEED, store_path=dask,
                              scheduler_address=cluster.scheduler_address, quiet=True)
    assert s_dask.mode == "dask" and s_dask.n_new == 60
    ref = _raw_rows(serial_store)
    assert len(ref) == 120  # 60 runs + 60 histories
    assert _raw_rows(pool) == ref
    assert _raw_rows(dask) == ref
    with CampaignStore.open(serial_store) as a, CampaignStore.open(dask) as b:
        ra, rb = list(a.runs(histories=True)), list(b.runs(histories=True))
    assert ra == rb
    assert [r.metrics["peak"] for r in ra] == [r.metrics["peak"] for r in rb]  # exact floats
    assert s_pool.to_dict()["requirements"] == s_dask.to_dict()["requirements"]


def test_replay_run_bit_for_bit(serial_store):
    summary = summarize(serial_store)
    assert summary.worst_metric == "peak" and len(summary.worst) == 3
    peaks = [w.value for w in summary.worst]
    assert peaks == sorted(peaks, reverse=True)
    with CampaignStore.open(serial_store) as st:
        assert max(r.metrics["peak"] for r in st.runs()) == peaks[0]
        for w in summary.worst:
            stored = st.get(w.index)
            again = replay_run(dummy_run, st, w.index)
            assert again == stored
            assert again.result_key() == stored.result_key()
            t0, y0 = stored.histories["walk"]
            t1, y1 = again.histories["walk"]
            assert y0.dtype == np.float32 and y0.tobytes() == y1.tobytes() and t0.tobytes() == t1.tobytes()
            # the stored seed alone reproduces the draws
            direct = RunRecord.from_result(w.index, w.seed_sequence(),
                                           dummy_run(w.index, w.seed_sequence(), st.config))
            assert direct == stored


def test_summary_counts_from_store(serial_store):
    s = summarize(serial_store)
    with CampaignStore.open(serial_store) as st:
        recs = list(st.runs())
    assert s.n_done == s.n_runs == 60 and s.complete
    for name in ("peak", "mean"):
        k = sum(r.passes[name] for r in recs)
        assert s.requirements[name].passes == k
        assert s.requirements[name].fraction == k / 60
        assert s.requirements[name].lower_bound == clopper_pearson_lower(k, 60, 0.95)
    assert s.all_requirements.passes == sum(r.all_pass for r in recs)
    assert sum(s.status_counts.values()) == 60
    first_failing = summarize(serial_store, worst_metric="no_such_metric")
    assert [w.index for w in first_failing.worst] == [r.index for r in recs if not r.all_pass][:3]
    assert first_failing.notes
    assert "lower 95%" in str(s)
    json.dumps(s.to_dict())  # JSON-able


def test_envelopes_from_store(serial_store):
    grid = np.linspace(0.0, 1.0, 11)
    with CampaignStore.open(serial_store) as st:
        env = st.envelopes("walk", grid, (5, 50, 95))
        ys = np.stack([np.interp(grid, t.astype(float), y.astype(float)) for _, t, y in st.histories("walk")])
    assert env.n_runs == 60 and env.values.shape == (3, 11)
    assert np.allclose(env[50], np.percentile(ys, 50, axis=0))
    assert np.all(env[5] <= env[50]) and np.all(env[50] <= env[95])
    # a run that ends early does not vote after its end
    e = percentile_envelopes([0, 1, 2], [([0, 2], [0, 2]), ([0, 1], [10, 10])], (50,))
    assert e.count.tolist() == [2, 2, 1]
    assert e[50].tolist() == [5.0, 5.5, 2.0]


# ----------------------------------------------------------------------- crash safety
def _start(store: Path, n: int, workers: int, cfg: dict) -> subprocess.Popen:
    code = (f"import sys; sys.path.insert(0, {str(TESTS)!r}); import _campaign_dummy as d; "
            f"d.main({str(store)!r}, {n}, {SEED}, {workers}, {json.dumps(cfg)!r})")
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-c", code], cwd=str(REPO), env=env,
                            start_new_session=True, stderr=subprocess.PIPE)


def _kill_after(proc: subprocess.Popen, store: Path, at_least: int, timeout: float = 30.0) -> int:
    """SIGKILL the campaign process once ``at_least`` runs are in the store."""
    t_end = time.monotonic() + timeout
    try:
        while time.monotonic() < t_end:
            if proc.poll() is not None:
                raise AssertionError(f"campaign exited early: {proc.stderr.read().decode()}")
            if store.exists():
                try:
                    if _count(store)[0] >= at_least:
                        break
                except sqlite3.OperationalError:
                    pass
            time.sleep(0.002)
        else:
            raise AssertionError("the campaign did not write runs in time")
        os.kill(proc.pid, signal.SIGKILL)  # the parent (the only writer) dies mid-campaign
    finally:
        proc.wait(timeout=10)
        try:  # then any pool workers it left (its own process group, started above)
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        if proc.stderr is not None:
            proc.stderr.close()
    return _count(store)[0]


@pytest.mark.parametrize("workers", [1, 2])
def test_sigkill_and_resume_equals_uninterrupted(tmp_path, workers):
    n = 60
    cfg = dict(CONFIG, sleep_s=0.01)
    ref = tmp_path / "ref.db"
    run_campaign(dummy_run, cfg, n_runs=n, campaign_seed=SEED, store_path=ref, workers=2, quiet=True)

    store = tmp_path / "killed.db"
    k1 = _kill_after(_start(store, n, workers, cfg), store, 8)
    assert 8 <= k1 < n, k1
    with CampaignStore.open(store) as st:  # consistent after the kill
        assert st.integrity_ok()
        assert len(st) == len(st.done_indices()) == k1
        for rec in st.runs(histories=True):  # every stored run is whole
            assert set(rec.histories) == {"walk"}
    k2 = _kill_after(_start(store, n, workers, cfg), store, k1 + 8)  # killed again
    assert k1 < k2 < n, (k1, k2)

    s = run_campaign(dummy_run, cfg, n_runs=n, campaign_seed=SEED, store_path=store,
                     resume=True, quiet=True)
    assert s.n_skipped == k2 and s.n_new == n - k2 and s.n_done == n
    assert _count(store) == (n, n)  # no run lost, none doubled
    assert _raw_rows(store) == _raw_rows(ref)
    again = run_campaign(dummy_run, cfg, n_runs=n, campaign_seed=SEED, store_path=store,
                         resume=True, quiet=True)
    assert again.n_new == 0 and again.n_skipped == n


def test_duplicate_write_is_refused(serial_store, tmp_path):
    with CampaignStore.open(serial_store) as st:
        rec = st.get(3)
        before = len(st)
        with pytest.raises(ConfigError, match="already in the store"):
            st.write_run(3, rec)
        with pytest.raises(ConfigError, match="n_runs"):
            st.write_run(60, rec)
        assert len(st) == before
    assert _count(serial_store) == (60, 60)


def test_failing_run_stops_and_resume_completes(tmp_path):
    path = tmp_path / "fail.db"
    cfg = dict(CONFIG, name="fail")
    with pytest.raises(RunFailedError, match="run 4 failed") as info:
        run_campaign(_failing_run, cfg, n_runs=10, campaign_seed=SEED, store_path=path, quiet=True)
    assert info.value.index == 4 and info.value.seed["spawn_key"] == [4]
    assert "boom" in info.value.remote_traceback
    assert _count(path) == (4, 4)
    s = run_campaign(dummy_run, cfg, n_runs=10, campaign_seed=SEED, store_path=path, resume=True,
                     quiet=True)
    assert s.n_skipped == 4 and s.n_done == 10
    with pytest.raises(ConfigError, match="lacks the key 'passes'"):
        run_campaign(_bad_result_run, cfg, n_runs=3, campaign_seed=SEED,
                     store_path=tmp_path / "bad.db", quiet=True)


def _failing_run(index, seed_seq, config):
    if index == 4:
        raise RuntimeError("boom")
    return dummy_run(index, seed_seq, config)


def _bad_result_run(index, seed_seq, config):
    return {"status": "ok", "metrics": {}}


# ----------------------------------------------------------------------- configuration checks
def test_resume_with_another_configuration_leaves_store_untouched(serial_store, tmp_path):
    before = _file_digest(serial_store)
    rows = _raw_rows(serial_store)
    other = dict(CONFIG, sigma=1.5)
    with pytest.raises(ConfigError, match=r"belongs to another configuration \(hash "
                       + config_hash(CONFIG)[:12] + ", expected " + config_hash(other)[:12]):
        run_campaign(dummy_run, other, n_runs=60, campaign_seed=SEED, store_path=serial_store,
                     resume=True, quiet=True)
    with pytest.raises(ConfigError, match="campaign_seed"):
        run_campaign(dummy_run, CONFIG, n_runs=60, campaign_seed=SEED + 1, store_path=serial_store,
                     resume=True, quiet=True)
    with pytest.raises(ConfigError, match="n_runs=60"):  # a campaign extends (--runs N --resume) but never shrinks
        run_campaign(dummy_run, CONFIG, n_runs=59, campaign_seed=SEED, store_path=serial_store,
                     resume=True, quiet=True)
    with pytest.raises(ConfigError, match="already exists"):
        run_campaign(dummy_run, CONFIG, n_runs=60, campaign_seed=SEED, store_path=serial_store,
                     quiet=True)
    with pytest.raises(ConfigError, match="already exists"):
        CampaignStore.create(serial_store, CONFIG, SEED, 60)
    with CampaignStore.open(serial_store) as st:
        with pytest.raises(ConfigError, match="another configuration"):
            st.check_config(other)
        st.check_config(json.loads(json.dumps(CONFIG)))  # same content, other dict: fine
    assert _file_digest(serial_store) == before
    assert _raw_rows(serial_store) == rows


def test_force_overwrites(tmp_path):
    path = tmp_path / "f.db"
    run_campaign(dummy_run, CONFIG, n_runs=5, campaign_seed=1, store_path=path, quiet=True)
    s = run_campaign(dummy_run, dict(CONFIG, sigma=2.0), n_runs=3, campaign_seed=2,
                     store_path=path, force=True, quiet=True)
    assert s.n_runs == 3 and s.n_done == 3 and s.campaign_seed == 2
    with CampaignStore.open(path) as st:
        assert st.config["sigma"] == 2.0 and len(st) == 3


def test_not_a_store(tmp_path):
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"not sqlite at all" * 100)
    with pytest.raises(ConfigError, match="not a campaign store"):
        CampaignStore.open(junk)
    with pytest.raises(ConfigError, match="does not exist"):
        CampaignStore.open(tmp_path / "missing.db")
    assert not (tmp_path / "missing.db").exists()


@pytest.mark.parametrize("kwargs, match", [
    ({"n_runs": -1}, "n_runs must be >= 1"),
    ({"n_runs": 0}, "n_runs must be >= 1"),
    ({"n_runs": 2.5}, "n_runs must be an integer"),
    ({"workers": 0}, "workers must be >= 1"),
    ({"workers": -2}, "workers must be >= 1"),
    ({"workers": True}, "workers must be an integer"),
    ({"campaign_seed": -1}, "campaign_seed must be >= 0"),
    ({"scheduler_address": "localhost:8786"}, "scheduler_address must look like"),
    ({"scheduler_address": "http://host:8786"}, "scheduler_address must look like"),
    ({"scheduler_address": "tcp://host"}, "host:port"),
    ({"scheduler_address": "tcp://host:99999"}, "host:port"),
    ({"scheduler_address": 8786}, "scheduler_address must be an address"),
    ({"scheduler_address": "tcp://127.0.0.1:8786", "workers": 2}, "not both"),
    ({"resume": True, "force": True}, "exclude each other"),
    ({"keep_histories": 3}, "keep_histories"),
    ({"worst_direction": "up"}, "worst_direction"),
    ({"config": {"campaign": {"worst": "peak"}}}, "unknown key"),
    ({"config": {"x": float("nan")}}, "finite"),
    ({"config": [1, 2]}, "config must be a dict"),
])
def test_bad_input(tmp_path, kwargs, match):
    args = {"config": CONFIG, "n_runs": 5, "campaign_seed": 1, "store_path": tmp_path / "x.db",
            "quiet": True}
    args.update(kwargs)
    config = args.pop("config")
    with pytest.raises(ConfigError, match=match):
        run_campaign(dummy_run, config, **args)
    assert not (tmp_path / "x.db").exists()


def test_unpicklable_run_fn_for_pool(tmp_path):
    with pytest.raises(ConfigError, match="picklable"):
        run_campaign(lambda i, s, c: dummy_run(i, s, c), CONFIG, n_runs=2, campaign_seed=1,
                     store_path=tmp_path / "l.db", workers=2, quiet=True)


def test_progress_lines_unless_switched_off(tmp_path, capsys, monkeypatch):
    """stderr is not a terminal under pytest: the progress comes as lines (issue 15: a
    redirected campaign printed nothing), with the count, the rate and the time left
    (drawn from the start: these dummy campaigns last less than the default 2 s delay)."""
    monkeypatch.setenv("LAUNCHCTL_PROGRESS_DELAY_S", "0")
    run_campaign(dummy_run, CONFIG, n_runs=5, campaign_seed=1, store_path=tmp_path / "p.db",
                 progress=True)
    err = capsys.readouterr().err
    assert "5/5 runs (100%)" in err and " runs/s" in err and " left" in err and "\r" not in err
    run_campaign(dummy_run, CONFIG, n_runs=5, campaign_seed=1, store_path=tmp_path / "q.db")
    assert "5/5 runs" in capsys.readouterr().err  # the default: shown
    run_campaign(dummy_run, CONFIG, n_runs=5, campaign_seed=1, store_path=tmp_path / "s.db",
                 progress=False)
    assert capsys.readouterr().err == ""
    run_campaign(dummy_run, CONFIG, n_runs=5, campaign_seed=1, store_path=tmp_path / "r.db",
                 progress=True, quiet=True)
    assert capsys.readouterr().err == ""


def test_keep_histories_selection(tmp_path):
    path = tmp_path / "h.db"
    run_campaign(dummy_run, CONFIG, n_runs=6, campaign_seed=1, store_path=path, quiet=True,
                 keep_histories=[1, 4])
    with CampaignStore.open(path) as st:
        assert [i for i, _, _ in st.histories("walk")] == [1, 4]
        assert st.get(0).histories == {}
        assert replay_run(dummy_run, st, 4) == st.get(4)


# ----------------------------------------------------------------------- statistics
def _binom_tail_ge(k: int, n: int, p: float) -> float:
    return sum(math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(k, n + 1))


def test_zero_failure_table():
    # Success-run theorem n = ceil(ln(1 - C) / ln R) at C = 0.95 (the published table:
    # 59 runs for 95 %, 299 for 99 %, 2995 for 99.9 %); e.g. ln(0.05)/ln(0.999) = 2994.2 ->
    # 2995: "zero failures in 2,995 runs shows 99.9 % reliability at 95 % confidence".
    assert zero_failure_runs(0.95, 0.95) == 59
    assert zero_failure_runs(0.99, 0.95) == 299
    assert zero_failure_runs(0.999, 0.95) == 2995
    assert zero_failure_runs(0.90, 0.95) == 29
    assert zero_failure_runs(0.5, 0.75) == 2  # ln 0.25 / ln 0.5 is 2 up to rounding
    # consistent with the one-sided bound: n passes of n gives (1 - C)^(1/n)
    for r in (0.95, 0.99, 0.999):
        n = zero_failure_runs(r)
        assert clopper_pearson_lower(n, n) >= r > clopper_pearson_lower(n - 1, n - 1)
    assert clopper_pearson_lower(59, 59) == pytest.approx(0.05 ** (1 / 59), rel=1e-15)
    assert clopper_pearson_lower(0, 10) == 0.0


def test_clopper_pearson_textbook_value():
    # k = 8 successes in n = 10: exact 95 % two-sided interval (0.4439, 0.9748), the
    # standard worked example. Independent check from the definition of the bounds (no beta
    # function): the lower bound p_L solves P(X >= 8 | n=10, p_L) = 0.025 and the upper p_U
    # solves P(X <= 8 | n=10, p_U) = 0.025, with the binomial sums written out below.
    lo, hi = clopper_pearson_interval(8, 10, 0.95)
    assert round(lo, 4) == 0.4439 and round(hi, 4) == 0.9748
    assert _binom_tail_ge(8, 10, 0.4439) == pytest.approx(0.025, abs=2e-4)
    assert 1 - _binom_tail_ge(9, 10, 0.9748) == pytest.approx(0.025, abs=2e-3)
    assert _binom_tail_ge(8, 10, lo) == pytest.approx(0.025, rel=1e-9)
    assert 1 - _binom_tail_ge(9, 10, hi) == pytest.approx(0.025, rel=1e-9)
    # one-sided lower bound at 95 %: P(X >= 8 | p) = 0.05
    assert _binom_tail_ge(8, 10, clopper_pearson_lower(8, 10)) == pytest.approx(0.05, rel=1e-9)
    assert clopper_pearson_interval(0, 10) [0] == 0.0 and clopper_pearson_interval(10, 10)[1] == 1.0
    for bad in ((11, 10), (-1, 10), (1, 0)):
        with pytest.raises(ConfigError):
            clopper_pearson_interval(*bad)
    with pytest.raises(ConfigError):
        clopper_pearson_lower(5, 10, confidence=1.0)
    with pytest.raises(ConfigError):
        zero_failure_runs(1.0)

"""Three writers race on one campaign store (issue 18, "single writer").

Each round starts, at once, one ``run`` (a new store), one ``run --force`` (replace it) and
one ``--resume`` of the same campaign, and in every other round SIGKILLs one of them at a
random moment. Whatever the ending, the store left behind must

- pass the whole integrity check (:meth:`CampaignStore.verify`: SQLite's check, the
  schema, every JSON field, every history digest);
- hold exactly the runs that its surviving writer reported (the last writer to finish
  with success reported ``n_done`` runs; a store no writer finished holds what the
  killed or refused ones committed, each run whole);
- and, resumed, give the records of an uninterrupted campaign, run for run.

The refused writers must have been refused with a clear message (another campaign holds
the lock, or the store exists), never an sqlite3 error or a traceback. The default test
run does 3 rounds; the slow set (``make test-slow``) does the issue's 20.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from launchctl.campaign import CampaignStore, run_campaign

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
sys.path.insert(0, str(TESTS))
import _campaign_dummy as dummy  # noqa: E402

sys.path.remove(str(TESTS))

N_RUNS = 24
SEED = 11
CFG = dict(dummy.CONFIG, sleep_s=0.01)
REFUSALS = ("is being written by another campaign", "already exists")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The records of an uninterrupted serial campaign."""
    store = tmp_path_factory.mktemp("ref") / "ref.db"
    run_campaign(dummy.dummy_run, CFG, n_runs=N_RUNS, campaign_seed=SEED, store_path=store, quiet=True)
    with CampaignStore.open(store) as st:
        return list(st.runs())


def _writer(mode: str, store: Path, out: Path) -> subprocess.Popen:
    code = (f"import sys; sys.path.insert(0, {str(TESTS)!r}); import _campaign_dummy as d; "
            f"d.race({mode!r}, {str(store)!r}, {N_RUNS}, {SEED}, {json.dumps(CFG)!r}, {str(out)!r})")
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-c", code], cwd=str(REPO), env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _round(tmp: Path, k: int, reference, rng: random.Random) -> dict:
    store = tmp / f"race{k}.db"
    modes = ["run", "force", "resume"]
    rng.shuffle(modes)  # the start order changes from round to round
    procs = {}
    for m in modes:
        procs[m] = _writer(m, store, tmp / f"race{k}.{m}.json")
        time.sleep(rng.uniform(0.0, 0.15))
    killed = None
    if k % 2 == 1:  # kill one writer at a random moment
        time.sleep(rng.uniform(0.0, 1.5))
        killed = rng.choice(modes)
        procs[killed].send_signal(signal.SIGKILL)
    errs = {}
    for m, p in procs.items():
        _, err = p.communicate(timeout=120)
        errs[m] = err.decode()
        if m != killed or p.returncode != -signal.SIGKILL:  # (the kill may come after it ended)
            assert p.returncode == 0 and "Traceback" not in errs[m], (m, p.returncode, errs[m])
    reports = {}
    for m in modes:
        f = tmp / f"race{k}.{m}.json"
        if f.exists():
            reports[m] = json.loads(f.read_text())
    for m, r in reports.items():
        if r["outcome"] == "refused":
            assert any(x in r["message"] for x in REFUSALS), (m, r["message"])
    ok = sorted((r for r in reports.values() if r["outcome"] == "ok"), key=lambda r: r["t_end"])
    assert ok or killed is not None, reports  # without a kill some writer always finishes
    if store.exists():
        with CampaignStore.open(store) as st:  # opening checks the store whole
            n_stored = st.verify()
            if ok:
                assert n_stored == ok[-1]["n_done"] == N_RUNS, (reports, n_stored)
            recs = list(st.runs())
        stored = {x.index for x in recs}
        assert recs == [r for r in reference if r.index in stored]  # each stored run is whole and right
    else:
        assert not ok and killed is not None, reports  # no store: no writer reported one
    # resumed, the store gives the uninterrupted campaign
    run_campaign(dummy.dummy_run, CFG, n_runs=N_RUNS, campaign_seed=SEED, store_path=store, resume=True,
                 quiet=True)
    with CampaignStore.open(store) as st:
        assert st.verify() == N_RUNS
        assert list(st.runs()) == reference
    return {"killed": killed, "ok": [r["mode"] for r in ok],
            "refused": sorted(m for m, r in reports.items() if r["outcome"] == "refused")}


def _race(tmp_path, reference, rounds: int) -> list[dict]:
    rng = random.Random(20261220)
    return [_round(tmp_path, k, reference, rng) for k in range(rounds)]


def test_three_writers_race_three_rounds(tmp_path, reference):
    endings = _race(tmp_path, reference, 3)
    assert any(e["refused"] for e in endings), endings  # the race did happen: someone was refused


@pytest.mark.slow  # about a minute: the 20 rounds (`make test-slow`)
def test_three_writers_race_twenty_rounds(tmp_path, reference):
    endings = _race(tmp_path, reference, 20)
    print("race endings:", json.dumps(endings))
    assert sum(e["killed"] is not None for e in endings) == 10
    assert any(e["refused"] for e in endings), endings

"""Bounded sizes (issue 18, "Bounded sizes"): ``--runs``, ``--mc-runs``, ``--workers``,
``montecarlo replay --run`` and ``simulation.t_max_s`` have documented upper limits
(docs/cli.md, "Size limits"; docs/vehicle-file.md). Beyond them: exit 2, one stderr line
naming the option and its range, no traceback, nothing allocated or written. Before, a
``--run`` of 10^20 ended in an OverflowError traceback from sqlite3 and a ``t_max_s`` of
10^7 s sized a run's arrays at 119 GiB."""

from __future__ import annotations

import pytest
from cli_run import run_cli as _cli

from launchctl.apps import cli
from launchctl.campaign import CampaignStore
from launchctl.campaign.store import MAX_STORE_RUNS
from launchctl.errors import ConfigError
from launchctl.vehicle.config import MAX_SIM_STEPS, MAX_T_MAX_S, load_vehicle, replace

HUGE = "100000000000000000000"  # 10^20 as an integer




def _one_line(rc: int, err: str, *contains: str) -> None:
    assert rc == 2, (rc, err)
    assert err.strip().count("\n") == 0 and "Traceback" not in err, err
    for c in contains:
        assert c in err, err


#: not an integer: a usage error naming the option and the text
NOT_INT = "invalid int value"


@pytest.mark.parametrize("value, contains", [
    ("1e20", NOT_INT), ("2.5", NOT_INT), ("ten", NOT_INT), (HUGE, f"--runs must be in [1, 1000000], got {HUGE}"),
    ("0", "--runs must be in [1, 1000000], got 0"), ("-3", "got -3"), ("1000001", "got 1000001")])
def test_runs_limit(value, contains, tmp_path, capsys):
    store = tmp_path / "s.db"
    rc, _, err = _cli(capsys, ["montecarlo", "run", "--runs", value, "--store", str(store), "--quiet"])
    _one_line(rc, err, "--runs", contains)
    assert not any(tmp_path.iterdir()), "a store was left behind"


@pytest.mark.parametrize("value, contains", [
    ("1e10", NOT_INT), ("10000000000", "--workers must be in [1, 256], got 10000000000"),
    ("0", "--workers must be in [1, 256], got 0"), ("257", "got 257")])
def test_workers_limit(value, contains, tmp_path, capsys):
    rc, _, err = _cli(capsys, ["montecarlo", "run", "--runs", "2", "--workers", value,
                               "--store", str(tmp_path / "s.db"), "--quiet"])
    _one_line(rc, err, "--workers", contains)
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("argv, contains", [
    (["study", "--out", "S", "--mc-runs", "1e20"], "--mc-runs: " + NOT_INT),
    (["study", "--out", "S", "--mc-runs", HUGE], "--mc-runs must be in [1, 1000000]"),
    (["study", "--out", "S", "--workers", "1e10"], "--workers: " + NOT_INT),
    (["study", "--out", "S", "--workers", "10000000000"], "--workers in [1, 256]"),
    (["margins", "--gains", "G", "--workers", "1e10"], "--workers: " + NOT_INT),
])
def test_other_size_options(argv, contains, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc, _, err = _cli(capsys, argv)
    _one_line(rc, err, contains)
    assert not any(tmp_path.iterdir())


@pytest.fixture(scope="module")
def empty_store(tmp_path_factory):
    """A montecarlo store of 3 runs, none flown (the index checks come before any flight)."""
    from launchctl.verify.montecarlo import campaign_config

    path = tmp_path_factory.mktemp("limits") / "s.db"
    CampaignStore.create(path, campaign_config("pid"), 1, 3).close()
    return path


@pytest.mark.parametrize("value, contains", [
    ("1e20", "--run: " + NOT_INT), (HUGE, f"--run must be in [0, 99999999], got {HUGE}"),
    ("-1", "--run must be in [0, 99999999], got -1"), ("100000000", "--run must be in [0, 99999999]"),
    ("3", "run 3 is not in the store"),
    ("3", "the run index must be in [0, 2] (its 3 runs)"), ("99999999", "the run index must be in [0, 2]"),
])
def test_replay_run_limit(value, contains, empty_store, capsys):
    rc, _, err = _cli(capsys, ["montecarlo", "replay", str(empty_store), "--run", value])
    _one_line(rc, err, contains)


def test_replay_index_bound_matches_the_store_format():
    assert cli.MAX_RUN_INDEX == MAX_STORE_RUNS - 1
    assert cli.MAX_RUNS <= MAX_STORE_RUNS


def test_t_max_limit():
    veh = load_vehicle()
    assert MAX_T_MAX_S == 3600.0 and MAX_SIM_STEPS == 10_000_000
    assert veh.simulation.t_max_s <= MAX_T_MAX_S
    ok = load_vehicle(overrides=["simulation.t_max_s=3600"])
    assert ok.simulation.t_max_s == 3600.0
    with pytest.raises(ConfigError, match=r"simulation.t_max_s must be <= 3600 s .*got 1e\+07"):
        load_vehicle(overrides=["simulation.t_max_s=1e7"])
    with pytest.raises(ConfigError, match=r"simulation.t_max_s must be <= 3600 s .*got 3600.5"):
        replace(veh, simulation=replace(veh.simulation, t_max_s=3600.5))
    # the number of steps: 3000 s at 10 us is 3e8 steps
    with pytest.raises(ConfigError, match=r"t_max_s / simulation.step_s must be <= 1e\+07 steps.* = 3e\+08"):
        load_vehicle(overrides=["simulation.step_s=1e-5"])
    assert load_vehicle(overrides=["simulation.step_s=1e-4", "simulation.t_max_s=1000"]).simulation.step_s == 1e-4


@pytest.mark.parametrize("argv", [
    ["simulate", "--set", "simulation.t_max_s=1e7", "--until", "impact"],
    ["montecarlo", "run", "--runs", "2", "--store", "s.db", "--set", "simulation.t_max_s=1e7"],
])
def test_t_max_limit_on_the_command_line(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc, out, err = _cli(capsys, argv)
    _one_line(rc, err, "simulation.t_max_s must be <= 3600 s")
    assert not any(tmp_path.iterdir())


def test_limits_are_documented():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    text = (root / "docs" / "cli.md").read_text(encoding="utf-8")
    assert "## Size limits" in text
    for s in ("1 to 1,000,000", "1 to 256", "at most 99,999,999", "at most 3600 s and 10,000,000 steps"):
        assert s in text, s
    assert "`simulation.t_max_s` <= 3600 s" in (root / "docs" / "vehicle-file.md").read_text(encoding="utf-8")


@pytest.mark.parametrize("value", ["1e-300", "0", "0.001", "101", "nan", "inf"])
def test_history_rate_limit(value, tmp_path, capsys):
    """--history-rate-hz 1e-300 used to end the first run in an IndexError (a step of 10^302 samples)."""
    rc, _, err = _cli(capsys, ["montecarlo", "run", "--runs", "1", "--store", str(tmp_path / "s.db"), "--quiet",
                               "--history-rate-hz", value])
    _one_line(rc, err, "--history-rate-hz must be in [0.01, 100] Hz")
    assert not any(tmp_path.iterdir())
    from launchctl.verify.montecarlo import campaign_config

    with pytest.raises(ConfigError, match=r"history_rate_hz must be in \[0.01, 100\] Hz"):
        campaign_config("pid", history_rate_hz=float(value))


# ------------------------------------------------------------------ histories grow by chunks
def test_histories_grow_by_chunks_not_for_t_max():
    """A flight to an event is not recorded into arrays sized for ``t_max`` (issue 18: they
    grow by chunks). Open loop to apogee (628.7 s) with t_max = 3600 s at 100 Hz: sizing
    for t_max would allocate 360,002 rows up front; the chunked histories peak well below
    (first chunk: the burn + 120 s, then 65,536-step chunks)."""
    import tracemalloc

    import numpy as np

    from launchctl.core import model as M
    from launchctl.flight.sim import simulate

    veh = load_vehicle()
    veh = replace(veh, simulation=replace(veh.simulation, t_max_s=3600.0))
    simulate(veh, until=1.0)  # compiled before measuring
    row_bytes = 8 * (1 + M.N_STATE + M.N_AUX + 3 + 6)
    full = (int(3600.0 / veh.simulation.step_s) + 2) * row_bytes
    tracemalloc.start()
    try:
        r = simulate(veh, until="apogee")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert r.status == "done" and r.t[-1] == pytest.approx(628.74, abs=0.02)
    assert np.all(np.diff(r.t) > 0) and r.x.shape == (len(r.t), M.N_STATE)
    assert peak < 0.7 * full, (peak / 2**20, full / 2**20)  # MiB


def test_chunked_flight_equals_one_call(monkeypatch):
    """The chunks carry every state: the same open-loop flight to apogee in 1,000-step
    chunks equals the flight in one chunk to round-off (1e-12 relative), event for event."""
    import numpy as np

    import launchctl.flight.sim as S

    veh = load_vehicle()
    a = S.simulate(veh, until="apogee")
    monkeypatch.setattr(S, "FIRST_CHUNK_AFTER_BURNOUT_S", -200.0)  # a first chunk of 40 s
    monkeypatch.setattr(S, "CHUNK_STEPS", 1000)
    b = S.simulate(veh, until="apogee")
    assert a.t.shape == b.t.shape and a.status == b.status
    scale = np.abs(a.x).max(axis=0) + 1e-300
    assert np.max(np.abs(a.x - b.x) / scale) < 1e-12
    assert np.max(np.abs(a.t - b.t)) < 1e-9
    for k in ("burnout_time_s", "apogee_time_s", "apogee_m"):
        assert b.events[k] == pytest.approx(a.events[k], rel=1e-12), k


def test_noise_drawn_as_the_flight_goes_equals_one_draw():
    """The plant noise of a flight is drawn by chunks (issue 18: nothing sized for t_max);
    the rows are those of one draw for the whole horizon, bit for bit, with the turbulence
    stream and the Gauss-Markov filter carried across the chunks."""
    import numpy as np

    from launchctl.flight.sim import NoiseStream, draw_noise

    veh = load_vehicle()
    veh = replace(veh, wind=replace(veh.wind, turbulence_sigma_mps=2.0))
    one = draw_noise(veh, 5000, 7)
    s = NoiseStream(veh, 7, 10)
    for n in (11, 37, 900, 2000, 5000):
        rows = s.ensure(n)
        assert rows.shape[0] >= n
    assert np.array_equal(s.rows[:5000], one)
    assert np.any(one[:, 13:18] != 0) and np.all(one[:, 10:13] == 0)

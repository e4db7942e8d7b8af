"""Replay of one run of a Monte Carlo campaign store: fly it again alone and compare.

A workflow (it flies and returns a result); the report layer formats the result
(:func:`launchctl.outputs.montecarlo_report.replay_summary`) and the caller writes any
recording (:func:`launchctl.outputs.rerun_log.write_verification_rrd`). The run is rebuilt
from the inputs the store embeds (:func:`launchctl.verify.montecarlo.campaign_inputs`) and its
stored seed, so a copied store replays bit for bit without any of its input files.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from launchctl.campaign import CampaignStore, RunRecord, replay_run
from launchctl.errors import ConfigError
from launchctl.verify.montecarlo import STORE_KIND, SUMMARY_KEYS, dispersed_flight, run_one


@dataclass(frozen=True)
class StoredRunReplay:
    """One stored run flown again (:func:`replay_stored_run`).

    Attributes
    ----------
    index : int
        The run's index in the store.
    stored, replayed : RunRecord
        The record in the store and the one just flown (histories included when the store
        keeps them).
    differences : list of str
        What differs between them, in words (empty: bit for bit the same).
    config : dict
        The store's campaign configuration.
    recording : VerificationRun or None
        With ``recording=True``, the run flown once more with the flight computer's
        diagnostics for a Rerun recording (its metrics are compared in
        :attr:`recording_identical`).
    """

    index: int
    stored: RunRecord
    replayed: RunRecord
    differences: list[str]
    config: dict[str, Any]
    recording: Any = None

    @property
    def identical(self) -> bool:
        """Status, metrics, passes, seed and histories bit for bit the stored ones."""
        return self.replayed == self.stored and not self.differences

    @property
    def recording_identical(self) -> bool | None:
        """The recording flight's headline metrics equal the stored ones (None: no recording)."""
        if self.recording is None:
            return None
        m = self.recording.metrics
        got = {k: (float(m[k]) if m.get(k) is not None and math.isfinite(float(m[k])) else None)
               for k in SUMMARY_KEYS}
        keys = ("max_angle_error_deg", "max_alpha_deg", "max_lift_N", "max_abs_x_m", "burnout_altitude_m")
        return all(got.get(k) == self.stored.metrics.get(k) for k in keys)


def open_store(store_path: str | Path) -> CampaignStore:
    """Open a Monte Carlo campaign store, refusing a store of another kind.

    Parameters
    ----------
    store_path : str or pathlib.Path
        The store (SQLite file).

    Returns
    -------
    CampaignStore
        The open store (close it, or use it as a context manager).

    Raises
    ------
    ConfigError
        When the file is not a ``launchctl.montecarlo`` store (or not a store).
    """
    st = CampaignStore.open(store_path)
    kind = st.config.get("kind")
    if kind != STORE_KIND:
        st.close()
        raise ConfigError(f"{str(store_path)!r} is not a launchctl.montecarlo campaign store "
                          f"(its configuration kind is {kind!r})")
    return st


def replay_stored_run(store_path: str | Path, index: int, *, recording: bool = False) -> StoredRunReplay:
    """Fly run ``index`` of a store again alone and compare it with the stored record.

    Parameters
    ----------
    store_path : str or pathlib.Path
        A Monte Carlo campaign store (only read).
    index : int
        Run index, in [0, runs in the store).
    recording : bool, optional
        Also fly the run with the flight computer's diagnostics, for a Rerun recording
        (:attr:`StoredRunReplay.recording`; the caller writes it).

    Returns
    -------
    StoredRunReplay
        The stored and the replayed record, their differences and the configuration.

    Raises
    ------
    ConfigError
        For an index that is not an integer >= 0 or not in the store, or a file that is not a
        Monte Carlo campaign store.
    """
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise ConfigError(f"run index must be an integer >= 0, got {index!r}")
    with open_store(store_path) as st:
        if index >= st.n_runs:
            raise ConfigError(f"run {index} is not in the store {str(store_path)!r}: the run index must be in "
                              f"[0, {st.n_runs - 1}] (its {st.n_runs} runs)")
        stored = st.get(index, histories=True)
        cfg = st.config
        rec = replay_run(run_one, st, index, histories=bool(stored.histories))
    if not stored.histories:
        rec.histories = None
    run = dispersed_flight(cfg, stored.seed_sequence(), diagnostics=True)[0] if recording else None
    return StoredRunReplay(index, stored, rec, differences(stored, rec), cfg, run)


def differences(a: RunRecord, b: RunRecord) -> list[str]:
    """What differs between two run records, in words.

    Parameters
    ----------
    a, b : RunRecord
        The stored and the replayed record.

    Returns
    -------
    list of str
        ``status 'done' -> 'lost_control'``, ``seed``, ``metric K: A -> B``, ``requirement K:
        A -> B`` and ``history K`` items (histories compared bit for bit); empty when equal.
    """
    d = []
    if a.status != b.status:
        d.append(f"status {a.status!r} -> {b.status!r}")
    if a.seed != b.seed:
        d.append("seed")
    for k in sorted(set(a.metrics) | set(b.metrics)):
        va, vb = a.metrics.get(k), b.metrics.get(k)
        if json.dumps(va, allow_nan=True) != json.dumps(vb, allow_nan=True):
            d.append(f"metric {k}: {va!r} -> {vb!r}")
    for k in sorted(set(a.passes) | set(b.passes)):
        if a.passes.get(k) != b.passes.get(k):
            d.append(f"requirement {k}: {a.passes.get(k)} -> {b.passes.get(k)}")
    if a.histories and b.histories:
        for k in sorted(set(a.histories) | set(b.histories)):
            ha, hb = a.histories.get(k), b.histories.get(k)
            if ha is None or hb is None or ha[0].tobytes() != hb[0].tobytes() or ha[1].tobytes() != hb[1].tobytes():
                d.append(f"history {k}")
    return d

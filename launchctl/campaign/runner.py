"""Run a reproducible Monte Carlo campaign: serial, on a local process pool or on Dask.

The run function
----------------
``run_fn(index: int, seed_seq: numpy.random.SeedSequence, config: dict) -> dict`` is a
top-level (picklable) function. It draws all its randomness from ``seed_seq`` (e.g.
``np.random.default_rng(seed_seq)``, or ``seed_seq.spawn(k)`` for independent streams)
and returns::

    {"status": str,                         # its own meaning, e.g. "burnout", "impact"
     "metrics": {name: number | str | bool | None, ...},
     "passes": {requirement: bool, ...},
     "histories": {name: (t, y), ...}}      # optional; t (N,), y (N,) or (N, K)

``config`` is the campaign configuration *as stored* (the canonical JSON read back: tuples
become lists), identical in every mode and on replay.

Seeds
-----
Run ``i`` gets ``SeedSequence(campaign_seed, spawn_key=(i,))``, which is the same object as
``SeedSequence(campaign_seed).spawn(n_runs)[i]``; it depends on neither the number of runs,
nor the execution mode, nor the order in which runs finish. A run's record is therefore
bit-identical however the campaign is run, and :func:`replay_run` recomputes any one run
alone from the seed stored with it. It is also why a campaign can be extended: resuming a
store of ``n`` runs with ``n_runs=m > n`` keeps the ``n`` stored runs and flies runs ``n ..
m-1`` with the seeds of an ``m``-run campaign, whose records it then equals.

Execution
---------
``workers=1``: in this process. ``workers=N``: a :class:`concurrent.futures.ProcessPoolExecutor`
of N processes (``forkserver`` start method where available, else ``spawn``).
``scheduler_address="tcp://host:8786"`` (or a :class:`distributed.Client`): a Dask cluster
(``client.submit`` / ``as_completed``; the run function's module must be importable on the
workers). In every mode only this (parent) process writes the store, one transaction per
finished run, and only a bounded window of runs is in flight (``4 x`` the worker count), so
neither the pending tasks nor the results grow with the number of runs.

Engine options in the configuration
-----------------------------------
An optional ``config["campaign"]`` table (part of the configuration and its hash) holds the
engine's own options: ``worst_metric`` (metric ranking the worst runs), ``worst_direction``
(``"max"``: a larger value is worse, the default; ``"min"``: a smaller one) and ``n_worst``
(how many worst runs the summary lists, default 5). The keyword arguments of the same names
override them.
"""

from __future__ import annotations

import heapq
import json
import math
import multiprocessing
import numbers
import pickle
import re
import time
import traceback
import uuid
import warnings
from collections import Counter
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from launchctl import interrupt
from launchctl.campaign.stats import clopper_pearson_lower
from launchctl.campaign.store import (
    CampaignStore,
    RunRecord,
    StoreLock,
    canonical_json,
    config_hash,
    run_seed,
    seed_from_info,
    seed_info,
    store_exists_error,
)
from launchctl.errors import ConfigError, SimulationError
from launchctl.progress import progress_bar

__all__ = [
    "CampaignSummary",
    "RequirementStats",
    "RunFailedError",
    "WorstRun",
    "campaign_options",
    "replay_run",
    "run_campaign",
    "summarize",
]

RunFn = Callable[[int, np.random.SeedSequence, dict[str, Any]], Mapping[str, Any]]

_OPTION_KEYS = ("worst_metric", "worst_direction", "n_worst")
_SCHEMES = ("tcp", "tls", "inproc", "ucx", "ws", "wss")
_HOSTPORT = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):([0-9]{1,5})$")


class RunFailedError(SimulationError):
    """A run function raised (or its worker died); the campaign stopped.

    Every run finished before it is in the store; fix the cause and resume. The failing
    run replays alone with :func:`replay_run` or ``run_fn(index, seed_sequence, config)``.

    Attributes: ``index``, ``seed`` (the seed dict as stored), ``remote_traceback`` (text).
    """

    def __init__(self, message: str, index: int, seed: dict[str, Any], remote_traceback: str = "") -> None:
        super().__init__(message)
        self.index = index
        self.seed = seed
        self.remote_traceback = remote_traceback

    def __str__(self) -> str:
        s = super().__str__()
        return f"{s}\n--- traceback of the run ---\n{self.remote_traceback}" if self.remote_traceback else s


# ----------------------------------------------------------------------- one run (any process)
_Outcome = tuple[str, Any, str, str]  # ("ok", RunRecord, "", "") or (kind, index, message, tb)

_WORKER: dict[str, Any] = {}


def _execute(run_fn: RunFn, index: int, seed: dict[str, Any], config: dict[str, Any],
             keep: bool) -> _Outcome:
    """Run one run and turn its result into a record; exceptions come back as text."""
    try:
        ss = seed_from_info(seed)
        t0 = time.perf_counter()
        result = run_fn(index, ss, config)
        wall = time.perf_counter() - t0
        rec = RunRecord.from_result(index, seed, result, wall_s=wall, keep_histories=keep)
        return ("ok", rec, "", "")
    except ConfigError as exc:
        return ("config", index, exc.message, traceback.format_exc())
    except Exception as exc:  # noqa: BLE001 - reported to the parent with its traceback
        return ("run", index, f"{type(exc).__name__}: {exc}", traceback.format_exc())


def _worker_init(run_fn: RunFn, config: dict[str, Any]) -> None:
    from launchctl.lifeline import die_with_parent

    die_with_parent()  # a worker never outlives the campaign's process (SIGKILL of lvctl)
    _WORKER["run_fn"] = run_fn
    _WORKER["config"] = config


def _worker_run(index: int, seed: dict[str, Any], keep: bool) -> _Outcome:
    return _execute(_WORKER["run_fn"], index, seed, _WORKER["config"], keep)


# ----------------------------------------------------------------------- options
def campaign_options(config: Mapping[str, Any], *, worst_metric: str | None = None,
                     worst_direction: str | None = None, n_worst: int | None = None) -> dict[str, Any]:
    """The engine options: ``config["campaign"]`` overridden by the non-None arguments.

    Parameters
    ----------
    config : mapping
        The campaign configuration; its optional ``campaign`` table holds the keys below.
    worst_metric : str, optional
        Metric name the worst runs are ranked by (default: none, the first failing runs).
    worst_direction : str, optional
        ``max`` (default: the largest value is the worst) or ``min``.
    n_worst : int, optional
        How many worst runs to keep, >= 0 (default 5).

    Returns
    -------
    dict
        ``worst_metric``, ``worst_direction`` and ``n_worst``, validated.

    Raises
    ------
    ConfigError
        For a ``campaign`` entry that is not a table, an unknown key, or a bad value.
    """
    raw = config.get("campaign", {}) if isinstance(config, Mapping) else {}
    if not isinstance(raw, Mapping):
        raise ConfigError(f"campaign must be a table of {list(_OPTION_KEYS)}, got {type(raw).__name__}")
    unknown = sorted(set(raw) - set(_OPTION_KEYS))
    if unknown:
        raise ConfigError(f"campaign has unknown key(s) {unknown} (allowed: {list(_OPTION_KEYS)})")
    opts = {"worst_metric": raw.get("worst_metric"), "worst_direction": raw.get("worst_direction", "max"),
            "n_worst": raw.get("n_worst", 5)}
    for k, v in (("worst_metric", worst_metric), ("worst_direction", worst_direction), ("n_worst", n_worst)):
        if v is not None:
            opts[k] = v
    m = opts["worst_metric"]
    if m is not None and (not isinstance(m, str) or not m):
        raise ConfigError(f"campaign.worst_metric must be a metric name, got {m!r}")
    if opts["worst_direction"] not in ("max", "min"):
        raise ConfigError(f"campaign.worst_direction must be 'max' or 'min', got {opts['worst_direction']!r}")
    nw = opts["n_worst"]
    if isinstance(nw, bool) or not isinstance(nw, numbers.Integral) or nw < 0:
        raise ConfigError(f"campaign.n_worst must be an integer >= 0, got {nw!r}")
    opts["n_worst"] = int(nw)
    return opts


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigError(f"{name} must be an integer, got {value!r}")
    if int(value) < minimum:
        raise ConfigError(f"{name} must be >= {minimum}, got {int(value)}")
    return int(value)


def _check_address(address: str) -> str:
    a = address.strip()
    scheme, sep, rest = a.partition("://")
    if not sep or scheme not in _SCHEMES or not rest:
        raise ConfigError(f"scheduler_address must look like 'tcp://host:8786' "
                          f"(schemes {', '.join(_SCHEMES)}), got {address!r}")
    if scheme in ("tcp", "tls", "ws", "wss"):
        mt = _HOSTPORT.match(rest.rstrip("/"))
        if mt is None or not (1 <= int(mt.group(2)) <= 65535):
            raise ConfigError(f"scheduler_address must be {scheme}://host:port with a port in "
                              f"1..65535, got {address!r}")
    return a


# ----------------------------------------------------------------------- summary
@dataclass(frozen=True)
class RequirementStats:
    """Pass count of one requirement over the runs in the store.

    ``lower_bound``: one-sided Clopper-Pearson lower bound on the pass probability at
    ``confidence``. A run without this requirement in its ``passes`` counts as failing it.
    """

    name: str
    passes: int
    n: int
    fraction: float
    lower_bound: float
    confidence: float

    def to_dict(self) -> dict[str, Any]:
        """The statistics as plain data.

        Returns
        -------
        dict
            ``passes``, ``n``, ``fraction``, ``lower_bound`` and ``confidence`` (the name is
            the key it is stored under).
        """
        return {"passes": self.passes, "n": self.n, "fraction": self.fraction,
                "lower_bound": self.lower_bound, "confidence": self.confidence}


@dataclass(frozen=True)
class WorstRun:
    """One of the worst runs, with what is needed to replay it alone."""

    index: int
    seed: dict[str, Any]
    status: str
    value: Any
    failed: list[str]

    def seed_sequence(self) -> np.random.SeedSequence:
        """The run's seed, rebuilt from its stored form.

        Returns
        -------
        numpy.random.SeedSequence
            The seed to replay the run with (:func:`replay_run`).
        """
        return seed_from_info(self.seed)

    def to_dict(self) -> dict[str, Any]:
        """The run as plain data.

        Returns
        -------
        dict
            ``index``, ``seed`` (entropy and spawn key), ``status``, ``value`` (of the worst
            metric) and ``failed`` (requirement names).
        """
        return {"index": self.index, "seed": self.seed, "status": self.status,
                "value": self.value, "failed": self.failed}


@dataclass
class CampaignSummary:
    """What a campaign found, computed from the store (not from memory).

    ``requirements`` maps each requirement name (the union over the runs) to its
    :class:`RequirementStats`; ``all_requirements`` counts the runs that met every one.
    ``worst`` lists the worst runs by ``worst_metric`` (non-numeric, missing or
    non-finite values rank worst) or, without a metric, the first failing runs in index
    order. ``n_new``/``n_skipped``/``wall_s``/``mode``/``workers`` describe the call that
    made the summary (zero/None for :func:`summarize`).
    """

    store_path: str
    name: str
    config_hash: str
    campaign_seed: int
    n_runs: int
    n_done: int
    status_counts: dict[str, int]
    requirements: dict[str, RequirementStats]
    all_requirements: RequirementStats
    confidence: float
    worst_metric: str | None
    worst_direction: str
    worst: list[WorstRun]
    run_wall_s_total: float
    n_new: int = 0
    n_skipped: int = 0
    wall_s: float = 0.0
    mode: str | None = None
    workers: int | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return self.n_done == self.n_runs

    def to_dict(self) -> dict[str, Any]:
        """The summary as plain (JSON-ready) data.

        Returns
        -------
        dict
            Every field (requirement statistics and worst runs as their ``to_dict``) and
            ``complete``.
        """
        return {"store_path": self.store_path, "name": self.name, "config_hash": self.config_hash,
                "campaign_seed": self.campaign_seed, "n_runs": self.n_runs, "n_done": self.n_done,
                "complete": self.complete, "status_counts": self.status_counts,
                "requirements": {k: v.to_dict() for k, v in self.requirements.items()},
                "all_requirements": self.all_requirements.to_dict(), "confidence": self.confidence,
                "worst_metric": self.worst_metric, "worst_direction": self.worst_direction,
                "worst": [w.to_dict() for w in self.worst], "run_wall_s_total": self.run_wall_s_total,
                "n_new": self.n_new, "n_skipped": self.n_skipped, "wall_s": self.wall_s,
                "mode": self.mode, "workers": self.workers, "notes": self.notes}

    def __str__(self) -> str:
        from launchctl.tables import Column, Table

        c = int(round(100 * self.confidence))
        lines = [f"campaign {self.name!r}: {self.n_done}/{self.n_runs} runs "
                 f"(seed {self.campaign_seed}, config {self.config_hash[:12]})",
                 "status: " + ", ".join(f"{k} {v}" for k, v in sorted(self.status_counts.items()))]
        t = Table([Column("requirement"), Column("pass"), Column("n"), Column("fraction"), Column(f"lower {c}%")])
        for r in [*self.requirements.values(), self.all_requirements]:
            t.add_row([r.name, r.passes, r.n, r.fraction, r.lower_bound])
        lines.append(t.render())
        if self.worst:
            by = f"by {self.worst_metric} ({self.worst_direction})" if self.worst_metric else "first failing"
            lines.append(f"worst runs {by}:")
            wt = Table([Column("run"), Column("value", align=">"), Column("status"), Column("failed"), Column("seed")],
                       indent="  ")
            for w in self.worst:
                value = w.value if isinstance(w.value, int | float | None) else repr(w.value)
                wt.add_row([w.index, value, w.status, ",".join(w.failed) or "-", json.dumps(w.seed)])
            lines.append(wt.render())
        lines.extend(f"note: {n}" for n in self.notes)
        return "\n".join(lines)


def _badness(value: Any, direction: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.inf
    v = float(value)
    if not math.isfinite(v):
        return math.inf if math.isnan(v) or (v > 0) == (direction == "max") else -math.inf
    return v if direction == "max" else -v


def summarize(store: CampaignStore | str | Path, *, worst_metric: str | None = None,
              worst_direction: str | None = None, n_worst: int | None = None,
              confidence: float = 0.95) -> CampaignSummary:
    """Summary of the runs in a store (one streaming pass; memory independent of n).

    Parameters
    ----------
    store : CampaignStore or str or Path
        An open store, or the path of one (opened and closed here).
    worst_metric, worst_direction, n_worst : optional
        Override the store configuration's ranking of the worst runs
        (:func:`campaign_options`).
    confidence : float, optional
        Confidence of the Clopper-Pearson lower bounds (default 0.95).

    Returns
    -------
    CampaignSummary
        Status counts, per-requirement statistics, the worst runs and the runs' total wall
        time; the call's own counters (``n_new``, ``wall_s``, ...) are zero or None.
    """
    own = not isinstance(store, CampaignStore)
    st = CampaignStore.open(store) if not isinstance(store, CampaignStore) else store
    try:
        opts = campaign_options(st.config, worst_metric=worst_metric,
                                worst_direction=worst_direction, n_worst=n_worst)
        metric, direction, nw = opts["worst_metric"], opts["worst_direction"], opts["n_worst"]
        n = 0
        statuses: Counter[str] = Counter()
        pass_counts: Counter[str] = Counter()
        names: dict[str, None] = {}
        all_ok_by_keys: Counter[frozenset[str]] = Counter()
        heap: list[tuple[float, int, WorstRun]] = []
        first_failing: list[WorstRun] = []
        metric_seen = False
        wall = 0.0
        for rec in st.runs():
            n += 1
            wall += rec.wall_s
            statuses[rec.status] += 1
            for k, v in rec.passes.items():
                names.setdefault(k, None)
                if v:
                    pass_counts[k] += 1
            if rec.passes and all(rec.passes.values()):
                all_ok_by_keys[frozenset(rec.passes)] += 1
            if metric is not None and nw > 0:
                value = rec.metrics.get(metric)
                metric_seen = metric_seen or metric in rec.metrics
                item = (_badness(value, direction), -rec.index,
                        WorstRun(rec.index, rec.seed, rec.status, value, rec.failed))
                if len(heap) < nw:
                    heapq.heappush(heap, item)
                elif item[:2] > heap[0][:2]:
                    heapq.heapreplace(heap, item)
            if len(first_failing) < nw and not rec.all_pass:
                first_failing.append(WorstRun(rec.index, rec.seed, rec.status,
                                              rec.metrics.get(metric) if metric else None, rec.failed))
        notes: list[str] = []
        if metric is not None and not metric_seen and n:
            notes.append(f"worst_metric {metric!r} is not a metric of any run; "
                         "the worst runs listed are the first failing ones")
        if metric is not None and metric_seen:
            worst = [w for _, _, w in sorted(heap, key=lambda it: (-it[0], -it[1]))]
        else:
            worst = first_failing
        c = float(confidence)

        def stats(name: str, k: int) -> RequirementStats:
            return RequirementStats(name, k, n, k / n if n else math.nan,
                                    clopper_pearson_lower(k, n, c) if n else 0.0, c)

        reqs = {k: stats(k, pass_counts[k]) for k in names}
        all_names = frozenset(names)
        n_all = all_ok_by_keys.get(all_names, 0) if all_names else 0
        return CampaignSummary(
            store_path=str(st.path), name=st.name, config_hash=st.config_hash,
            campaign_seed=st.campaign_seed, n_runs=st.n_runs, n_done=n,
            status_counts=dict(sorted(statuses.items())), requirements=reqs,
            all_requirements=stats("(all requirements)", n_all), confidence=c,
            worst_metric=metric if metric_seen else None, worst_direction=direction,
            worst=worst, run_wall_s_total=wall, notes=notes)
    finally:
        if own:
            st.close()


# ----------------------------------------------------------------------- execution modes
def _serial(run_fn: RunFn, config: dict[str, Any], jobs: Iterable[tuple[int, dict[str, Any], bool]]) -> Iterator[_Outcome]:
    for index, seed, keep in jobs:
        interrupt.check()  # a Ctrl-C that compiled code dropped stops before the next run
        yield _execute(run_fn, index, seed, config, keep)


def _pool(run_fn: RunFn, config: dict[str, Any], jobs: Iterator[tuple[int, dict[str, Any], bool]],
          workers: int, mp_context: str) -> Iterator[_Outcome]:
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    from launchctl.lifeline import pool_context

    ctx = pool_context(mp_context)  # the fork server, too, dies with this process
    ex = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init,
                             initargs=(run_fn, config))
    window = 4 * workers
    pending: dict[Future[_Outcome], tuple[int, dict[str, Any]]] = {}
    clean = False
    try:
        def fill() -> None:
            while len(pending) < window:
                job = next(jobs, None)
                if job is None:
                    return
                pending[ex.submit(_worker_run, *job)] = (job[0], job[1])

        fill()
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=lambda f: pending[f][0]):
                index, seed = pending.pop(fut)
                try:
                    out = fut.result()
                except BrokenProcessPool as exc:
                    out = ("run", index, f"a worker process died ({exc})", "")
                yield out
            fill()
        clean = True
    finally:
        if clean:
            ex.shutdown(wait=True)
        else:  # an error or an interrupt: drop the queued runs, stop the workers now
            procs = list(getattr(ex, "_processes", {}).values())
            ex.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                if p.is_alive():
                    p.terminate()
            for p in procs:
                p.join(timeout=5)


def _dask(run_fn: RunFn, config: dict[str, Any], jobs: Iterator[tuple[int, dict[str, Any], bool]],
          client: Any) -> Iterator[_Outcome]:
    from distributed import as_completed

    try:
        threads = sum(client.nthreads().values())
    except Exception:  # noqa: BLE001 - only sizes the window
        threads = 1
    window = max(4, 4 * threads)
    cfg = client.scatter([config], broadcast=True, hash=False)[0]  # a list: one future
    token = uuid.uuid4().hex[:8]
    ac = as_completed(loop=client.loop)
    meta: dict[str, tuple[int, dict[str, Any]]] = {}
    live: dict[str, Any] = {}

    def submit_one() -> bool:
        job = next(jobs, None)
        if job is None:
            return False
        index, seed, keep = job
        fut = client.submit(_execute, run_fn, index, seed, cfg, keep, pure=False,
                            key=f"campaign-{token}-run-{index}")
        meta[fut.key] = (index, seed)
        live[fut.key] = fut
        ac.add(fut)
        return True

    try:
        for _ in range(window):
            if not submit_one():
                break
        for fut in ac:
            index, seed = meta.pop(fut.key)
            live.pop(fut.key, None)
            try:
                out = fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: the task crashed workers
                out = ("run", index, f"Dask task failed: {type(exc).__name__}: {exc}", "")
            fut.release()
            yield out
            submit_one()
    finally:
        if live:
            client.cancel(list(live.values()))
        try:
            client.cancel(cfg)
        except Exception:  # noqa: BLE001 - best effort clean-up
            pass


def _connect(address: str, timeout_s: float) -> Any:
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - distributed is a test dependency
        raise ConfigError("scheduler_address needs the 'distributed' package (pip install distributed)") from None
    from launchctl.campaign.probe import probe_scheduler

    probe_scheduler(address, min(timeout_s, 5.0))  # no scheduler there: refused now, not after the timeout
    try:
        return Client(address, timeout=timeout_s, set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, and distributed's TypeError, ValueError
        raise ConfigError(f"cannot connect to the Dask scheduler at {address!r} ({type(exc).__name__}: {exc})") from None


def _fn_name(fn: Any) -> str:
    mod = getattr(fn, "__module__", None)
    qual = getattr(fn, "__qualname__", None)
    return f"{mod}:{qual}" if mod and qual else type(fn).__name__


def _raise(out: _Outcome, seeds: Mapping[int, dict[str, Any]] | None = None) -> None:
    kind, index, message, tb = out
    if kind == "config":
        raise ConfigError(message)
    seed = seeds[index] if seeds is not None and index in seeds else {}
    raise RunFailedError(f"run {index} failed: {message} (the runs finished before it are in "
                         "the store; fix the cause and resume)", index, seed, tb)


# ----------------------------------------------------------------------- the campaign
def run_campaign(run_fn: RunFn, config: Mapping[str, Any], *, n_runs: int, campaign_seed: int,
                 store_path: str | Path, workers: int = 1, scheduler_address: Any = None,
                 resume: bool = False, force: bool = False, progress: bool | None = None,
                 quiet: bool = False, keep_histories: bool | Collection[int] = True,
                 worst_metric: str | None = None, worst_direction: str | None = None,
                 n_worst: int | None = None, name: str | None = None,
                 mp_context: str | None = None, connect_timeout_s: float = 10.0,
                 explain_mismatch: Callable[[Mapping[str, Any], Mapping[str, Any]], list[str]] | None = None,
                 ) -> CampaignSummary:
    """Run (or resume) a campaign of ``n_runs`` runs of ``run_fn`` into an SQLite store.

    Parameters
    ----------
    run_fn
        ``run_fn(index, seed_seq, config) -> {"status", "metrics", "passes"[, "histories"]}``,
        a top-level function (picklable for ``workers > 1`` and Dask).
    config
        JSON-like configuration (hashed; passed to ``run_fn`` as stored).
    n_runs, campaign_seed
        Number of runs (>= 1) and the campaign's seed (integer >= 0).
    store_path
        The campaign's SQLite file.
    workers
        1: serial, in this process; N > 1: a local pool of N processes.
    scheduler_address
        A Dask scheduler address (``tcp://host:port``, ...) or a ``distributed.Client``;
        excludes ``workers > 1``.
    resume
        Open an existing store (a missing one is created), check it whole (a damaged store
        is a ConfigError naming the first damaged record, see
        :meth:`CampaignStore.verify`) and that it belongs to this configuration and seed
        (else ConfigError, store untouched) and run only the missing runs. ``n_runs``
        larger than the store's extends the campaign (:meth:`CampaignStore.extend`): the
        stored runs are kept and the new ones get the seeds they would have had in an
        ``n_runs`` campaign from the start, so the result equals that campaign record for
        record; a smaller ``n_runs`` is a ConfigError naming both numbers (store untouched).
    force
        Overwrite an existing store (without it, and without ``resume``, an existing store
        is a ConfigError).
    progress, quiet
        Progress on stderr (:func:`launchctl.progress.progress_bar`, tqdm): the runs
        done, the rate and the time left, as a bar on a terminal and otherwise as a line
        every few seconds. ``progress=None`` or True: shown; False: not shown.
        ``quiet=True``: no output at all.
    keep_histories
        True: store every history the run function returns; False: none; a collection
        of run indices: only those runs' histories.
    worst_metric, worst_direction, n_worst
        Override the ``config["campaign"]`` options of the summary.
    name
        The campaign's name in the store (default: ``config["name"]`` if a string, else the
        file's stem).
    mp_context
        Start method of the local pool (default ``forkserver`` where available, else
        ``spawn``).
    connect_timeout_s
        Timeout of the connection to a Dask scheduler.
    explain_mismatch
        ``explain_mismatch(stored_config, config) -> [reason, ...]``: when a resumed store
        belongs to another configuration, its reasons (which input changed, and how) end
        the ConfigError's message. The engine itself knows nothing of what the keys mean.

    Returns
    -------
    CampaignSummary
        Computed from the store after the runs.

    Raises
    ------
    ConfigError
        Any bad argument, a store of another campaign, a damaged store, a store another
        campaign is writing (the writer holds :class:`~launchctl.campaign.store.StoreLock`
        for the whole campaign), an invalid run_fn result.
    RunFailedError
        ``run_fn`` raised (the runs finished before are stored).
    """
    t_start = time.perf_counter()
    plan = _plan_campaign(run_fn, config, n_runs, campaign_seed, workers, scheduler_address, resume, force,
                          progress, quiet, keep_histories, worst_metric, worst_direction, n_worst, mp_context)
    return _campaign_in_store(plan, Path(store_path), name, connect_timeout_s, explain_mismatch, t_start)


@dataclass
class _CampaignPlan:
    """The checked arguments of :func:`run_campaign` (all validated before any file is touched)."""

    run_fn: RunFn
    cfg: dict[str, Any]  # the configuration as stored (canonical JSON, parsed back)
    n: int
    seed: int
    workers: int
    mode: str  # "serial", "processes" (a local pool) or "dask"
    resume: bool
    force: bool
    show: bool  # the progress bar
    keep_all: bool
    keep_set: frozenset[int]
    opts: dict[str, Any]  # campaign_options
    client: Any = None  # a distributed.Client given by the caller
    address: str = ""  # a Dask scheduler address to connect to
    ctx_name: str = ""  # the local pool's start method


def _plan_campaign(run_fn: RunFn, config: Mapping[str, Any], n_runs: int, campaign_seed: int, workers: int,
                   scheduler_address: Any, resume: bool, force: bool, progress: bool | None, quiet: bool,
                   keep_histories: bool | Collection[int], worst_metric: str | None,
                   worst_direction: str | None, n_worst: int | None, mp_context: str | None) -> _CampaignPlan:
    """Validate the arguments of :func:`run_campaign` (same names): ConfigError on the first bad one."""
    if not callable(run_fn):
        raise ConfigError(f"run_fn must be callable, got {type(run_fn).__name__}")
    if not isinstance(config, Mapping):
        raise ConfigError(f"config must be a dict, got {type(config).__name__}")
    n = _check_int("n_runs", n_runs, 1)
    seed = _check_int("campaign_seed", campaign_seed, 0)
    nw = _check_int("workers", workers, 1)
    if resume and force:
        raise ConfigError("resume=True and force=True exclude each other")
    if progress is not None and not isinstance(progress, bool):
        raise ConfigError(f"progress must be True, False or None, got {progress!r}")
    keep_all, keep_set = _check_keep_histories(keep_histories)
    cfg = json.loads(canonical_json(config))
    opts = campaign_options(cfg, worst_metric=worst_metric, worst_direction=worst_direction,
                            n_worst=n_worst)
    mode, client, address = _campaign_mode(scheduler_address, nw)
    ctx_name = _pool_start_method(run_fn, mp_context) if mode == "processes" else ""
    return _CampaignPlan(run_fn, cfg, n, seed, nw, mode, resume, force, show=(not quiet) and progress is not False,
                         keep_all=keep_all, keep_set=keep_set, opts=opts, client=client, address=address,
                         ctx_name=ctx_name)


def _check_keep_histories(keep_histories: bool | Collection[int]) -> tuple[bool, frozenset[int]]:
    """``keep_histories`` of :func:`run_campaign` as (keep every run's, the run indices to keep)."""
    if isinstance(keep_histories, bool):
        return keep_histories, frozenset()
    try:
        keep_set = frozenset(_check_int("keep_histories index", i, 0) for i in keep_histories)
    except TypeError:
        raise ConfigError("keep_histories must be True, False or a collection of run indices") from None
    return False, keep_set


def _campaign_mode(scheduler_address: Any, nw: int) -> tuple[str, Any, str]:
    """How the runs are spread, ``(mode, client, address)``: ``"dask"`` with a scheduler
    address (checked, to connect to) or a ``distributed.Client``; else ``"serial"``
    (``nw`` 1) or ``"processes"`` (a local pool of ``nw``)."""
    if scheduler_address is None:
        return ("serial" if nw == 1 else "processes"), None, ""
    if nw != 1:
        raise ConfigError("give workers > 1 (local pool) or scheduler_address (Dask), not both")
    if isinstance(scheduler_address, str):
        return "dask", None, _check_address(scheduler_address)
    if hasattr(scheduler_address, "submit") and hasattr(scheduler_address, "scatter"):
        return "dask", scheduler_address, ""
    raise ConfigError("scheduler_address must be an address such as 'tcp://host:8786' or a "
                      f"distributed.Client, got {type(scheduler_address).__name__}")


def _pool_start_method(run_fn: RunFn, mp_context: str | None) -> str:
    """The local pool's start method (``mp_context``, default ``forkserver`` where available,
    else ``spawn``), once ``run_fn`` is known to pickle."""
    try:
        pickle.dumps(run_fn)
    except Exception as exc:  # noqa: BLE001 - PicklingError, AttributeError, TypeError
        raise ConfigError(f"run_fn must be a top-level (picklable) function for workers > 1 "
                          f"({type(exc).__name__}: {exc})") from None
    methods = multiprocessing.get_all_start_methods()
    ctx_name = mp_context or ("forkserver" if "forkserver" in methods else "spawn")
    if ctx_name not in methods:
        raise ConfigError(f"mp_context must be one of {methods}, got {ctx_name!r}")
    return ctx_name


def _campaign_in_store(plan: _CampaignPlan, path: Path, name: str | None, connect_timeout_s: float,
                       explain_mismatch: Callable[[Mapping[str, Any], Mapping[str, Any]], list[str]] | None,
                       t_start: float) -> CampaignSummary:
    """Run ``plan`` into the store at ``path`` under its writer lock (the store resumed, made
    or replaced) and summarize the store; a Dask client connected here is closed after."""
    client = plan.client
    own_client = False
    if plan.mode == "dask" and client is None:
        client = _connect(plan.address, connect_timeout_s)
        own_client = True
    store: CampaignStore | None = None
    lock = StoreLock(path)
    try:
        # ---- the store: one writer at a time (the lock is held until the store is closed)
        if path.exists() and not plan.resume and not plan.force:
            raise store_exists_error(path)
        lock.acquire()
        resumed = path.exists() and plan.resume
        store = _resume_store(plan, path, explain_mismatch) if resumed else _new_store(plan, path, name)
        if resumed:
            _warn_if_numpy_changed(store)
        n_new, n_skipped = _run_missing(plan, store, client)
        summary = summarize(store, worst_metric=plan.opts["worst_metric"],
                            worst_direction=plan.opts["worst_direction"], n_worst=plan.opts["n_worst"])
    finally:
        if store is not None:
            store.close()
        lock.release()
        if own_client and client is not None:
            client.close()
    summary.n_new = n_new
    summary.n_skipped = n_skipped
    summary.wall_s = time.perf_counter() - t_start
    summary.mode = plan.mode
    summary.workers = plan.workers if plan.mode != "dask" else None
    return summary


def _resume_store(plan: _CampaignPlan, path: Path,
                  explain_mismatch: Callable[[Mapping[str, Any], Mapping[str, Any]], list[str]] | None,
                  ) -> CampaignStore:
    """The existing store at ``path``, checked whole and against ``plan`` (ConfigError, store
    closed and untouched, if it belongs to another campaign) and extended to ``plan.n`` runs."""
    # the whole store is checked (CampaignStore.verify): a damaged one is never resumed
    store = CampaignStore.open(path)
    try:
        if explain_mismatch is not None and config_hash(plan.cfg) != store.config_hash:
            why = explain_mismatch(store.config, plan.cfg) or ["the configuration differs"]
            raise ConfigError(f"store {str(path)!r} belongs to another configuration (hash "
                              f"{store.config_hash[:12]}, expected {config_hash(plan.cfg)[:12]}): "
                              + "; ".join(why))
        store.check_campaign(plan.cfg, plan.seed, plan.n, extend=True)
        store.extend(plan.n)  # a larger n_runs extends the campaign (one transaction); equal: no-op
    except ConfigError:
        store.close()
        raise
    return store


def _warn_if_numpy_changed(store: CampaignStore) -> None:
    """A RuntimeWarning (attributed to the caller of :func:`run_campaign`) when the resumed
    store was started with another numpy."""
    was = store.software_versions.get("numpy")
    if was is not None and was != np.__version__:
        warnings.warn(f"store was started with numpy {was}, resuming with {np.__version__}: "
                      "runs may not be bit-identical across the two", RuntimeWarning,
                      stacklevel=4)  # here, _campaign_in_store, run_campaign, its caller


def _new_store(plan: _CampaignPlan, path: Path, name: str | None) -> CampaignStore:
    """A new store at ``path`` for ``plan`` (an existing file is replaced only with ``force``)."""
    if path.exists() and not plan.force:
        raise store_exists_error(path)
    return CampaignStore.create(path, plan.cfg, plan.seed, plan.n, force=plan.force, name=name,
                                extra_versions={"run_fn": _fn_name(plan.run_fn)})


def _run_missing(plan: _CampaignPlan, store: CampaignStore, client: Any) -> tuple[int, int]:
    """Run the runs missing from ``store`` (in this process, a local pool or on Dask), each
    written as it comes, with the progress bar; ``(runs written now, runs already stored)``.

    The first failed run raises (:func:`_raise`) after the runs before it are stored."""
    n = plan.n
    todo = ~store.done_mask()  # 1 byte per run; the index list is made in chunks
    n_missing = int(todo.sum())
    n_skipped = n - n_missing
    seeds: dict[int, dict[str, Any]] = {}  # only the runs in flight
    jobs = _jobs(n, todo, plan.seed, plan.keep_all, plan.keep_set, seeds)
    bar = progress_bar(n, f"campaign {store.name}", "runs", initial=n_skipped, enabled=plan.show and n_missing > 0)
    if plan.mode == "serial":
        outcomes = _serial(plan.run_fn, plan.cfg, jobs)
    elif plan.mode == "processes":
        outcomes = _pool(plan.run_fn, plan.cfg, jobs, plan.workers, plan.ctx_name)
    else:
        outcomes = _dask(plan.run_fn, plan.cfg, jobs, client)
    n_new = 0
    try:
        for out in outcomes:
            if out[0] != "ok":
                _raise(out, seeds)
            rec = out[1]
            store.write_run(rec.index, rec)
            seeds.pop(rec.index, None)
            n_new += 1
            bar.update()
            interrupt.check()  # each run is stored whole before a (dropped) Ctrl-C stops the campaign
    finally:
        close = getattr(outcomes, "close", None)
        if close is not None:
            close()
        bar.close()
    return n_new, n_skipped


def _jobs(n: int, todo: np.ndarray, seed: int, keep_all: bool, keep_set: frozenset[int],
          seeds: dict[int, dict[str, Any]]) -> Iterator[tuple[int, dict[str, Any], bool]]:
    """The jobs ``(index, seed dict, keep histories)`` of the runs ``i < n`` where ``todo[i]``,
    in index order; each run's seed dict is put in ``seeds`` as its job is made."""
    for start in range(0, n, 65536):
        for j in np.flatnonzero(todo[start:start + 65536]):
            i = start + int(j)
            s = seed_info(run_seed(seed, i))
            seeds[i] = s
            yield i, s, keep_all or i in keep_set


def replay_run(run_fn: RunFn, store: CampaignStore | str | Path, index: int, *,
               histories: bool = True) -> RunRecord:
    """Run one stored run again, alone, from its stored seed and the stored config.

    The result equals the stored record (``==``: status, metrics, passes, seed, and the
    histories bit for bit when both are present) if the run function is deterministic.

    Parameters
    ----------
    run_fn : callable
        The campaign's run function, ``run_fn(index, seed_seq, config) -> result``.
    store : CampaignStore or str or Path
        An open store, or the path of one (opened and closed here).
    index : int
        The run's index.
    histories : bool, optional
        Keep the replayed run's time histories in the record (default True).

    Returns
    -------
    RunRecord
        The new record (not written to the store).

    Raises
    ------
    ConfigError
        When the run is not in the store, or the run function raises a ConfigError.
    RunFailedError
        When the run function raises anything else.
    """
    own = not isinstance(store, CampaignStore)
    st = CampaignStore.open(store) if not isinstance(store, CampaignStore) else store
    try:
        stored = st.get(index, histories=False)
        out = _execute(run_fn, stored.index, stored.seed, st.config, histories)
    finally:
        if own:
            st.close()
    if out[0] != "ok":
        _raise(out, {stored.index: stored.seed})
    rec: RunRecord = out[1]
    return rec

"""SQLite store of a Monte Carlo campaign: one file per campaign, one row per finished run.

Layout (stdlib :mod:`sqlite3`, WAL journal)::

    campaign   one row: id = 1, store_format, name, config (canonical JSON), config_hash
               (SHA-256 of that JSON), campaign_seed (decimal text), n_runs, created (UTC ISO
               8601), software_versions (JSON), seeding (how per-run seeds are made)
    runs       run_index INTEGER PRIMARY KEY, seed_entropy TEXT (JSON {"entropy": int,
               "spawn_key": [int, ...], "pool_size": int}: the run's SeedSequence, enough to
               replay the run alone), status TEXT, metrics TEXT (JSON object), passes TEXT
               (JSON object of booleans), wall_s REAL (run_fn time), finished_utc TEXT
    histories  (run_index, name) PRIMARY KEY, dtype ('<f4'), n (samples), y_shape (JSON),
               t BLOB, y BLOB: raw little-endian float32 bytes of the time and the values
    history_digests  run_index INTEGER PRIMARY KEY, sha256 TEXT: SHA-256 of the run's
               histories as stored (written with them; stores made before this table existed
               have none and are checked without it)

Durability
----------
Every finished run is written in its own transaction (its ``runs`` row and its histories
together), so a crash or SIGKILL at any moment leaves every run either fully in the store
or absent; a resumed campaign re-runs only the absent ones. The journal is WAL with
``synchronous=NORMAL``: a committed run survives the death of the process; after a power
loss the last few commits may be rolled back (never half-written), and a resume re-runs
them with the same seeds. A store is created complete or not at all (built in a temporary
file, then linked into place).

Integrity
---------
:meth:`CampaignStore.open` checks the whole store before anything reads it (see
:meth:`CampaignStore.verify`): SQLite's ``PRAGMA quick_check``, the schema, the campaign
row, every run row (its JSON fields and its seed), every history (its size against its
header) and the digest of each run's histories. A damaged store is a :class:`ConfigError` naming the file
and the first damaged record (run index and field); nothing is read from it, and a resume
never counts a damaged store as complete.

Single writer
-------------
A campaign writes its store under an exclusive lock (:class:`StoreLock`: ``<store>.lock``
beside it, ``flock``-ed and holding the writer's pid; the kernel drops the lock when the
writer dies, so a SIGKILL leaves no stale lock). A second writer (a resume, a force
overwrite or a new campaign on the same file) is refused with a ConfigError naming the
pid. A second writer's duplicate run index is refused (the primary key) anyway, never
stored twice.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import numbers
import os
import platform
import re
import sqlite3
import stat
import sys
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from launchctl.campaign.stats import Envelopes, check_count, percentile_envelopes
from launchctl.errors import ConfigError

__all__ = [
    "HISTORY_DTYPE",
    "MAX_STORE_RUNS",
    "SEEDING",
    "STORE_FORMAT",
    "CampaignStore",
    "RunRecord",
    "StoreLock",
    "canonical_json",
    "config_hash",
    "run_seed",
]

STORE_FORMAT = 1
HISTORY_DTYPE = "<f4"
SEEDING = ("numpy.random.SeedSequence(campaign_seed, spawn_key=(run_index,)), which equals "
           "SeedSequence(campaign_seed).spawn(n)[run_index] for any n > run_index")

_SCHEMA = """
CREATE TABLE campaign (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    store_format INTEGER NOT NULL,
    name TEXT NOT NULL,
    config TEXT NOT NULL,
    config_hash TEXT NOT NULL,
    campaign_seed TEXT NOT NULL,
    n_runs INTEGER NOT NULL CHECK (n_runs >= 1),
    created TEXT NOT NULL,
    software_versions TEXT NOT NULL,
    seeding TEXT NOT NULL
);
CREATE TABLE runs (
    run_index INTEGER PRIMARY KEY CHECK (run_index >= 0),
    seed_entropy TEXT NOT NULL,
    status TEXT NOT NULL,
    metrics TEXT NOT NULL,
    passes TEXT NOT NULL,
    wall_s REAL NOT NULL,
    finished_utc TEXT NOT NULL
);
CREATE TABLE histories (
    run_index INTEGER NOT NULL REFERENCES runs (run_index),
    name TEXT NOT NULL,
    dtype TEXT NOT NULL,
    n INTEGER NOT NULL,
    y_shape TEXT NOT NULL,
    t BLOB NOT NULL,
    y BLOB NOT NULL,
    PRIMARY KEY (run_index, name)
);
CREATE TABLE history_digests (
    run_index INTEGER PRIMARY KEY REFERENCES runs (run_index),
    sha256 TEXT NOT NULL
);
"""
#: The columns of every table, in order (``history_digests`` is optional: older stores lack it).
_COLUMNS = {
    "campaign": ("id", "store_format", "name", "config", "config_hash", "campaign_seed", "n_runs",
                 "created", "software_versions", "seeding"),
    "runs": ("run_index", "seed_entropy", "status", "metrics", "passes", "wall_s", "finished_utc"),
    "histories": ("run_index", "name", "dtype", "n", "y_shape", "t", "y"),
    "history_digests": ("run_index", "sha256"),
}
#: Most runs a store may hold (the per-run bookkeeping is 1 byte a run: 100 MB at the bound).
MAX_STORE_RUNS = 100_000_000
#: Largest JSON text field (seed, metrics, passes, configuration, versions) read from a store.
MAX_FIELD_BYTES = 16 << 20
#: Largest history blob read from a store (t or y of one history of one run).
MAX_HISTORY_BYTES = 256 << 20


# ----------------------------------------------------------------------- JSON helpers
def _plain(x: Any, where: str) -> Any:
    """``x`` with numpy scalars/arrays turned into Python values (JSON-able), or ConfigError."""
    if x is None or isinstance(x, str | bool):
        return x
    if isinstance(x, np.generic):
        return _plain(x.item(), where)
    if isinstance(x, numbers.Integral):
        return int(x)
    if isinstance(x, numbers.Real):
        return float(x)
    if isinstance(x, np.ndarray):
        return _plain(x.tolist(), where)
    if isinstance(x, Mapping):
        out = {}
        for k, v in x.items():
            if not isinstance(k, str):
                raise ConfigError(f"{where}: keys must be strings, got {k!r}")
            out[k] = _plain(v, f"{where}.{k}")
        return out
    if isinstance(x, list | tuple):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(x)]
    raise ConfigError(f"{where} must be JSON-like (numbers, strings, booleans, None, lists, "
                      f"dicts), got {type(x).__name__}")


def canonical_json(obj: Any, where: str = "config", *, allow_nan: bool = False) -> str:
    """Canonical JSON text (sorted keys, no spaces) of a JSON-like object.

    Numpy scalars and arrays are accepted and stored as numbers and lists. ``allow_nan``:
    NaN and infinities are written as ``NaN``/``Infinity`` (Python's JSON reads them back
    exactly); otherwise they are a ConfigError.

    Parameters
    ----------
    obj : Any
        Numbers, strings, booleans, None, lists, tuples and dicts with string keys (numpy
        scalars and arrays too).
    where : str, optional
        What ``obj`` is, named in messages (default ``config``).
    allow_nan : bool, optional
        Write NaN and infinities instead of refusing them (default False).

    Returns
    -------
    str
        The JSON text (UTF-8 characters kept, not escaped).

    Raises
    ------
    ConfigError
        For a value that is not JSON-like, or a non-finite number without ``allow_nan``.
    """
    plain = _plain(obj, where)
    try:
        return json.dumps(plain, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                          allow_nan=allow_nan)
    except ValueError as exc:
        raise ConfigError(f"{where} must hold only finite numbers ({exc})") from None


def config_hash(config: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of :func:`canonical_json` of ``config``.

    Parameters
    ----------
    config : mapping
        A JSON-like campaign configuration (finite numbers only).

    Returns
    -------
    str
        64 lowercase hex digits.

    Raises
    ------
    ConfigError
        When ``config`` is not a mapping or not JSON-like.
    """
    if not isinstance(config, Mapping):
        raise ConfigError(f"config must be a dict, got {type(config).__name__}")
    return hashlib.sha256(canonical_json(config).encode("utf-8")).hexdigest()


def _utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _software_versions() -> dict[str, Any]:
    import scipy

    from launchctl import __version__

    return {"launchctl": __version__, "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__,
            "sqlite": sqlite3.sqlite_version, "platform": platform.platform(),
            "executable": sys.executable}


# ----------------------------------------------------------------------- seeds
def run_seed(campaign_seed: int, index: int) -> np.random.SeedSequence:
    """The seed of run ``index``: ``SeedSequence(campaign_seed, spawn_key=(index,))``.

    This is the same object as ``SeedSequence(campaign_seed).spawn(n)[index]`` (for any
    ``n > index``) but costs O(1) and does not depend on the number of runs, so run
    ``index`` gets the same random numbers whoever runs it, in whatever order.

    Parameters
    ----------
    campaign_seed : int
        The campaign's seed.
    index : int
        The run's index.

    Returns
    -------
    numpy.random.SeedSequence
        The run's seed.
    """
    return np.random.SeedSequence(campaign_seed, spawn_key=(index,))


def seed_info(ss: np.random.SeedSequence) -> dict[str, Any]:
    """A seed sequence as plain JSON data (entropy, spawn key, pool size): what the store
    keeps per run, so that the run can be flown again bit for bit.

    Parameters
    ----------
    ss : numpy.random.SeedSequence
        The seed.

    Returns
    -------
    dict
        ``entropy`` (int, or list of int), ``spawn_key`` (list of int) and ``pool_size``.
    """
    ent = ss.entropy
    if not isinstance(ent, int):  # a sequence of ints (not made by this engine, but valid)
        ent = [int(e) for e in np.atleast_1d(np.asarray(ent, dtype=object))]
    return {"entropy": ent, "spawn_key": [int(k) for k in ss.spawn_key],
            "pool_size": int(ss.pool_size)}


def seed_from_info(info: Mapping[str, Any]) -> np.random.SeedSequence:
    """The seed sequence of :func:`seed_info`'s data.

    Parameters
    ----------
    info : mapping
        ``entropy``, ``spawn_key`` and ``pool_size`` (:func:`seed_info`).

    Returns
    -------
    numpy.random.SeedSequence
        The same seed as the one ``info`` was made of.
    """
    return np.random.SeedSequence(info["entropy"], spawn_key=tuple(info["spawn_key"]),
                                  pool_size=info["pool_size"])


# ----------------------------------------------------------------------- records
History = tuple[np.ndarray, np.ndarray]


def _as_history(value: Any, where: str) -> History:
    try:
        t, y = value
    except (TypeError, ValueError):
        raise ConfigError(f"{where} must be a pair (t, y) of arrays") from None
    try:
        tt = np.ascontiguousarray(t, dtype=HISTORY_DTYPE)
        yy = np.ascontiguousarray(y, dtype=HISTORY_DTYPE)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where} must hold numeric arrays ({exc})") from None
    if tt.ndim != 1 or tt.size < 1:
        raise ConfigError(f"{where}: t must be 1-D and non-empty, got shape {tt.shape}")
    if yy.ndim not in (1, 2) or yy.shape[0] != tt.size:
        raise ConfigError(f"{where}: y must have shape ({tt.size},) or ({tt.size}, K), got {yy.shape}")
    return tt, yy


@dataclass(eq=False)
class RunRecord:
    """One finished run, as stored.

    Attributes
    ----------
    index : int
        Run index, 0 <= index < n_runs.
    seed : dict
        ``{"entropy": int, "spawn_key": [index], "pool_size": 4}``: the run's
        :class:`numpy.random.SeedSequence` (:meth:`seed_sequence` rebuilds it).
    status : str
        The run function's status text (its meaning is the run function's).
    metrics : dict
        JSON-like metrics (numbers, strings, booleans, None; NaN/inf kept).
    passes : dict of str -> bool
        Requirement name -> met.
    wall_s : float
        Time spent in the run function (not part of equality).
    finished_utc : str
        When the run finished, UTC ISO 8601 (not part of equality).
    histories : dict of name -> (t, y) float32 arrays, or None
        None when not loaded (or not kept); ``{}`` when loaded and there are none.

    Equality (``==``) compares index, seed, status, metrics and passes exactly (through
    their canonical JSON, so NaN equals NaN), and the histories bit for bit when both
    records carry them (neither is None).
    """

    index: int
    seed: dict[str, Any]
    status: str
    metrics: dict[str, Any]
    passes: dict[str, bool]
    wall_s: float = 0.0
    finished_utc: str = ""
    histories: dict[str, History] | None = None

    __hash__ = None  # type: ignore[assignment]

    @property
    def all_pass(self) -> bool:
        """Every requirement met (and there is at least one)."""
        return bool(self.passes) and all(self.passes.values())

    @property
    def failed(self) -> list[str]:
        """Names of the requirements not met."""
        return [k for k, v in self.passes.items() if not v]

    def seed_sequence(self) -> np.random.SeedSequence:
        """The run's :class:`numpy.random.SeedSequence` (replays the run alone).

        Returns
        -------
        numpy.random.SeedSequence
            Rebuilt from :attr:`seed`.
        """
        return seed_from_info(self.seed)

    def result_key(self) -> str:
        """Canonical JSON of the deterministic part (index, seed, status, metrics, passes).

        Returns
        -------
        str
            Sorted keys, no spaces, NaN and infinities written as ``NaN``/``Infinity``.
        """
        return json.dumps({"index": self.index, "seed": self.seed, "status": self.status,
                           "metrics": self.metrics, "passes": self.passes},
                          sort_keys=True, separators=(",", ":"), allow_nan=True)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RunRecord):
            return NotImplemented
        if self.result_key() != other.result_key():
            return False
        if self.histories is None or other.histories is None:
            return True
        if sorted(self.histories) != sorted(other.histories):
            return False
        for name, (t, y) in self.histories.items():
            t2, y2 = other.histories[name]
            if t.shape != t2.shape or y.shape != y2.shape:
                return False
            if np.ascontiguousarray(t, HISTORY_DTYPE).tobytes() != np.ascontiguousarray(t2, HISTORY_DTYPE).tobytes():
                return False
            if np.ascontiguousarray(y, HISTORY_DTYPE).tobytes() != np.ascontiguousarray(y2, HISTORY_DTYPE).tobytes():
                return False
        return True

    def to_dict(self) -> dict[str, Any]:
        """JSON-like dict of the record without the histories (their names are listed).

        Returns
        -------
        dict
            ``index``, ``seed``, ``status``, ``metrics``, ``passes``, ``all_pass``,
            ``wall_s``, ``finished_utc`` and ``histories`` (sorted names, or None when not
            loaded).
        """
        return {"index": self.index, "seed": self.seed, "status": self.status,
                "metrics": self.metrics, "passes": self.passes, "all_pass": self.all_pass,
                "wall_s": self.wall_s, "finished_utc": self.finished_utc,
                "histories": None if self.histories is None else sorted(self.histories)}

    @classmethod
    def from_result(cls, index: int, seed: np.random.SeedSequence | Mapping[str, Any],
                    result: Any, *, wall_s: float = 0.0, finished_utc: str | None = None,
                    keep_histories: bool = True) -> RunRecord:
        """Check a run function's result and turn it into a record (as the store will hold it).

        Numpy values are converted, the histories to float32, and the metrics and passes
        pass through JSON, so the record equals its stored copy exactly.

        Parameters
        ----------
        index : int
            The run's index.
        seed : numpy.random.SeedSequence or mapping
            The run's seed, or its :func:`seed_info` form.
        result : dict
            The run function's result: ``status`` (str), ``metrics`` (dict of str ->
            JSON-like) and ``passes`` (dict of str -> bool), optionally ``histories`` (dict
            of name -> ``(t, y)``, ``t`` (N,), ``y`` (N,) or (N, K)).
        wall_s : float, optional
            Time spent in the run function, s (default 0).
        finished_utc : str, optional
            When the run finished, UTC ISO 8601 (default: now).
        keep_histories : bool, optional
            Keep the histories in the record (default True; they are checked either way);
            False leaves ``histories`` None.

        Returns
        -------
        RunRecord
            The record.

        Raises
        ------
        ConfigError
            When the result is not of that form.
        """
        where = f"run_fn result of run {index}"
        if not isinstance(result, Mapping):
            raise ConfigError(f"{where} must be a dict, got {type(result).__name__}")
        unknown = sorted(set(result) - {"status", "metrics", "passes", "histories"})
        if unknown:
            raise ConfigError(f"{where} has unknown key(s) {unknown} "
                              "(allowed: status, metrics, passes, histories)")
        for key in ("status", "metrics", "passes"):
            if key not in result:
                raise ConfigError(f"{where} lacks the key {key!r}")
        status = result["status"]
        if isinstance(status, np.str_):
            status = str(status)
        if not isinstance(status, str):
            raise ConfigError(f"{where}: status must be a str, got {type(status).__name__}")
        metrics = result["metrics"]
        if not isinstance(metrics, Mapping):
            raise ConfigError(f"{where}: metrics must be a dict, got {type(metrics).__name__}")
        metrics = json.loads(canonical_json(metrics, f"{where}: metrics", allow_nan=True))
        passes_in = result["passes"]
        if not isinstance(passes_in, Mapping):
            raise ConfigError(f"{where}: passes must be a dict, got {type(passes_in).__name__}")
        passes: dict[str, bool] = {}
        for k, v in passes_in.items():
            if not isinstance(k, str):
                raise ConfigError(f"{where}: passes keys must be strings, got {k!r}")
            if not isinstance(v, bool | np.bool_):
                raise ConfigError(f"{where}: passes[{k!r}] must be a bool, got {type(v).__name__}")
            passes[k] = bool(v)
        hist: dict[str, History] = {}
        raw = result.get("histories")
        if raw is not None:
            if not isinstance(raw, Mapping):
                raise ConfigError(f"{where}: histories must be a dict of name -> (t, y)")
            for name, value in raw.items():
                if not isinstance(name, str) or not name:
                    raise ConfigError(f"{where}: history names must be non-empty strings, got {name!r}")
                h = _as_history(value, f"{where}: histories[{name!r}]")
                if keep_histories:
                    hist[name] = h
        info = dict(seed) if isinstance(seed, Mapping) else seed_info(seed)
        return cls(index=int(index), seed=info, status=status, metrics=metrics,
                   passes=passes, wall_s=float(wall_s),
                   finished_utc=finished_utc or _utc_now(),
                   histories=hist if keep_histories else None)


# ----------------------------------------------------------------------- the store
def _history_digest(histories: Iterable[Iterable[Any]]) -> str:
    """SHA-256 of a run's histories as stored: each one's (name, dtype, n, y_shape, t, y), in
    name order, every value length-prefixed. (The histories are the part of a run nothing
    else can check: the metrics, passes and status are checked by a replay, the seed
    against the campaign's.)"""
    h = hashlib.sha256()

    def put(v: Any) -> None:
        b = v if isinstance(v, bytes) else str(v).encode("utf-8")
        h.update(len(b).to_bytes(8, "little"))
        h.update(b)

    for row in histories:
        h.update(b"H")
        for v in row:
            put(v)
    return h.hexdigest()


def _busy(exc: sqlite3.Error) -> bool:
    """SQLite could not get a lock in time (another connection holds the file): not damage."""
    return isinstance(exc, sqlite3.OperationalError) and ("locked" in str(exc) or "busy" in str(exc))


def _open_error(path: Path, exc: sqlite3.Error) -> ConfigError:
    """The error of a file SQLite cannot open: damaged (a malformed store) or not a store at all."""
    if _busy(exc):
        return ConfigError(f"campaign store {str(path)!r} cannot be read now (SQLite: {exc}); try again")
    if "malformed" in str(exc) or "corrupt" in str(exc):
        return ConfigError(f"campaign store {str(path)!r} is damaged: SQLite: {exc}")
    return ConfigError(f"{str(path)!r} is not a campaign store ({exc})")


def _uri(path: Path, mode: str) -> str:
    return f"{path.absolute().as_uri()}?mode={mode}"


def _remove(p: Path) -> None:
    try:
        p.unlink()
    except FileNotFoundError:
        pass


def store_exists_error(path: Path) -> ConfigError:
    """The error of a new store whose file is there already (neither resumed nor forced).

    Parameters
    ----------
    path : Path
        The store's path.

    Returns
    -------
    ConfigError
        The error (not raised), pointing to ``--resume`` and ``--force``.
    """
    return ConfigError(f"campaign store {str(path)!r} already exists "
                       "(--resume continues it, --force overwrites it; resume=True, force=True in Python)")


def _new_store_folder(p: Path, force: bool) -> Path:
    """The folder of a store to make at ``p``, checked: it exists, ``p`` is not a folder,
    and ``p`` is not there yet unless ``force`` (ConfigError otherwise)."""
    d = p.parent if str(p.parent) else Path(".")
    if not d.is_dir():
        raise ConfigError(f"store folder {str(d)!r} does not exist")
    if p.is_dir():
        raise ConfigError(f"store path {str(p)!r} is a folder")
    if p.exists() and not force:
        raise store_exists_error(p)
    return d


def _temp_store_file(p: Path, d: Path) -> Path:
    """A new empty temporary file for the store ``p`` in its folder ``d``, with the mode of
    an ordinary file (``0666`` less the umask)."""
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".creating", dir=d)
    except OSError as exc:
        raise ConfigError(f"cannot write in {str(d)!r}: {exc.strerror}") from None
    os.close(fd)
    tmp = Path(tmp_name)
    umask = os.umask(0o022)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a store is an ordinary file
    return tmp


def _write_new_store(tmp: Path, campaign_row: tuple[Any, ...]) -> None:
    """Write the schema and the campaign row (the values of the ``campaign`` table's
    columns after ``id``) into the empty file ``tmp``, in one transaction."""
    conn = sqlite3.connect(str(tmp), isolation_level=None)
    try:
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("BEGIN")
        for stmt in _SCHEMA.split(";"):
            if stmt.strip():
                conn.execute(stmt)
        conn.execute(
            "INSERT INTO campaign (id, store_format, name, config, config_hash, campaign_seed, "
            "n_runs, created, software_versions, seeding) VALUES (1, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            campaign_row)
        conn.execute("COMMIT")
    finally:
        conn.close()  # checkpoints and removes the temporary WAL; the file stays WAL


def _put_store_in_place(tmp: Path, p: Path, force: bool) -> None:
    """Move the finished store ``tmp`` to ``p``: with ``force`` replacing any file there
    (and its side files), else atomically without ever replacing a file made meanwhile."""
    if force:
        for side in ("-wal", "-shm", "-journal"):
            _remove(p.with_name(p.name + side))
        os.replace(tmp, p)
        return
    try:
        os.link(tmp, p)  # atomic, and never replaces a file made meanwhile
    except FileExistsError:
        raise store_exists_error(p) from None
    except OSError:  # a file system without hard links
        if p.exists():
            raise ConfigError(f"campaign store {str(p)!r} already exists") from None
        os.replace(tmp, p)


def _fsync_folder(d: Path) -> None:
    """Make a new entry of the folder ``d`` durable (fsync the folder, where possible)."""
    try:
        dfd = os.open(d, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:  # pragma: no cover - platforms without directory fsync
        pass


class StoreLock:
    """The exclusive writer lock of a store: ``<store>.lock`` beside it, holding the writer's pid.

    ``with StoreLock(path): ...`` (or :meth:`acquire` / :meth:`release`). The lock is an
    ``flock`` on the lock file, so the kernel drops it when the writer dies (a SIGKILL
    leaves at most a stale file, which the next writer takes over); a second writer, in
    this process or another, gets a ConfigError naming the holder's pid. The file is
    removed on release (after checking, on acquiring, that it is still the file at
    that path, so a writer that takes a lock file being removed tries again).
    """

    def __init__(self, store_path: str | Path) -> None:
        self.store_path = Path(store_path)
        self.path = self.store_path.with_name(self.store_path.name + ".lock")
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def _holder(self, fd: int) -> str:
        try:
            text = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
        except OSError:
            text = ""
        return f"pid {text}" if text.isdigit() else "a process of unknown pid"

    def acquire(self) -> StoreLock:
        """Take the lock (ConfigError if another writer holds it); returns self.

        Returns
        -------
        StoreLock
            This lock, held (at once if it already was; without ``fcntl`` no lock is taken).

        Raises
        ------
        ConfigError
            When another writer holds the lock (naming its pid), the folder is missing, or
            the lock file cannot be opened or is not a regular file.
        """
        if self._fd is not None:
            return self
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock (the primary key still refuses doubles)
            return self
        d = self.path.parent if str(self.path.parent) else Path(".")
        if not d.is_dir():
            raise ConfigError(f"store folder {str(d)!r} does not exist")
        flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0) \
            | getattr(os, "O_NONBLOCK", 0)
        for _ in range(20):
            try:
                fd = os.open(self.path, flags, 0o644)
            except OSError as exc:
                raise ConfigError(f"cannot lock campaign store {str(self.store_path)!r}: lock file "
                                  f"{str(self.path)!r}: {exc.strerror}") from None
            try:
                st = os.fstat(fd)
                if not stat.S_ISREG(st.st_mode):
                    raise ConfigError(f"cannot lock campaign store {str(self.store_path)!r}: lock file "
                                      f"{str(self.path)!r} is not a regular file")
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    raise ConfigError(
                        f"campaign store {str(self.store_path)!r} is being written by another campaign "
                        f"({self._holder(fd)}, lock file {str(self.path)!r}): wait for it to finish or stop "
                        "it; only one campaign may write a store") from None
                try:
                    now = os.stat(self.path, follow_symlinks=False)
                except FileNotFoundError:
                    now = None
                if now is None or (now.st_dev, now.st_ino) != (st.st_dev, st.st_ino):
                    os.close(fd)  # removed by the writer that held it: take the new file
                    continue
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
            except BaseException:
                try:
                    os.close(fd)
                except OSError:
                    pass
                raise
            self._fd = fd
            return self
        raise ConfigError(f"cannot lock campaign store {str(self.store_path)!r}: lock file "
                          f"{str(self.path)!r} keeps being replaced")

    def release(self) -> None:
        """Drop the lock and remove the lock file (idempotent)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            _remove(self.path)
        except OSError:
            pass
        os.close(fd)

    def __enter__(self) -> StoreLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


class CampaignStore:
    """An open campaign store. Make one with :meth:`create` or :meth:`open`.

    Attributes (read from the ``campaign`` row): ``path``, ``name``, ``config`` (dict, as
    stored: the canonical JSON read back), ``config_hash``, ``campaign_seed``, ``n_runs``,
    ``created``, ``software_versions``, ``seeding``.
    """

    def __init__(self, path: Path, conn: sqlite3.Connection) -> None:
        self.path = path
        self._conn: sqlite3.Connection | None = conn
        try:
            self._read_campaign()
        except BaseException:
            conn.close()
            self._conn = None
            raise

    # ------------------------------------------------------------------ damage
    def _damaged(self, what: str) -> ConfigError:
        return ConfigError(f"campaign store {str(self.path)!r} is damaged: {what}")

    def _read_campaign(self) -> None:
        """The schema and the campaign row (every field checked; ConfigError on any damage)."""
        conn = self._conn
        assert conn is not None
        try:
            tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        except sqlite3.DatabaseError as exc:
            raise _open_error(self.path, exc) from None
        if "campaign" not in tables:
            raise ConfigError(f"{str(self.path)!r} is not a campaign store (no campaign row)")
        try:
            for table, cols in _COLUMNS.items():
                if table == "history_digests" and table not in tables:
                    continue
                if table not in tables:
                    raise self._damaged(f"schema: table {table} is missing")
                have = tuple(r[1] for r in conn.execute(f"PRAGMA table_info({table})"))
                if have != cols:
                    raise self._damaged(f"schema: table {table} must have the columns {', '.join(cols)}, "
                                        f"has {', '.join(have)}")
            self._digests = "history_digests" in tables
            rows = conn.execute(
                "SELECT store_format, name, config, config_hash, campaign_seed, n_runs, created, "
                "software_versions, seeding FROM campaign WHERE id = 1").fetchall()
            n_rows = conn.execute("SELECT COUNT(*) FROM campaign").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            if _busy(exc):
                raise _open_error(self.path, exc) from None
            raise self._damaged(f"SQLite cannot read the schema or the campaign row ({exc})") from None
        if not rows:
            raise ConfigError(f"{str(self.path)!r} is not a campaign store (no campaign row)")
        if n_rows != 1:
            raise self._damaged(f"campaign: the table must hold one row, holds {n_rows}")
        row = rows[0]
        if row[0] != STORE_FORMAT:
            raise ConfigError(f"{str(self.path)!r} has store format {row[0]!r}, this version reads {STORE_FORMAT}")
        _fmt, name, config, chash, seed, n_runs, created, versions, seeding = row
        for key, v in (("name", name), ("config", config), ("config_hash", chash), ("campaign_seed", seed),
                       ("created", created), ("software_versions", versions), ("seeding", seeding)):
            if not isinstance(v, str):
                raise self._damaged(f"campaign: {key} must be text, got {type(v).__name__}")
        cfg = self._json("campaign: config", config, dict)
        if not re.fullmatch(r"[0-9a-f]{64}", chash):
            raise self._damaged("campaign: config_hash must be 64 hex digits (SHA-256)")
        if hashlib.sha256(config.encode("utf-8")).hexdigest() != chash:
            raise self._damaged("campaign: config does not hash to config_hash (the configuration was altered)")
        if not re.fullmatch(r"[0-9]{1,4000}", seed):
            raise self._damaged(f"campaign: campaign_seed must be a decimal integer >= 0, got {seed[:40]!r}")
        if isinstance(n_runs, bool) or not isinstance(n_runs, int) or not 1 <= n_runs <= MAX_STORE_RUNS:
            raise self._damaged(f"campaign: n_runs must be an integer in [1, {MAX_STORE_RUNS}], got {n_runs!r}")
        sv = self._json("campaign: software_versions", versions, dict)
        self.name: str = name
        self.config: dict[str, Any] = cfg
        self.config_hash: str = chash
        self.campaign_seed: int = int(seed)
        self.n_runs: int = n_runs
        self.created: str = created
        self.software_versions: dict[str, Any] = sv
        self.seeding: str = seeding

    def _json(self, where: str, text: Any, kind: type) -> Any:
        """``text`` parsed as JSON of type ``kind``, or the damage named."""
        if not isinstance(text, str):
            raise self._damaged(f"{where} must be JSON text, got {type(text).__name__}")
        if len(text) > MAX_FIELD_BYTES:
            raise self._damaged(f"{where} is longer than {MAX_FIELD_BYTES >> 20} MiB")
        try:
            v = json.loads(text)
        except (ValueError, RecursionError):
            raise self._damaged(f"{where} is not valid JSON") from None
        if not isinstance(v, kind):
            raise self._damaged(f"{where} must be a JSON {'object' if kind is dict else kind.__name__}, "
                                f"got {type(v).__name__}")
        return v

    def _run_fields(self, row: tuple[Any, ...]) -> RunRecord:
        """A ``runs`` row (``_COLS`` order) checked field by field, as a record without histories."""
        i, seed_text, status, metrics_text, passes_text, wall_s, finished = row
        if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < self.n_runs:
            raise self._damaged(f"a run row has run_index {i!r} (must be an integer in [0, {self.n_runs}))")
        w = f"run {i}"
        seed = self._json(f"{w}: seed_entropy", seed_text, dict)
        self._check_seed(w, i, seed)
        if not isinstance(status, str):
            raise self._damaged(f"{w}: status must be text, got {type(status).__name__}")
        metrics = self._json(f"{w}: metrics", metrics_text, dict)
        passes = self._json(f"{w}: passes", passes_text, dict)
        for k, v in passes.items():
            if not isinstance(v, bool):
                raise self._damaged(f"{w}: passes[{k!r}] must be true or false, got {str(v)[:40]!r}")
        if isinstance(wall_s, bool) or not isinstance(wall_s, int | float) or not (math.isfinite(wall_s)
                                                                                   and wall_s >= 0):
            raise self._damaged(f"{w}: wall_s must be a finite number >= 0, got {wall_s!r}")
        if not isinstance(finished, str):
            raise self._damaged(f"{w}: finished_utc must be text, got {type(finished).__name__}")
        return RunRecord(index=i, seed=seed, status=status, metrics=metrics, passes=passes,
                         wall_s=float(wall_s), finished_utc=finished, histories=None)

    def _check_seed(self, w: str, i: int, seed: dict[str, Any]) -> None:
        if set(seed) != {"entropy", "spawn_key", "pool_size"}:
            raise self._damaged(f"{w}: seed_entropy must hold entropy, spawn_key and pool_size, has "
                                f"{', '.join(sorted(seed)) or 'nothing'}")
        if self.seeding == SEEDING:
            want = seed_info(run_seed(self.campaign_seed, i))
            if seed != want:
                raise self._damaged(f"{w}: seed_entropy must be the campaign's seed of run {i} "
                                    f"({json.dumps(want)}), got {json.dumps(seed)[:200]}")
            return
        ent, key, pool = seed["entropy"], seed["spawn_key"], seed["pool_size"]

        def nonneg_int(v: Any) -> bool:
            return isinstance(v, int) and not isinstance(v, bool) and v >= 0

        if not (nonneg_int(ent) or (isinstance(ent, list) and 0 < len(ent) <= 64 and all(map(nonneg_int, ent)))):
            raise self._damaged(f"{w}: seed_entropy.entropy must be an integer >= 0, got {str(ent)[:60]!r}")
        if not (isinstance(key, list) and len(key) <= 64 and all(map(nonneg_int, key))):
            raise self._damaged(f"{w}: seed_entropy.spawn_key must be a list of integers >= 0, got {str(key)[:60]!r}")
        if not (nonneg_int(pool) and 4 <= pool <= 1024):
            raise self._damaged(f"{w}: seed_entropy.pool_size must be an integer in [4, 1024], got {pool!r}")

    def _history(self, i: int, name: Any, dtype: Any, n: Any, shape_text: Any, t_len: Any,
                 y_len: Any) -> tuple[int, list[int]]:
        """A ``histories`` row's header checked against its blob sizes: ``(n, y_shape)``."""
        w = f"run {i}: history {str(name)[:60]!r}"
        if not isinstance(name, str) or not name:
            raise self._damaged(f"run {i}: a history has the name {name!r} (must be non-empty text)")
        if dtype != HISTORY_DTYPE:
            raise self._damaged(f"{w}: dtype must be {HISTORY_DTYPE!r}, got {str(dtype)[:20]!r}")
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_HISTORY_BYTES // 4:
            raise self._damaged(f"{w}: n must be an integer in [1, {MAX_HISTORY_BYTES // 4}], got {n!r}")
        shape = self._json(f"{w}: y_shape", shape_text, list)
        if not (1 <= len(shape) <= 2 and shape[0] == n
                and all(isinstance(d, int) and not isinstance(d, bool) and 0 <= d <= MAX_HISTORY_BYTES
                        for d in shape)):
            raise self._damaged(f"{w}: y_shape must be [{n}] or [{n}, K], got {str(shape)[:60]}")
        size = 4 * math.prod(shape)
        if t_len != 4 * n:
            raise self._damaged(f"{w}: t holds {t_len!r} bytes, its header says {4 * n} ({n} float32)")
        if size > MAX_HISTORY_BYTES or y_len != size:
            raise self._damaged(f"{w}: y holds {y_len!r} bytes, its header says {size} (shape {shape} float32)")
        return n, shape

    # ------------------------------------------------------------------ make / open
    @classmethod
    def create(cls, path: str | Path, config: Mapping[str, Any], campaign_seed: int, n_runs: int,
               *, force: bool = False, name: str | None = None,
               extra_versions: Mapping[str, Any] | None = None) -> CampaignStore:
        """Create a new store at ``path`` and open it.

        An existing file at ``path`` is a ConfigError unless ``force`` (then it is replaced,
        with its WAL/SHM side files). The file is written aside and moved into place, so a
        crash never leaves a half-made store at ``path``.

        Parameters
        ----------
        path : str or Path
            The store file (its folder must exist).
        config : mapping
            The JSON-like campaign configuration (stored as canonical JSON, with its hash).
        campaign_seed : int
            The campaign's seed, >= 0.
        n_runs : int
            Planned number of runs, in [1, :data:`MAX_STORE_RUNS`].
        force : bool, optional
            Replace an existing file (default False).
        name : str, optional
            The campaign's name; defaults to ``config["name"]`` if that is a non-empty
            string, else the file's stem.
        extra_versions : mapping, optional
            Added to the software versions (e.g. the run function).

        Returns
        -------
        CampaignStore
            The new store, open.

        Raises
        ------
        ConfigError
            For bad arguments, a missing folder, an existing file without ``force``, or a
            folder that cannot be written.
        """
        p = Path(path)
        seed = check_count("campaign_seed", campaign_seed, 0)
        n = check_count("n_runs", n_runs, 1)
        if n > MAX_STORE_RUNS:
            raise ConfigError(f"n_runs must be <= {MAX_STORE_RUNS}, got {n}")
        if not isinstance(config, Mapping):
            raise ConfigError(f"config must be a dict, got {type(config).__name__}")
        text = canonical_json(config)
        chash = hashlib.sha256(text.encode("utf-8")).hexdigest()
        d = _new_store_folder(p, force)
        store_name = name if name is not None else (
            config["name"] if isinstance(config.get("name"), str) and config["name"] else p.stem)
        versions = _software_versions()
        if extra_versions:
            versions.update(_plain(dict(extra_versions), "extra_versions"))
        tmp = _temp_store_file(p, d)
        try:
            _write_new_store(tmp, (STORE_FORMAT, store_name, text, chash, str(seed), n,
                                   _utc_now(), json.dumps(versions, sort_keys=True), SEEDING))
            _put_store_in_place(tmp, p, force)
            _fsync_folder(d)
        finally:
            for side in ("", "-wal", "-shm", "-journal"):
                _remove(tmp.with_name(tmp.name + side))
        return cls.open(p, verify=False)  # just made: schema and campaign row are still checked

    @classmethod
    def open(cls, path: str | Path, *, verify: bool = True) -> CampaignStore:
        """Open an existing store (ConfigError if it does not exist or is not a store).

        The schema and the campaign row are always checked; with ``verify`` (the default)
        the whole store is too (:meth:`verify`), so a damaged store is a ConfigError naming
        the first damaged record before anything reads it. Opening writes nothing: a store
        of another configuration is left as it was.

        Parameters
        ----------
        path : str or Path
            The store file.
        verify : bool, optional
            Check the whole store (default True).

        Returns
        -------
        CampaignStore
            The store, open.

        Raises
        ------
        ConfigError
            When the file does not exist, is not a store, or is damaged.
        """
        p = Path(path)
        if not p.exists():
            raise ConfigError(f"campaign store {str(p)!r} does not exist")
        if not p.is_file():
            raise ConfigError(f"campaign store {str(p)!r} is not a regular file")
        try:
            conn = sqlite3.connect(_uri(p, "rw"), uri=True, isolation_level=None, timeout=30.0)
        except sqlite3.Error as exc:
            raise ConfigError(f"cannot open campaign store {str(p)!r} ({exc})") from None
        try:
            conn.execute("PRAGMA busy_timeout = 30000")
            conn.execute("PRAGMA synchronous = NORMAL")
            conn.execute("PRAGMA cache_size = -2000")  # page cache <= 2 MiB, whatever n_runs
            mode = conn.execute("PRAGMA journal_mode").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            conn.close()
            raise _open_error(p, exc) from None
        if str(mode).lower() != "wal":
            conn.close()
            raise ConfigError(f"{str(p)!r} is not a campaign store (journal mode {mode}, not wal)")
        st = cls(p, conn)
        if verify:
            try:
                st.verify()
            except BaseException:
                st.close()
                raise
        return st

    # ------------------------------------------------------------------ integrity
    def verify(self) -> int:
        """Check the whole store; return the number of runs in it.

        In one read transaction (a consistent snapshot, even while a campaign writes):
        SQLite's ``PRAGMA quick_check``; every run row (run index in range; ``seed_entropy``
        a JSON object equal to the campaign's seed of that run; ``status`` text;
        ``metrics`` a JSON object; ``passes`` a JSON object of booleans; ``wall_s`` finite
        >= 0; ``finished_utc`` text); every history (float32, its ``n`` and ``y_shape``
        matching the sizes of its blobs, its run in the store); and, in stores that keep
        them, the SHA-256 digest of every run's histories (a changed byte in a history is
        caught; a changed metric is left to :func:`~launchctl.campaign.replay_run`, which
        names it). The schema and the campaign row (its fields, and the configuration
        against its hash) were checked on open.

        Returns
        -------
        int
            The number of runs in the store.

        Raises
        ------
        ConfigError
            ``campaign store '<path>' is damaged: run <i>: <field> ...`` for the first
            damaged record (or the SQLite message for a damaged file).
        """
        conn = self.conn
        own = not conn.in_transaction
        self._verify_at: int | None = None
        try:
            if own:
                conn.execute("BEGIN")
            try:
                res = [str(r[0]) for r in conn.execute("PRAGMA quick_check(4)").fetchall()]
            except sqlite3.DatabaseError as exc:
                res = [str(exc)]
            qc = None
            if res != ["ok"]:
                lines = [r for r in res if not r.startswith("***")] or res or ["no answer"]
                qc = "; ".join(x[:200] for x in lines[:3])
            try:
                # the records first: a damaged record is named even when SQLite's check fails too
                n = self._verify_records()
            except sqlite3.DatabaseError as exc:
                if _busy(exc):
                    raise
                at = ("the first run cannot be read" if self._verify_at is None
                      else f"the runs after run {self._verify_at} cannot be read")
                raise self._damaged(f"SQLite: {exc} ({at}"
                                    + (f"; quick_check: {qc})" if qc and qc != str(exc) else ")")) from None
            if qc is not None:
                raise self._damaged(f"SQLite quick_check: {qc}")
        except sqlite3.DatabaseError as exc:
            if _busy(exc):
                raise _open_error(self.path, exc) from None
            raise self._damaged(f"SQLite: {exc}") from None
        finally:
            if own and conn.in_transaction:
                try:
                    conn.execute("ROLLBACK")
                except sqlite3.Error:
                    pass
        return n

    def _verify_records(self) -> int:
        conn = self.conn
        lim = MAX_FIELD_BYTES
        text_cols = ("seed_entropy", "status", "metrics", "passes")
        runs = conn.execute(
            "SELECT run_index, "
            + ", ".join(f"CASE WHEN length(CAST({c} AS BLOB)) <= {lim} THEN {c} END" for c in text_cols)
            + ", wall_s, finished_utc, "
            + ", ".join(f"length(CAST({c} AS BLOB))" for c in text_cols)
            + " FROM runs ORDER BY run_index")
        blobs = ", t, y" if self._digests else ""
        hist = conn.execute(
            "SELECT run_index, name, dtype, n, y_shape, length(CAST(t AS BLOB)), length(CAST(y AS BLOB)), "
            f"typeof(t), typeof(y){blobs} FROM histories ORDER BY run_index, name")
        digs = (conn.execute("SELECT run_index, sha256 FROM history_digests ORDER BY run_index")
                if self._digests else None)
        h = hist.fetchone()
        d = digs.fetchone() if digs is not None else None
        count = 0
        try:
            while True:
                rows = runs.fetchmany(256)
                if not rows:
                    break
                for full in rows:
                    row = full[:7]
                    for c, size in zip(text_cols, full[7:], strict=True):
                        if size is not None and size > lim:
                            raise self._damaged(f"run {row[0]!r}: {c} is longer than {lim >> 20} MiB")
                    rec = self._run_fields(row)
                    i = rec.index
                    count += 1
                    self._verify_at = i
                    hrows = []
                    while h is not None and (not isinstance(h[0], int) or h[0] <= i):
                        if h[0] != i:
                            raise self._damaged(f"a history {str(h[1])[:60]!r} belongs to run {h[0]!r}, "
                                                "which is not in the store")
                        if h[7] != "blob" or h[8] != "blob":
                            raise self._damaged(f"run {i}: history {str(h[1])[:60]!r}: t and y must be blobs, "
                                                f"are {h[7]} and {h[8]}")
                        self._history(i, h[1], h[2], h[3], h[4], h[5], h[6])
                        hrows.append(h)
                        h = hist.fetchone()
                    if digs is not None:
                        if d is not None and isinstance(d[0], int) and d[0] < i:
                            raise self._damaged(f"history_digests holds a digest of run {d[0]}, which is not in "
                                                "the store")
                        if d is None or d[0] != i:
                            raise self._damaged(f"run {i}: the digest of its histories is missing from "
                                                "history_digests")
                        if d[1] != _history_digest([r[1:5] + r[9:11] for r in hrows]):
                            names = ", ".join(repr(r[1]) for r in hrows) or "none"
                            raise self._damaged(f"run {i}: its histories ({names}) differ from what was written "
                                                "(SHA-256 digest mismatch)")
                        d = digs.fetchone()
            if h is not None:
                raise self._damaged(f"a history {str(h[1])[:60]!r} belongs to run {h[0]!r}, which is not in the store")
            if d is not None:
                raise self._damaged(f"history_digests holds a digest of run {d[0]!r}, which is not in the store")
        finally:
            runs.close()
            hist.close()
            if digs is not None:
                digs.close()
        return count

    # ------------------------------------------------------------------ checks
    def check_config(self, config: Mapping[str, Any]) -> None:
        """ConfigError unless ``config`` hashes to this store's configuration (nothing written).

        Parameters
        ----------
        config : mapping
            The configuration to compare (through :func:`config_hash`).

        Raises
        ------
        ConfigError
            Naming both hashes when they differ.
        """
        h = config_hash(config)
        if h != self.config_hash:
            raise ConfigError(f"store {str(self.path)!r} belongs to another configuration "
                              f"(hash {self.config_hash[:12]}, expected {h[:12]})")

    def check_campaign(self, config: Mapping[str, Any], campaign_seed: int, n_runs: int, *,
                       extend: bool = False) -> None:
        """:meth:`check_config`, and the campaign seed and number of runs must match.

        Parameters
        ----------
        config : mapping
            The configuration to compare.
        campaign_seed : int
            The campaign seed to compare.
        n_runs : int
            The number of runs to compare.
        extend : bool, optional
            Accept a larger ``n_runs`` than the store's too (the caller then
            :meth:`extend`-s the store); a smaller one is always a ConfigError naming both
            numbers. Default False.

        Raises
        ------
        ConfigError
            On any mismatch.
        """
        self.check_config(config)
        seed = check_count("campaign_seed", campaign_seed, 0)
        n = check_count("n_runs", n_runs, 1)
        if seed != self.campaign_seed:
            raise ConfigError(f"store {str(self.path)!r} was made with campaign_seed "
                              f"{self.campaign_seed}, got {seed}")
        if n < self.n_runs:
            raise ConfigError(f"store {str(self.path)!r} holds a campaign of n_runs={self.n_runs}, got n_runs={n}: "
                              f"a campaign cannot be shrunk (give n_runs >= {self.n_runs})")
        if n > self.n_runs and not extend:
            raise ConfigError(f"store {str(self.path)!r} was made for n_runs={self.n_runs}, got {n}")

    def extend(self, n_runs: int) -> None:
        """Raise the campaign's planned number of runs to ``n_runs`` (>= the current one).

        The runs already stored are kept as they are; runs ``n_runs_before .. n_runs - 1``
        become missing, and get the seeds they would have had in an ``n_runs`` campaign from
        the start (a run's seed depends only on the campaign seed and its index, see
        :func:`run_seed`), so an extended campaign equals a campaign of ``n_runs`` record for
        record. One transaction updates the ``campaign`` row's ``n_runs`` (checked to be
        still the value this store was opened with); a crash leaves the old or the new
        count, either a consistent store. The caller should hold the :class:`StoreLock`.
        ``n_runs`` equal to the current count does nothing; a smaller one is a ConfigError.

        Parameters
        ----------
        n_runs : int
            The new planned number of runs, in [current, :data:`MAX_STORE_RUNS`].

        Raises
        ------
        ConfigError
            For a smaller or too large count, a store changed since it was opened, or an
            SQLite failure.
        """
        n = check_count("n_runs", n_runs, 1)
        if n > MAX_STORE_RUNS:
            raise ConfigError(f"n_runs must be <= {MAX_STORE_RUNS}, got {n}")
        if n < self.n_runs:
            raise ConfigError(f"store {str(self.path)!r} holds a campaign of n_runs={self.n_runs}, got n_runs={n}: "
                              f"a campaign cannot be shrunk (give n_runs >= {self.n_runs})")
        if n == self.n_runs:
            return
        conn = self.conn
        try:
            conn.execute("BEGIN IMMEDIATE")
        except sqlite3.Error as exc:
            raise ConfigError(f"cannot extend campaign store {str(self.path)!r} (SQLite: {exc})") from None
        try:
            row = conn.execute("SELECT n_runs FROM campaign WHERE id = 1").fetchone()
            if row is None or row[0] != self.n_runs:
                raise ConfigError(f"campaign store {str(self.path)!r} changed while open (n_runs "
                                  f"{self.n_runs} when opened, now {None if row is None else row[0]!r})")
            cur = conn.execute("UPDATE campaign SET n_runs = ? WHERE id = 1 AND n_runs = ?", (n, self.n_runs))
            if cur.rowcount != 1:
                raise ConfigError(f"campaign store {str(self.path)!r}: the campaign row could not be updated")
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        try:
            conn.execute("COMMIT")
        except sqlite3.Error as exc:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            raise ConfigError(f"cannot extend campaign store {str(self.path)!r} (SQLite: {exc})") from None
        self.n_runs = n

    # ------------------------------------------------------------------ access
    @property
    def conn(self) -> sqlite3.Connection:
        if self._conn is None:
            raise ConfigError(f"campaign store {str(self.path)!r} is closed")
        return self._conn

    def close(self) -> None:
        """Close the store (idempotent)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __enter__(self) -> CampaignStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        return int(self.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def done_indices(self) -> set[int]:
        """Indices of the runs in the store.

        Returns
        -------
        set of int
            The stored run indices.
        """
        return {int(r[0]) for r in self.conn.execute("SELECT run_index FROM runs")}

    def done_mask(self) -> np.ndarray:
        """Boolean array (n_runs,): True where the run is in the store (1 byte per run).

        Returns
        -------
        numpy.ndarray (n_runs,) of bool
            ``mask[i]`` is True when run ``i`` is stored.
        """
        mask = np.zeros(self.n_runs, dtype=bool)
        cur = self.conn.execute("SELECT run_index FROM runs")
        try:
            while rows := cur.fetchmany(65536):
                idx = np.fromiter((r[0] for r in rows), dtype=np.int64, count=len(rows))
                mask[idx[(idx >= 0) & (idx < self.n_runs)]] = True
        finally:
            cur.close()
        return mask

    def missing_indices(self) -> list[int]:
        """Indices 0..n_runs-1 not in the store, increasing.

        Returns
        -------
        list of int
            The missing run indices.
        """
        return [int(i) for i in np.flatnonzero(~self.done_mask())]

    def write_run(self, index: int, record: RunRecord) -> None:
        """Insert one finished run (and its histories) in its own transaction.

        A run index already in the store, or outside 0..n_runs-1, is a ConfigError (the
        store is unchanged).

        Parameters
        ----------
        index : int
            The run's index; it must equal ``record.index``.
        record : RunRecord
            The run (:meth:`RunRecord.from_result`); its histories, if any, are stored as
            float32 with their digest.

        Raises
        ------
        ConfigError
            For a bad or duplicate index, or a record that is not a :class:`RunRecord`.
        """
        i = check_count("run index", index, 0)
        if i >= self.n_runs:
            raise ConfigError(f"run index must be < n_runs = {self.n_runs}, got {i}")
        if not isinstance(record, RunRecord):
            raise ConfigError(f"record must be a RunRecord, got {type(record).__name__}")
        if record.index != i:
            raise ConfigError(f"record of run {record.index} written as run {i}")
        row = (i, json.dumps(record.seed, sort_keys=True, separators=(",", ":")), record.status,
               json.dumps(record.metrics, sort_keys=True, separators=(",", ":"), allow_nan=True),
               json.dumps(record.passes, sort_keys=True, separators=(",", ":")),
               float(record.wall_s), record.finished_utc or _utc_now())
        hist_rows = []
        for name, (t, y) in sorted((record.histories or {}).items()):
            tt, yy = _as_history((t, y), f"run {i}: histories[{name!r}]")
            hist_rows.append((i, name, HISTORY_DTYPE, int(tt.size), json.dumps(list(yy.shape)),
                              tt.tobytes(), yy.tobytes()))
        digest = _history_digest([h[1:] for h in hist_rows]) if self._digests else None
        conn = self.conn
        conn.execute("BEGIN IMMEDIATE")
        try:
            conn.execute("INSERT INTO runs (run_index, seed_entropy, status, metrics, passes, wall_s, "
                         "finished_utc) VALUES (?, ?, ?, ?, ?, ?, ?)", row)
            if hist_rows:
                conn.executemany("INSERT INTO histories (run_index, name, dtype, n, y_shape, t, y) "
                                 "VALUES (?, ?, ?, ?, ?, ?, ?)", hist_rows)
            if digest is not None:
                conn.execute("INSERT INTO history_digests (run_index, sha256) VALUES (?, ?)", (i, digest))
        except sqlite3.IntegrityError:
            conn.execute("ROLLBACK")
            raise ConfigError(f"run {i} is already in the store {str(self.path)!r}") from None
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        conn.execute("COMMIT")

    def _record(self, row: tuple[Any, ...], histories: bool) -> RunRecord:
        rec = self._run_fields(row)
        if histories:
            rec.histories = self.run_histories(rec.index)
        return rec

    def _read_error(self, exc: sqlite3.Error) -> ConfigError:
        return ConfigError(f"campaign store {str(self.path)!r} cannot be read (SQLite: {exc})")

    _COLS = "run_index, seed_entropy, status, metrics, passes, wall_s, finished_utc"

    def get(self, index: int, *, histories: bool = True) -> RunRecord:
        """The record of run ``index`` (ConfigError if it is not in the store, or damaged).

        Parameters
        ----------
        index : int
            The run's index.
        histories : bool, optional
            Load its histories too (default True; else ``histories`` is None).

        Returns
        -------
        RunRecord
            The stored record.
        """
        try:
            row = self.conn.execute(f"SELECT {self._COLS} FROM runs WHERE run_index = ?",
                                    (int(index),)).fetchone()
            if row is None:
                raise ConfigError(f"run {index} is not in the store {str(self.path)!r}")
            return self._record(row, histories)
        except sqlite3.Error as exc:
            raise self._read_error(exc) from None

    def runs(self, *, histories: bool = False) -> Iterator[RunRecord]:
        """The records in index order, streamed (histories loaded only if asked).

        Parameters
        ----------
        histories : bool, optional
            Load each run's histories (default False: ``histories`` is None).

        Yields
        ------
        RunRecord
            One record per stored run, by increasing index.
        """
        try:
            cur = self.conn.execute(f"SELECT {self._COLS} FROM runs ORDER BY run_index")
        except sqlite3.Error as exc:
            raise self._read_error(exc) from None
        try:
            while True:
                try:
                    rows = cur.fetchmany(256)
                except sqlite3.Error as exc:
                    raise self._read_error(exc) from None
                if not rows:
                    return
                for row in rows:
                    yield self._record(row, histories)
        finally:
            cur.close()

    def _arrays(self, i: int, name: Any, dtype: Any, n: Any, shape: Any, tb: Any,
                yb: Any) -> History:
        """One stored history's arrays, its header checked against its blobs first."""
        n, shp = self._history(i, name, dtype, n, shape, len(tb) if isinstance(tb, bytes) else None,
                               len(yb) if isinstance(yb, bytes) else None)
        return (np.frombuffer(tb, dtype=HISTORY_DTYPE, count=n).copy(),
                np.frombuffer(yb, dtype=HISTORY_DTYPE).reshape(shp).copy())

    def run_histories(self, index: int) -> dict[str, History]:
        """The histories stored for run ``index`` (float32 arrays; ``{}`` if none).

        Parameters
        ----------
        index : int
            The run's index.

        Returns
        -------
        dict of str to (numpy.ndarray, numpy.ndarray)
            Name to ``(t, y)``: ``t`` (N,), ``y`` (N,) or (N, K), float32, in name order.
        """
        out: dict[str, History] = {}
        try:
            for name, dtype, n, shape, tb, yb in self.conn.execute(
                    "SELECT name, dtype, n, y_shape, t, y FROM histories WHERE run_index = ? ORDER BY name",
                    (int(index),)):
                out[name] = self._arrays(int(index), name, dtype, n, shape, tb, yb)
        except sqlite3.Error as exc:
            raise self._read_error(exc) from None
        return out

    def history_names(self) -> list[str]:
        """Names of the stored histories.

        Returns
        -------
        list of str
            The distinct names over all runs, sorted.
        """
        return [r[0] for r in self.conn.execute("SELECT DISTINCT name FROM histories ORDER BY name")]

    def histories(self, name: str, indices: Iterable[int] | None = None) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
        """``(run_index, t, y)`` of one history over the runs, in index order, streamed.

        Parameters
        ----------
        name : str
            The history's name.
        indices : iterable of int, optional
            Only these runs (default: every run that has the history).

        Yields
        ------
        run_index : int
            The run.
        t, y : numpy.ndarray
            Its history: ``t`` (N,), ``y`` (N,) or (N, K), float32.
        """
        wanted = None if indices is None else {int(i) for i in indices}
        try:
            cur = self.conn.execute("SELECT run_index, dtype, n, y_shape, t, y FROM histories "
                                    "WHERE name = ? ORDER BY run_index", (name,))
        except sqlite3.Error as exc:
            raise self._read_error(exc) from None
        try:
            while True:
                try:
                    row = cur.fetchone()
                except sqlite3.Error as exc:
                    raise self._read_error(exc) from None
                if row is None:
                    return
                i, dtype, n, shape, tb, yb = row
                if wanted is not None and i not in wanted:
                    continue
                if isinstance(i, bool) or not isinstance(i, int):
                    raise self._damaged(f"history {name!r} has run_index {i!r}")
                yield (i, *self._arrays(i, name, dtype, n, shape, tb, yb))
        finally:
            cur.close()

    def envelopes(self, name: str, t_grid: Any, percentiles: Iterable[float] = (1, 5, 50, 95, 99),
                  *, outside: str = "nan") -> Envelopes:
        """:func:`~launchctl.campaign.stats.percentile_envelopes` of one stored history.

        Parameters
        ----------
        name : str
            The history's name (:meth:`history_names`).
        t_grid : array_like (G,)
            Increasing grid times.
        percentiles : iterable of float, optional
            Percentiles in [0, 100] (default 1, 5, 50, 95, 99).
        outside : str, optional
            ``nan`` (default) or ``hold``, as in
            :func:`~launchctl.campaign.stats.percentile_envelopes`.

        Returns
        -------
        Envelopes
            The envelopes over every run that has the history.

        Raises
        ------
        ConfigError
            When no run has a history of that name.
        """
        if name not in self.history_names():
            raise ConfigError(f"no history {name!r} in the store (have {self.history_names()})")
        return percentile_envelopes(t_grid, ((t, y) for _, t, y in self.histories(name)),
                                    tuple(percentiles), outside=outside)

    def integrity_ok(self) -> bool:
        """SQLite's ``PRAGMA integrity_check`` says ok.

        Returns
        -------
        bool
            True when the first line of the check is ``ok``.
        """
        return bool(self.conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok")

    def __repr__(self) -> str:
        state = "closed" if self._conn is None else f"{len(self)}/{self.n_runs} runs"
        return f"CampaignStore({str(self.path)!r}, {state})"


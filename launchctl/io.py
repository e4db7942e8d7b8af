"""Atomic file output and safe input readers (no pickle, no eval).

Every file the project writes goes through :func:`atomic_write_bytes`: a temporary
file in the same directory, flushed and fsynced, then renamed over the target, so a
reader (or a crash) sees the old version or the new one, never half of one.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import Any, cast

from launchctl.errors import ConfigError


def json_walk(obj: Any, leaf: Callable[[Any], Any], *, mappings: type | tuple[type, ...] = dict,
              arrays: bool = True) -> Any:
    """``obj`` rebuilt from plain JSON containers, with ``leaf`` applied to every other value.

    Instances of ``mappings`` become dicts with string keys, lists and tuples become lists,
    numpy arrays become lists (with ``arrays``; without, an array is a leaf) and numpy
    scalars are unwrapped (``.item()``) before they are walked on.

    Parameters
    ----------
    obj : object
        The value to rebuild (nested mappings, sequences, arrays and scalars).
    leaf : callable
        Applied to every value that is not a container (nor, with ``arrays``, an array);
        its result takes the value's place.
    mappings : type or tuple of type, default dict
        The types walked as mappings.
    arrays : bool, default True
        Walk numpy arrays as lists; False: an array is passed to ``leaf`` whole.

    Returns
    -------
    object
        The rebuilt value: dicts, lists and whatever ``leaf`` returns.
    """
    import numpy as np

    def walk(v: Any) -> Any:
        if isinstance(v, mappings):
            return {str(k): walk(x) for k, x in cast(Mapping[Any, Any], v).items()}
        if isinstance(v, list | tuple):
            return [walk(x) for x in v]
        if arrays and isinstance(v, np.ndarray):
            return walk(v.tolist())
        if isinstance(v, np.generic):
            return walk(v.item())
        return leaf(v)

    return walk(obj)


def _finite_or_none(v: Any) -> Any:
    """A non-finite float as None, any other value unchanged."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    return v


def inf_as_text(v: Any) -> Any:
    """NaN as None, +-inf as the strings "inf" / "-inf", any other value unchanged.

    Parameters
    ----------
    v : object
        One leaf value (a :func:`json_walk` ``leaf``).

    Returns
    -------
    object
        None, ``"inf"``, ``"-inf"`` or ``v`` itself.
    """
    if isinstance(v, float):
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
    return v


def json_safe(obj: Any) -> Any:
    """Plain JSON data: numpy arrays to lists, numpy scalars unwrapped, non-finite floats to None.

    Parameters
    ----------
    obj : object
        Nested dicts, lists, tuples, numpy arrays and scalars.

    Returns
    -------
    object
        The same data made of dicts (string keys), lists and plain scalars.
    """
    return json_walk(obj, _finite_or_none)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temp file + fsync + rename).

    Parameters
    ----------
    path : str or pathlib.Path
        The file to write (replaced if it exists); its folder must exist.
    data : bytes
        The whole content of the file.

    Raises
    ------
    ConfigError
        The folder is missing (or not a folder) or no temporary file can be made in it.
    OSError
        The write or the rename failed (named after ``path``).
    """
    p = Path(path)
    d = p.parent if str(p.parent) else Path(".")
    if not d.is_dir():
        raise ConfigError(f"output folder {str(d)!r} {'is not a folder' if d.exists() else 'does not exist'}")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=d)
    except OSError as exc:
        raise ConfigError(f"cannot write {str(p)!r}: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, p)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and exc.filename is None and isinstance(exc.errno, int):
            # a full or read-only file system on the write itself: name the file it was for
            raise OSError(exc.errno, exc.strerror or str(exc), str(p)) from None
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """UTF-8 text version of :func:`atomic_write_bytes`.

    Parameters
    ----------
    path : str or pathlib.Path
        The file to write (replaced if it exists).
    text : str
        The whole content, written as UTF-8.
    """
    atomic_write_bytes(path, text.encode("utf-8"))


#: Size limit of every input file the project reads (vehicle, aero table, gains, program,
#: requirements): far above any real one, far below what would exhaust the memory.
MAX_INPUT_BYTES = 64 << 20
#: Size limit of the small JSON artifacts (gains files, pitch programs): a designed gain
#: schedule is ~20 kB and a targeted pitch program ~10 kB, so 16 MiB leaves a margin of
#: several hundred times while keeping the parsed JSON (Python objects, ~8 x the text)
#: well below a gigabyte.
MAX_JSON_ARTIFACT_BYTES = 16 << 20


def read_input_bytes(path: str | Path, what: str = "file", max_bytes: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of an input file; a missing, non-regular (``/dev/zero``, a folder, a FIFO)
    or oversized file, or any OS error, is a :class:`ConfigError` naming it.

    At most ``max_bytes + 1`` bytes are read, so a file that grows while it is read cannot
    exhaust the memory either. The file is opened without blocking and checked again on
    the open descriptor, so one swapped for a FIFO or a device between the check and the
    read is refused too (never a hang).

    Parameters
    ----------
    path : str or pathlib.Path
        The file to read.
    what : str, default "file"
        What the file is, to name it in an error (``"vehicle file"``).
    max_bytes : int, default MAX_INPUT_BYTES
        Size limit of the file, bytes.

    Returns
    -------
    bytes
        The whole content of the file.

    Raises
    ------
    ConfigError
        The file is missing, not a regular file, larger than ``max_bytes`` or unreadable.
    """
    import stat as _stat

    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise ConfigError(f"{what} {str(p)!r} does not exist") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{what} {str(p)!r} cannot be read ({getattr(exc, 'strerror', None) or exc})") from None
    if not _stat.S_ISREG(st.st_mode):
        raise ConfigError(f"{what} {str(p)!r} is not a regular file")
    if st.st_size > max_bytes:
        raise ConfigError(f"{what} {str(p)!r} is larger than the {max_bytes >> 20} MiB limit")
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(p, flags)
    except FileNotFoundError:
        raise ConfigError(f"{what} {str(p)!r} does not exist") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{what} {str(p)!r} cannot be read ({getattr(exc, 'strerror', None) or exc})") from None
    try:
        st = os.fstat(fd)
        if not _stat.S_ISREG(st.st_mode):
            raise ConfigError(f"{what} {str(p)!r} is not a regular file")
        if st.st_size > max_bytes:
            raise ConfigError(f"{what} {str(p)!r} is larger than the {max_bytes >> 20} MiB limit")
        with os.fdopen(fd, "rb") as f:
            fd = -1  # closed by the file object
            want = min(st.st_size, max_bytes) + 1  # (a read allocates its whole size first)
            raw = f.read(want)
            if len(raw) == want and want <= max_bytes:  # it grew since fstat: read on, to the bound
                raw += f.read(max_bytes + 1 - want)
    except OSError as exc:
        raise ConfigError(f"{what} {str(p)!r} cannot be read ({exc.strerror})") from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(raw) > max_bytes:
        raise ConfigError(f"{what} {str(p)!r} is larger than the {max_bytes >> 20} MiB limit")
    return raw


def read_json(path: str | Path, what: str = "file", max_bytes: int = MAX_INPUT_BYTES) -> dict[str, Any]:
    """Read a JSON object (at most ``max_bytes``); any problem is a :class:`ConfigError` naming the file.

    Parameters
    ----------
    path : str or pathlib.Path
        The JSON file.
    what : str, default "file"
        What the file is, to name it in an error.
    max_bytes : int, default MAX_INPUT_BYTES
        Size limit of the file, bytes.

    Returns
    -------
    dict of str to object
        The parsed top-level object.
    """
    p = Path(path)
    return json_object(read_input_bytes(p, what, max_bytes), f"{what} {str(p)!r}")


def json_object(raw: bytes, where: str) -> dict[str, Any]:
    """The JSON object in ``raw`` (UTF-8); anything else is a :class:`ConfigError` naming ``where``.

    Parameters
    ----------
    raw : bytes
        UTF-8 encoded JSON text.
    where : str
        Name of the source in an error message (``"gains file 'g.json'"``).

    Returns
    -------
    dict of str to object
        The parsed top-level object.

    Raises
    ------
    ConfigError
        ``raw`` is not valid UTF-8 JSON, or its top level is not an object.
    """
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ConfigError(f"{where} is not valid JSON ({exc.__class__.__name__})") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{where} must hold a JSON object")
    return doc


def publish_folder(build: Any, final: str | Path, *, owned: Collection[str] | None = None,
                   parents: bool = False) -> None:
    """Write a folder of outputs all at once: ``build(tmp)`` fills a temporary sibling
    folder, which then takes the place of ``final``.

    Where the kernel offers it (Linux ``renameat2(RENAME_EXCHANGE)``) the two folders are
    exchanged in one atomic step; elsewhere the old folder is moved aside and the new one
    moved in (two renames). Either way a crash or a kill leaves the old folder or the new
    one, never a mix of their files; the old one is removed after the swap, and a leftover
    ``.name.*.tmp`` or ``.old`` sibling is harmless.

    Parameters
    ----------
    build : callable
        ``build(tmp)`` writes the outputs into the temporary folder ``tmp``
        (a :class:`pathlib.Path`).
    final : str or pathlib.Path
        The folder the outputs are published as.
    owned : collection of str or None
        The names of the entries this output writes (a report's files). Every other
        entry of the old folder (a user's notes, another tool's output) is carried into the
        new one first (hard-linked where possible, else copied), so nothing the user keeps
        there is lost. None: the folder is the output's alone and is replaced whole.
    parents : bool, default False
        Create missing parent folders (else a missing parent is a ConfigError).

    Raises
    ------
    ConfigError
        The parent folder is missing (or cannot be created), or a write or rename failed.
    """
    import shutil

    p = Path(final)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir() and parents and not parent.exists():
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"cannot create the folder {str(parent)!r} ({exc.strerror})") from None
    if not parent.is_dir():
        raise ConfigError(f"output folder {str(parent)!r} does not exist")
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{p.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise ConfigError(f"cannot write {str(p)!r}: {exc.strerror}") from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        if owned is not None and p.is_dir():
            keep = set(owned)
            for entry in os.scandir(p):
                if entry.name not in keep:
                    _carry(Path(entry.path), tmp / entry.name)
        build(tmp)
        if p.exists():
            if _exchange(tmp, p):  # tmp now holds the old folder
                shutil.rmtree(tmp, ignore_errors=True)
                return
            old = Path(tempfile.mkdtemp(prefix=f".{p.name}.", suffix=".old", dir=parent))
            os.rmdir(old)
            os.replace(p, old)
            os.replace(tmp, p)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, p)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise ConfigError(f"cannot write {str(p)!r}: {exc.strerror or exc}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _carry(src: Path, dst: Path) -> None:
    """Copy a foreign entry of a folder being replaced into its replacement (files and
    folders hard-linked where the file system allows it, else copied; links kept as links)."""
    import shutil

    def link_or_copy(a: str, b: str) -> None:
        try:
            os.link(a, b)
        except OSError:
            shutil.copy2(a, b)

    if src.is_symlink():
        os.symlink(os.readlink(src), dst)
    elif src.is_dir():
        shutil.copytree(src, dst, symlinks=True, copy_function=link_or_copy)
    else:
        link_or_copy(str(src), str(dst))


def _exchange(a: Path, b: Path) -> bool:
    """Exchange two paths atomically (Linux ``renameat2`` with ``RENAME_EXCHANGE``); False
    where that is not available (another system, an old kernel, a file system without it)."""
    import ctypes
    import ctypes.util
    import sys

    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    return fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0

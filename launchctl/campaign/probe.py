"""Is a Dask scheduler answering at an address? Checked before a ``distributed.Client`` is made.

``distributed.Client(address)`` ends badly on an address where no scheduler answers: a
closed port waits for its whole timeout, an HTTP port (the dashboard's) is read as a
frame header and makes it try to allocate exabytes, ``tls://`` without a TLS
configuration, ``ucx://`` without UCX and an ``inproc://`` address of no listener raise
TypeError or ValueError, and the half-made client then blocks its process for twice the
timeout at exit. :func:`probe_scheduler` refuses each of these at once, with one
:class:`~launchctl.errors.ConfigError` naming the address and the cause.

A scheduler writes its handshake as soon as a connection is accepted (distributed's
``Comm.on_connection`` writes before it reads): over ``tcp://`` the first 8 bytes are the
little frame count of that message. The probe reads them and closes the connection (the
scheduler logs a connection closed before its handshake).

Trust: a scheduler that answers is trusted. The client deserializes what it sends (its
results are pickles), so ``--scheduler`` must name a cluster of your own (docs/cli.md).
"""

from __future__ import annotations

import importlib.util
import re
import socket
import struct

from launchctl.errors import ConfigError

#: A Dask handshake is a few hundred bytes; anything claiming more is not one.
MAX_HANDSHAKE_BYTES = 16 << 20

_HOSTPORT = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):([0-9]{1,5})$")


def probe_scheduler(address: str, timeout_s: float = 5.0) -> None:
    """Raise :class:`ConfigError` unless a Dask scheduler may be answering at ``address``.

    Parameters
    ----------
    address : str
        ``tcp://host:port``, ``tls://``, ``ws://``, ``wss://``, ``inproc://...`` or ``ucx://``.
    timeout_s : float
        Connect and handshake timeout.
    """
    scheme, _, rest = address.partition("://")
    where = f"the Dask scheduler at {address!r} (--scheduler)"
    if scheme == "inproc":
        from distributed.comm.inproc import global_manager

        try:
            listener = global_manager.get_listener_for(rest)
        except ValueError:  # an address of another process or host
            listener = None
        if listener is None:
            raise ConfigError(f"{where}: no scheduler listens at this in-process address (inproc:// only "
                              "reaches a scheduler started in this same process); give tcp://host:port")
        return
    if scheme == "ucx":
        if importlib.util.find_spec("ucp") is None and importlib.util.find_spec("distributed_ucxx") is None:
            raise ConfigError(f"{where}: ucx:// needs UCX for Python (ucx-py or distributed-ucxx), which is "
                              "not installed; give tcp://host:port")
        return
    if scheme in ("tls", "wss"):
        from distributed.security import Security

        try:
            ctx = Security().get_connection_args("client").get("ssl_context")
        except Exception as exc:  # noqa: BLE001 - a bad TLS configuration, any kind
            raise ConfigError(f"{where}: the TLS configuration of distributed cannot be used ({exc})") from None
        if ctx is None:
            raise ConfigError(f"{where}: {scheme}:// needs a TLS configuration (distributed.comm.tls.* in the "
                              "Dask configuration: CA file, client certificate and key)")
    m = _HOSTPORT.match(rest.rstrip("/").split("/", 1)[0])
    if m is None:
        return  # distributed's own parsing reports it
    host, port = m.group(1).strip("[]"), int(m.group(2))
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except TimeoutError:
        raise ConfigError(f"{where}: no answer within {timeout_s:g} s (host down or port filtered)") from None
    except OSError as exc:
        raise ConfigError(f"{where}: cannot connect ({exc.strerror or exc}): is the scheduler running?") from None
    try:
        if scheme != "tcp":
            return  # TLS and websockets: the connection is all that is checked here
        sock.settimeout(timeout_s)
        head = b""
        try:
            while len(head) < 8:
                chunk = sock.recv(8 - len(head))
                if not chunk:
                    break
                head += chunk
        except TimeoutError:
            pass
        except OSError as exc:
            raise ConfigError(f"{where}: the connection failed ({exc.strerror or exc})") from None
        if len(head) < 8:
            raise ConfigError(f"{where}: something answers at this port but sent no Dask handshake within "
                              f"{timeout_s:g} s: not a Dask scheduler (the dashboard's HTTP port? the scheduler's "
                              "port is 8786 by default)")
        (n,) = struct.unpack("Q", head)
        if not 0 < n <= MAX_HANDSHAKE_BYTES:
            raise ConfigError(f"{where}: what answers at this port does not speak the Dask protocol: not a Dask "
                              "scheduler")
    finally:
        sock.close()

"""Reaching a Dask scheduler: a bounded, checked connection (``--scheduler``,
``--connect-timeout``)."""

from __future__ import annotations

import math
import time
from typing import Any

from softlanding.core.errors import InputError

#: How long to try reaching a Dask scheduler before giving up [s] (``--connect-timeout``):
#: for the connection and its handshake, and again for the client's registration.
CONNECT_TIMEOUT_S = 10.0
#: Largest first message accepted from a would-be scheduler: a Dask handshake is about 100 B.
_HANDSHAKE_MAX_BYTES = 1 << 16


def _scheduler_error(address: str, why: str) -> InputError:
    return InputError("--scheduler", why, got=address)


def _host_port(address: str) -> tuple[str, int]:
    """``(host, port)`` of a ``tcp://HOST:PORT`` address (port 8786, Dask's, when omitted)."""
    rest = address.partition("://")[2].rstrip("/")
    if rest.startswith("["):  # [IPv6]:port
        host, _, tail = rest[1:].partition("]")
        port_text = tail.lstrip(":")
    elif rest.count(":") == 1:
        host, _, port_text = rest.partition(":")
    else:
        host, port_text = rest, ""
    if not host:
        raise _scheduler_error(address, "must be an address like tcp://HOST:PORT (no host)")
    if not port_text:
        return host, 8786
    if not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise _scheduler_error(address, "the port must be an integer in [1, 65535]")
    return host, int(port_text)


def probe_scheduler(address: str, timeout_s: float) -> dict[str, Any]:
    """Check that a Dask comm endpoint answers at ``tcp://HOST:PORT`` within ``timeout_s``.

    A Dask server (scheduler or worker) sends its handshake as soon as it accepts a
    connection: one message of the Dask TCP protocol (an 8-byte length, then frames whose
    msgpack payload holds ``compression``, ``python`` and ``pickle-protocol``). This reads at
    most :data:`_HANDSHAKE_MAX_BYTES` of it, with a deadline, and decodes it; the connection
    is then closed. Anything else (nothing listening, no answer, an HTTP server waiting for
    a request, another protocol's bytes) is an :class:`InputError` naming ``--scheduler``,
    never a hang or a huge allocation.

    Returns
    -------
    dict
        The peer's handshake.
    """
    import socket
    import struct

    host, port = _host_port(address)
    deadline = time.monotonic() + timeout_s
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except socket.gaierror as exc:
        raise _scheduler_error(address, f"unknown host {host!r} ({exc.strerror})") from None
    except TimeoutError:
        raise _scheduler_error(
            address, f"no connection within {timeout_s:g} s (--connect-timeout)"
        ) from None
    except OSError as exc:
        raise _scheduler_error(
            address, f"cannot connect: {exc.strerror or exc} (is a Dask scheduler running there?)"
        ) from None
    not_dask = "is not a Dask scheduler"

    def read(n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError
            sock.settimeout(left)
            part = sock.recv(n - len(buf))
            if not part:
                raise ConnectionResetError("closed")
            buf += part
        return buf

    try:
        with sock:
            try:
                head = read(8)
            except TimeoutError:
                raise _scheduler_error(
                    address,
                    f"{not_dask}: it accepted the connection but sent no Dask handshake within "
                    f"{timeout_s:g} s (--connect-timeout); an HTTP server or another service?",
                ) from None
            if head[:5] in (b"HTTP/", b"<!DOC", b"<html"):
                raise _scheduler_error(address, f"{not_dask}: it answers in HTTP")
            (size,) = struct.unpack("Q", head)  # as distributed.comm.tcp reads it
            if not 16 <= size <= _HANDSHAKE_MAX_BYTES:
                raise _scheduler_error(
                    address, f"{not_dask}: its first bytes are not a Dask handshake ({head!r})"
                )
            try:
                body = read(size)
            except TimeoutError:
                raise _scheduler_error(
                    address, f"{not_dask}: its handshake did not arrive within {timeout_s:g} s"
                ) from None
    except ConnectionError:
        raise _scheduler_error(address, f"{not_dask}: it closed the connection") from None
    except OSError as exc:
        raise _scheduler_error(address, f"connection failed: {exc.strerror or exc}") from None
    try:
        from distributed.protocol import loads
        from distributed.protocol.utils import unpack_frames

        hello = loads(unpack_frames(body), deserialize=False)
    except Exception:  # noqa: BLE001 - whatever the decoder raises, the bytes are not Dask's
        hello = None
    if not isinstance(hello, dict) or not {"compression", "python"} <= set(hello):
        raise _scheduler_error(address, f"{not_dask}: its first message is not a Dask handshake")
    return hello


def connect(address: str, timeout_s: float | None = None) -> Any:
    """A ``distributed.Client`` on the Dask scheduler at ``address``, or an
    :class:`InputError` naming ``--scheduler``.

    Bounded: a ``tcp://`` address is first probed for a Dask handshake
    (:func:`probe_scheduler`, at most ``timeout_s``), then the client registers (at most
    ``timeout_s`` again), and the peer must say it is a scheduler (a worker's address is
    refused). Other schemes (``tls://``, ...) skip the probe and rely on the client's own
    timeout. ``timeout_s`` defaults to :data:`CONNECT_TIMEOUT_S`.
    """
    timeout = CONNECT_TIMEOUT_S if timeout_s is None else float(timeout_s)
    if not (math.isfinite(timeout) and timeout > 0):
        raise InputError("--connect-timeout", "must be a number of seconds > 0", got=timeout_s)
    if address.partition("://")[0].lower() == "tcp":
        probe_scheduler(address, timeout)
    try:
        from distributed import Client

        client = Client(address, timeout=f"{timeout}s", set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - any failure to connect is one line, exit 2
        why = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise _scheduler_error(address, f"cannot connect: {why}") from None
    try:
        kind = client.scheduler_info().get("type")
    except Exception:  # noqa: BLE001
        kind = None
    if kind != "Scheduler":
        client.close()
        raise _scheduler_error(address, f"is not a Dask scheduler (it says {kind!r})")
    return client


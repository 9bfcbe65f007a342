"""One Redis script called over raw connections: the status read's round trip, lean.

:meth:`roverpath.store.plan_reads.PlanReads.probe` is the one Redis command of a status read
(``EVALSHA`` of :data:`~roverpath.store.plan_reads.PROBE_SCRIPT`). Through redis-py that one
command costs about as much CPU as the whole rest of the request: the pool's bookkeeping, the
retry wrapper, two timeout contexts, the observability hooks and argument encoding
(in process, the status read took 390 µs of CPU through redis-py and 214 µs with a raw call;
``docs/operations.md``, *Status reads*). :class:`ScriptLink` sends the same command, packed by
hiredis, on connections of its own, and parses the reply with hiredis, as redis-py does when
hiredis is installed, so the reply is the same Python value (bytes, int, None, lists).

What it keeps of a client:

- a bounded set of connections (``max_connections``; a burst waits for one to be free, up to
  the socket timeout, then fails as redis-py's blocking pool does);
- the URL's password, user name and database (``AUTH``, ``SELECT`` on connect) and a client
  name (``CLIENT SETNAME``);
- the connect timeout and the answer timeout; a connection that failed or timed out is closed,
  never reused;
- one retry on a fresh connection when a kept connection turns out dead (Redis restarted);
- ``NOSCRIPT`` (Redis restarted or ``SCRIPT FLUSH``): the script is loaded and the call sent
  again.

Failures are raised as redis-py's own exceptions (:class:`redis.ConnectionError`,
:class:`redis.TimeoutError`, :class:`redis.ResponseError`), so the API's handlers answer them as
they answer redis-py's (503 while Redis does not answer). :func:`script_link_for` gives a link
for ``redis://`` and ``unix://`` URLs and None for anything else (TLS, for one), where the
caller keeps redis-py's :class:`~redis.commands.core.AsyncScript`; that script stays the
readable reference, and ``tests/service/test_script_link.py`` holds the two to the same answers.
"""

from __future__ import annotations

import asyncio
import hashlib
from collections import deque
from dataclasses import dataclass
from typing import Any

import hiredis
import redis
from redis.asyncio.connection import UnixDomainSocketConnection, parse_url

#: bytes read from the socket at once (a probe's reply is a few dozen bytes)
READ_BYTES = 65536


@dataclass(frozen=True)
class LinkAddress:
    """Where a :class:`ScriptLink` connects and how it logs in."""

    host: str | None = None
    port: int = 6379
    path: str | None = None  # a unix socket, instead of host and port
    db: int = 0
    username: str | None = None
    password: str | None = None


def link_address(url: str) -> LinkAddress | None:
    """The address of a plain ``redis://`` or ``unix://`` URL; None for any other kind."""
    kwargs = parse_url(url)
    connection_class = kwargs.get("connection_class")
    if connection_class is UnixDomainSocketConnection:
        path = kwargs.get("path")
        if not path:
            return None
        host, port = None, 6379
    elif connection_class is None:
        path, host, port = (
            None,
            str(kwargs.get("host") or "localhost"),
            int(kwargs.get("port") or 6379),
        )
    else:  # TLS, or a connection class of its own
        return None
    return LinkAddress(
        host=host,
        port=port,
        path=path,
        db=int(kwargs.get("db") or 0),
        username=kwargs.get("username"),
        password=kwargs.get("password"),
    )


class _Link:
    """One connection: the streams and the reply parser."""

    __slots__ = ("parser", "reader", "writer")

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader = reader
        self.writer = writer
        self.parser = hiredis.Reader()

    async def reply(self) -> Any:
        while True:
            value = self.parser.gets()
            if value is not False:
                return value
            data = await self.reader.read(READ_BYTES)
            if not data:
                raise redis.ConnectionError("Redis closed the connection")
            self.parser.feed(data)

    def close(self) -> None:
        self.writer.close()


class ScriptLink:
    """Calls one Lua script (``EVALSHA``) as ``await link(keys=[...], args=[...])``."""

    def __init__(
        self,
        address: LinkAddress,
        script: str,
        *,
        connect_timeout_s: float,
        socket_timeout_s: float,
        max_connections: int = 128,
        client_name: str | None = None,
    ) -> None:
        self.address = address
        self.script = script
        self.sha = hashlib.sha1(script.encode()).hexdigest()
        self.connect_timeout_s = connect_timeout_s
        self.socket_timeout_s = socket_timeout_s
        self.client_name = client_name
        self._free: deque[_Link] = deque()
        self._slots = asyncio.Semaphore(max_connections)
        self._open = 0

    async def __call__(self, keys: list[Any], args: list[Any]) -> Any:
        command = _pack("EVALSHA", self.sha, len(keys), *keys, *args)
        if self._slots.locked():  # every connection busy: wait, as long as for an answer
            try:
                await asyncio.wait_for(self._slots.acquire(), self.socket_timeout_s)
            except TimeoutError as exc:
                raise redis.ConnectionError("No connection available.") from exc
        else:
            await self._slots.acquire()
        try:
            return await self._call(command)
        finally:
            self._slots.release()

    async def _call(self, command: bytes) -> Any:
        kept = bool(self._free)
        link = self._free.pop() if kept else await self._connect()
        try:
            value = await self._send(link, command)
        except redis.ConnectionError:
            self._drop(link)
            if not kept:
                raise
            # a kept connection can be dead (Redis restarted): once more, on a fresh one
            link = await self._connect()
            try:
                value = await self._send(link, command)
            except BaseException:
                self._drop(link)
                raise
        except BaseException:
            self._drop(link)  # a timeout or a cancel leaves a reply unread on the connection
            raise
        if isinstance(value, hiredis.ReplyError) and str(value).startswith("NOSCRIPT"):
            try:
                loaded = await self._send(link, _pack("SCRIPT", "LOAD", self.script))
                value = loaded if isinstance(loaded, hiredis.ReplyError) else None
                if value is None:
                    value = await self._send(link, command)
            except BaseException:
                self._drop(link)
                raise
        self._free.append(link)
        if isinstance(value, hiredis.ReplyError):
            raise redis.ResponseError(str(value))
        return value

    async def _send(self, link: _Link, command: bytes) -> Any:
        try:
            link.writer.write(command)
            async with asyncio.timeout(self.socket_timeout_s):
                return await link.reply()
        except TimeoutError as exc:
            raise redis.TimeoutError("Timeout reading from Redis") from exc
        except OSError as exc:
            raise _as_connection_error(exc) from exc

    async def _connect(self) -> _Link:
        a = self.address
        try:
            async with asyncio.timeout(self.connect_timeout_s):
                if a.path is not None:
                    reader, writer = await asyncio.open_unix_connection(a.path)
                else:
                    reader, writer = await asyncio.open_connection(a.host, a.port)
        except TimeoutError as exc:
            raise redis.TimeoutError("Timeout connecting to Redis") from exc
        except OSError as exc:
            raise _as_connection_error(exc) from exc
        link = _Link(reader, writer)
        self._open += 1
        try:
            setup: list[tuple[Any, ...]] = []
            if a.password is not None:
                setup.append(
                    ("AUTH", a.username, a.password) if a.username else ("AUTH", a.password)
                )
            if a.db:
                setup.append(("SELECT", a.db))
            if self.client_name:
                setup.append(("CLIENT", "SETNAME", self.client_name))
            for command in setup:
                value = await self._send(link, _pack(*command))
                if isinstance(value, hiredis.ReplyError):
                    raise redis.ConnectionError(f"Redis refused {command[0]}: {value}")
        except BaseException:
            self._drop(link)
            raise
        return link

    def _drop(self, link: _Link) -> None:
        self._open -= 1
        link.close()

    @property
    def open_connections(self) -> int:
        """Connections open now (in use or kept)."""
        return self._open

    async def aclose(self) -> None:
        while self._free:
            self._drop(self._free.pop())


def _pack(*parts: Any) -> bytes:
    """One command in Redis's protocol, packed by hiredis."""
    return hiredis.pack_command(parts)


def _as_connection_error(exc: BaseException) -> redis.ConnectionError:
    if isinstance(exc, redis.ConnectionError):
        return exc
    return redis.ConnectionError(f"Error connecting to Redis: {exc}")


def script_link_for(
    url: str,
    script: str,
    *,
    connect_timeout_s: float,
    socket_timeout_s: float,
    max_connections: int,
    client_name: str | None = None,
) -> ScriptLink | None:
    """A :class:`ScriptLink` for ``url``, or None where it cannot serve that kind of URL."""
    address = link_address(url)
    if address is None:
        return None
    return ScriptLink(
        address,
        script,
        connect_timeout_s=connect_timeout_s,
        socket_timeout_s=socket_timeout_s,
        max_connections=max_connections,
        client_name=client_name,
    )

"""The client's protocol without its I/O: what to send, how to read the answer, when to retry.

An API call is written once, as *steps*: a generator that yields the effects it needs —
:class:`Call` (an HTTP request, answered with its ``httpx.Response``), :class:`Pause` (a wait),
:class:`Open` and :data:`NEXT_LINE` (an event stream, read a line at a time), :class:`Emit`
(an item for the caller of a streaming call) — and returns the call's typed result. A
:class:`Runner` walks the steps, turning each :class:`Call` into one :class:`Send` or more under
the :class:`RetryPolicy`; the blocking client (client/sync.py) and the asyncio client
(client/aio.py) only perform what the runner asks, with ``httpx.Client`` or ``httpx.AsyncClient``.
An error the I/O raises (``httpx.TransportError``, an :class:`ApiError` of a refused stream) is
raised inside the steps, where it was asked for, so the steps handle it the same way for both.

The event stream is server-sent events (the WHATWG HTML standard, §9.2 "Server-sent events"):
``event:`` and ``data:`` lines, a blank line ending each event, ``:`` lines as comments (the
API's keep-alives).
"""

from __future__ import annotations

import itertools
import json
import time
from collections.abc import Awaitable, Callable, Generator
from dataclasses import dataclass, field
from email.utils import parsedate_to_datetime
from typing import Any, Generic, Literal, TypeAlias, TypedDict, TypeVar

import httpx

T = TypeVar("T")

TERMINAL = ("succeeded", "failed", "cancelled")
#: statuses retried after Retry-After: refusals that changed nothing on the server
RETRIED_STATUSES = (429, 503)
#: the wait before a retry of an answer without Retry-After: 0.5 s, 1 s, 2 s, …
BACKOFF_S = 0.5


# --- the records the API answers ------------------------------------------------------------------
class TerrainRecord(TypedDict):
    id: str
    name: str | None
    rows: int
    cols: int
    resolution_m: float
    size_m: list[float]
    z_min_m: float
    z_max_m: float
    nodata_cells: int
    source_format: str
    origin_m: list[float]
    georeferenced: bool
    created_at: float


class Progress(TypedDict):
    stage: str
    fraction: float
    message: str
    candidates: dict[str, str]


class PlanRecord(TypedDict):
    id: str
    status: Literal["queued", "planning", "simulating", "succeeded", "failed", "cancelled"]
    terrain_id: str
    created_at: float
    updated_at: float
    version: int
    progress: Progress
    request: dict[str, Any]
    error: dict[str, Any] | None
    result: dict[str, Any] | None
    links: dict[str, str]


#: one server-sent event: its name and its JSON data; ``("", {})`` is a keep-alive
Event: TypeAlias = tuple[str, dict[str, Any]]


# --- errors -------------------------------------------------------------------------------------
class ApiError(Exception):
    """An error answer from the API; ``problem`` is its RFC 9457 document."""

    def __init__(self, status: int, problem: dict[str, Any]) -> None:
        self.status = status
        self.problem = problem
        super().__init__(str(problem.get("detail") or problem.get("title") or f"HTTP {status}"))

    @property
    def is_client_error(self) -> bool:
        return 400 <= self.status < 500


class WaitStoppedError(Exception):
    """``wait`` ended because its ``stop`` said so."""


class PlanTimeoutError(TimeoutError):
    """``wait`` (or ``wait_path``) gave up before the plan finished."""


def api_error(response: httpx.Response) -> ApiError:
    """The :class:`ApiError` of an error answer that has been read: its problem document, or
    the reason and the start of the body when the answer is not JSON."""
    try:
        problem = response.json()
    except ValueError:
        problem = {"title": response.reason_phrase, "detail": response.text[:500]}
    if not isinstance(problem, dict):
        problem = {"detail": str(problem)}
    return ApiError(response.status_code, problem)


# --- requests and the effects the steps yield ---------------------------------------------------
@dataclass(frozen=True)
class Request:
    """One HTTP request, relative to the client's base URL; the fields are httpx's."""

    method: str
    path: str
    params: dict[str, Any] | None = None
    json: Any = None
    data: dict[str, str] | None = None
    files: dict[str, Any] | None = None
    headers: dict[str, str] | None = None

    def arguments(self) -> dict[str, Any]:
        """The keyword arguments of ``httpx.Client.request`` (and of the async one)."""
        fields = ("params", "json", "data", "files", "headers")
        return {"method": self.method, "url": self.path} | {f: getattr(self, f) for f in fields}


@dataclass(frozen=True)
class Call:
    """Send ``request`` under the retry policy; the answer is its ``httpx.Response``, read.
    ``checked``: an error answer raises :class:`ApiError`, a 429/503 is retried; unchecked:
    sent once, whatever the answer."""

    request: Request
    checked: bool = True


@dataclass(frozen=True)
class Send:
    """Send ``request`` once (what a :class:`Call` becomes); the answer is the response, read."""

    request: Request


@dataclass(frozen=True)
class Pause:
    """Wait ``seconds``: on the client's injectable ``sleep`` when ``backoff`` (a retry's
    wait), on the real clock otherwise (a poll)."""

    seconds: float
    backoff: bool = False


@dataclass(frozen=True)
class Open:
    """Open the event stream of ``request`` (a stream open before is closed); no retries, an
    error answer raises :class:`ApiError`. ``read_timeout_s``: the longest silence before
    ``httpx.ReadTimeout`` (None: no limit)."""

    request: Request
    read_timeout_s: float | None


@dataclass(frozen=True)
class NextLine:
    """The next line of the open stream; None where it ended."""


NEXT_LINE = NextLine()


@dataclass(frozen=True)
class Emit:
    """An item for the caller of a streaming call (``events``)."""

    item: Any


Effect: TypeAlias = Call | Pause | Open | NextLine | Emit
#: what the clients perform: the effects with each Call turned into Sends and Pauses
Primitive: TypeAlias = Send | Pause | Open | NextLine | Emit
#: an API call written once: it yields effects, is sent their answers, returns its result
Steps: TypeAlias = Generator[Effect, Any, T]


# --- retries ------------------------------------------------------------------------------------
def retry_delay_s(retry_after: str | None, attempt: int, *, now: float | None = None) -> float:
    """Seconds to wait before retry number ``attempt`` (0 = the first): the ``Retry-After``
    header's seconds or date (RFC 9110 §10.2.3) when it has one that parses, else a doubling
    back-off."""
    if retry_after:
        value = retry_after.strip()
        if value.isdigit():
            return float(value)
        try:
            when = parsedate_to_datetime(value).timestamp()
        except (TypeError, ValueError):
            pass
        else:
            return max(0.0, when - (time.time() if now is None else now))
    return BACKOFF_S * 2**attempt


def rewind(files: dict[str, Any] | None) -> None:
    """Seek an upload's file handles back to their start, so a retry sends them whole."""
    for item in (files or {}).values():
        handle = item[1] if isinstance(item, tuple) else item
        if hasattr(handle, "seek"):
            handle.seek(0)


@dataclass(frozen=True)
class RetryPolicy:
    """429 and 503 are retried, honouring ``Retry-After``, at most ``max_retries`` times and
    never waiting more than ``max_wait_s`` in all: the API answers those two statuses only for
    refusals that changed nothing (a rate limit, the parsers busy, the store unavailable or
    full, too many streams), so a retry cannot do anything twice."""

    max_retries: int
    max_wait_s: float

    def delay_s(self, response: httpx.Response, attempt: int, waited_s: float) -> float | None:
        """The wait before retrying ``response`` (retry number ``attempt``, ``waited_s``
        already waited), or None: no retry, the answer stands."""
        if response.status_code not in RETRIED_STATUSES or attempt >= self.max_retries:
            return None
        delay_s = retry_delay_s(response.headers.get("Retry-After"), attempt)
        return None if waited_s + delay_s > self.max_wait_s else delay_s

    def call(self, call: Call) -> Generator[Primitive, Any, httpx.Response]:
        """The Sends (and the Pauses between them) of one :class:`Call`; its answer."""
        waited_s = 0.0
        for attempt in itertools.count():
            response: httpx.Response = yield Send(call.request)
            delay_s = self.delay_s(response, attempt, waited_s) if call.checked else None
            if delay_s is None:
                break
            waited_s += delay_s
            yield Pause(delay_s, backoff=True)
            rewind(call.request.files)  # an uploaded file handle is sent again from its start
        if call.checked and response.status_code >= 400:
            raise api_error(response)
        return response


# --- walking the steps --------------------------------------------------------------------------
def _resume(steps: Generator[Any, Any, T], reply: Any, error: Exception | None) -> Any:
    return steps.send(reply) if error is None else steps.throw(error)


def _with_retries(steps: Steps[T], policy: RetryPolicy) -> Generator[Primitive, Any, T]:
    reply: Any = None
    error: Exception | None = None
    try:
        while True:
            try:
                effect = _resume(steps, reply, error)
            except StopIteration as stop:
                return stop.value
            reply, error = None, None
            try:
                if isinstance(effect, Call):
                    reply = yield from policy.call(effect)
                else:
                    reply = yield effect
            except Exception as exc:  # the I/O's, or an ApiError: the steps handle it
                error = exc
    finally:
        steps.close()


class Runner(Generic[T]):
    """Walks one call's steps for a client: iterate it for the :data:`Primitive` effects to
    perform, :meth:`answer` (or :meth:`fail`) each before the next; ``value`` is the call's
    result once the iteration has ended. Raises what the steps raise."""

    def __init__(self, steps: Steps[T], policy: RetryPolicy) -> None:
        self._steps = _with_retries(steps, policy)
        self._reply: Any = None
        self._error: Exception | None = None
        self.value: T | None = None

    def __iter__(self) -> Runner[T]:
        return self

    def __next__(self) -> Primitive:
        reply, error = self._reply, self._error
        self._reply, self._error = None, None
        try:
            return _resume(self._steps, reply, error)
        except StopIteration as stop:
            self.value = stop.value
            raise StopIteration from None

    def answer(self, reply: Any) -> None:
        self._reply = reply

    def fail(self, error: Exception) -> None:
        self._error = error

    def settle(self, perform: Callable[[], Any]) -> None:
        """Answer the effect with what ``perform()`` returns, or fail it with what it raises."""
        try:
            self._reply = perform()
        except Exception as exc:  # raised in the steps, where they asked for the effect
            self._error = exc

    async def settle_async(self, performing: Awaitable[Any]) -> None:
        """:meth:`settle` with an awaitable of the answer."""
        try:
            self._reply = await performing
        except Exception as exc:
            self._error = exc

    def close(self) -> None:
        self._steps.close()


# --- server-sent events -------------------------------------------------------------------------
@dataclass
class EventParser:
    """Server-sent events from their lines: :meth:`feed` each line; an event comes out at the
    blank line that ends it, its data parsed as JSON. With ``keepalives`` each comment line
    (the API's keep-alive) comes out as ``("", {})``."""

    keepalives: bool = False
    _event: str = "message"
    _data: list[str] = field(default_factory=list)

    def feed(self, line: str) -> Event | None:
        if not line:
            event, data = self._event, self._data
            self._event, self._data = "message", []
            return (event, json.loads("\n".join(data))) if data else None
        if line.startswith("event:"):
            self._event = line[6:].strip()
        elif line.startswith("data:"):
            self._data.append(line[5:].strip())
        elif line.startswith(":") and self.keepalives:
            return "", {}
        return None


def next_event(parser: EventParser) -> Steps[Event | None]:
    """The open stream's next event (or keep-alive, as ``parser`` says); None where the
    stream ended."""
    while (line := (yield NEXT_LINE)) is not None:
        if (event := parser.feed(line)) is not None:
            return event
    return None

"""What the two clients share: their options, and every API call as a method of both.

Each call of client/operations.py becomes a method through :class:`operation` (and
:class:`event_stream` for the one that streams): on a blocking client a plain method, on an
asyncio client an ``async def`` one (an async generator for the stream), with the call's
name, parameters and docstring. A client only says how it performs the effects
(``_drive``), so the two cannot differ in what they send, retry, raise or return.
"""

from __future__ import annotations

import functools
import inspect
import typing
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator
from typing import Any, Generic, ParamSpec, Protocol, TypeVar, overload

import httpx

from roverpath.client import operations as ops
from roverpath.client.protocol import (
    Event,
    NextLine,
    Open,
    Pause,
    Primitive,
    Request,
    RetryPolicy,
    Runner,
    Send,
    Steps,
)

P = ParamSpec("P")
T = TypeVar("T")
TransportT = TypeVar("TransportT")
SleepT = TypeVar("SleepT")


class Blocking(Protocol):
    """A client whose ``_drive`` performs the effects as they come (client/sync.py)."""

    max_retries: int
    max_retry_wait_s: float

    def _drive(self, runner: Runner[Any]) -> Iterator[Any]: ...


class Awaiting(Protocol):
    """A client whose ``_drive`` awaits each effect (client/aio.py)."""

    max_retries: int
    max_retry_wait_s: float

    def _drive(self, runner: Runner[Any]) -> AsyncIterator[Any]: ...


def _runner(client: Blocking | Awaiting, steps: Steps[Any]) -> Runner[Any]:
    return Runner(steps, RetryPolicy(client.max_retries, client.max_retry_wait_s))


class _Method:
    """What both kinds of method share: the steps, their docstring, and the method made for a
    client, with the steps' parameters and the result's type as its return annotation."""

    def __init__(self, steps: Callable[..., Steps[Any]]) -> None:
        self.steps = steps
        self.__doc__ = steps.__doc__
        self.name = steps.__name__

    def __set_name__(self, owner: type[Any], name: str) -> None:
        self.name = name

    @functools.cached_property
    def parameters(self) -> inspect.Signature:
        return inspect.signature(self.steps)

    def _bind(self, client: Any) -> Any:
        if client is None:
            return self
        awaiting = inspect.isasyncgenfunction(client._drive)
        method, returns = self._method(client) if not awaiting else self._coroutine(client)
        method = functools.wraps(self.steps)(method)
        method.__signature__ = self.parameters.replace(return_annotation=returns)  # type: ignore[attr-defined]
        # made once per client: the instance's attribute hides this descriptor from then on
        client.__dict__[self.name] = method
        return method

    def _method(self, client: Any) -> tuple[Callable[..., Any], Any]:
        raise NotImplementedError

    def _coroutine(self, client: Any) -> tuple[Callable[..., Any], Any]:
        raise NotImplementedError


class operation(_Method, Generic[P, T]):  # noqa: N801 (a descriptor, named as the methods are)
    """An API call as a method: ``T`` on a blocking client, an awaitable ``T`` on an asyncio
    one."""

    def __init__(self, steps: Callable[P, Steps[T]]) -> None:
        super().__init__(steps)

    @overload
    def __get__(self, client: None, owner: type[Any]) -> operation[P, T]: ...
    @overload
    def __get__(self, client: Blocking, owner: type[Any]) -> Callable[P, T]: ...
    @overload
    def __get__(self, client: Awaiting, owner: type[Any]) -> Callable[P, Awaitable[T]]: ...
    def __get__(self, client: Any, owner: type[Any]) -> Any:
        return self._bind(client)

    @functools.cached_property
    def result_type(self) -> Any:
        """What the steps return (``T``)."""
        return typing.get_args(typing.get_type_hints(self.steps)["return"])[2]

    def _method(self, client: Blocking) -> tuple[Callable[..., Any], Any]:
        def method(*args: Any, **kwargs: Any) -> Any:
            runner = _runner(client, self.steps(*args, **kwargs))
            for _ in client._drive(runner):
                pass  # a call that is not a stream emits nothing
            return runner.value

        return method, self.result_type

    def _coroutine(self, client: Awaiting) -> tuple[Callable[..., Any], Any]:
        async def method(*args: Any, **kwargs: Any) -> Any:
            runner = _runner(client, self.steps(*args, **kwargs))
            async for _ in client._drive(runner):
                pass
            return runner.value

        return method, self.result_type


class event_stream(_Method, Generic[P]):  # noqa: N801
    """A streaming API call as a method: an iterator of its events on a blocking client, an
    async iterator on an asyncio one."""

    def __init__(self, steps: Callable[P, Steps[None]]) -> None:
        super().__init__(steps)

    @overload
    def __get__(self, client: None, owner: type[Any]) -> event_stream[P]: ...
    @overload
    def __get__(self, client: Blocking, owner: type[Any]) -> Callable[P, Iterator[Event]]: ...
    @overload
    def __get__(self, client: Awaiting, owner: type[Any]) -> Callable[P, AsyncIterator[Event]]: ...
    def __get__(self, client: Any, owner: type[Any]) -> Any:
        return self._bind(client)

    def _method(self, client: Blocking) -> tuple[Callable[..., Any], Any]:
        def method(*args: Any, **kwargs: Any) -> Any:
            yield from client._drive(_runner(client, self.steps(*args, **kwargs)))

        return method, Iterator[Event]

    def _coroutine(self, client: Awaiting) -> tuple[Callable[..., Any], Any]:
        async def method(*args: Any, **kwargs: Any) -> Any:
            async for item in client._drive(_runner(client, self.steps(*args, **kwargs))):
                yield item

        return method, AsyncIterator[Event]


def http_options(base_url: str, api_key: str | None, timeout_s: float) -> dict[str, Any]:
    """The keyword arguments of ``httpx.Client`` (and ``httpx.AsyncClient``) for the API."""
    headers = {"Accept": "application/json"}
    if api_key:
        headers["X-API-Key"] = api_key
    return {"base_url": base_url.rstrip("/"), "headers": headers, "timeout": timeout_s}


def stream_request(
    http: httpx.Client | httpx.AsyncClient, request: Request, read_timeout_s: float | None
) -> httpx.Request:
    """``request`` for an event stream: the client's connect timeout, the stream's own read
    timeout."""
    timeout = httpx.Timeout(http.timeout.connect, read=read_timeout_s)
    return http.build_request(**request.arguments(), timeout=timeout)


def perform(effect: Primitive, io: Any) -> Any:
    """Hand ``effect`` (not an Emit) to ``io``, one call's I/O on a client: the answer, from a
    blocking client's; an awaitable of it, from an asyncio client's."""
    if isinstance(effect, Send):
        return io.send(effect.request)
    if isinstance(effect, Pause):
        return io.pause(effect.seconds, backoff=effect.backoff)
    if isinstance(effect, Open):
        return io.open(effect.request, effect.read_timeout_s)
    if isinstance(effect, NextLine):
        return io.next_line()
    raise TypeError(f"no I/O performs {effect!r}")


class ClientBase(Generic[TransportT, SleepT]):
    """The options and the methods of both clients.

    ``transport`` replaces httpx's (a test's app in process); ``sleep`` is the wait before a
    retry (tests move a clock with it). 429 and 503 are retried at most ``max_retries`` times,
    never waiting more than ``max_retry_wait_s`` in all (client/protocol.py: RetryPolicy)."""

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        api_key: str | None = None,
        timeout_s: float = 60.0,
        transport: TransportT | None = None,
        max_retries: int = 3,
        max_retry_wait_s: float = 60.0,
        sleep: SleepT | None = None,
    ) -> None:
        self.max_retries = max_retries
        self.max_retry_wait_s = max_retry_wait_s
        self._connect(http_options(base_url, api_key, timeout_s), transport, sleep)

    def _connect(
        self, options: dict[str, Any], transport: TransportT | None, sleep: SleepT | None
    ) -> None:
        raise NotImplementedError

    # --- terrains ---------------------------------------------------------------------------------
    upload_terrain = operation(ops.upload_terrain)
    upload_terrain_bytes = operation(ops.upload_terrain_bytes)
    fractal_terrain = operation(ops.fractal_terrain)
    get_terrain = operation(ops.get_terrain)
    list_terrains = operation(ops.list_terrains)
    delete_terrain = operation(ops.delete_terrain)
    elevation = operation(ops.elevation)
    elevation_array = operation(ops.elevation_array)
    elevation_npy = operation(ops.elevation_npy)
    # --- orthoimages and soil maps ----------------------------------------------------------------
    upload_image_bytes = operation(ops.upload_image_bytes)
    images = operation(ops.images)
    image_npy = operation(ops.image_npy)
    upload_soil_map = operation(ops.upload_soil_map)
    upload_soil_map_bytes = operation(ops.upload_soil_map_bytes)
    paint_soil_map = operation(ops.paint_soil_map)
    soil_map = operation(ops.soil_map)
    soil_maps = operation(ops.soil_maps)
    delete_soil_map = operation(ops.delete_soil_map)
    # --- plans ------------------------------------------------------------------------------------
    submit_plan = operation(ops.submit_plan)
    list_plans = operation(ops.list_plans)
    get_plan = operation(ops.get_plan)
    cancel_plan = operation(ops.cancel_plan)
    delete_plan = operation(ops.delete_plan)
    wait = operation(ops.wait)
    events = event_stream(ops.events)
    trajectory = operation(ops.trajectory)
    trajectory_csv = operation(ops.trajectory_csv)
    # --- operator paths and exports ---------------------------------------------------------------
    submit_path = operation(ops.submit_path)
    upload_path = operation(ops.upload_path)
    upload_path_bytes = operation(ops.upload_path_bytes)
    get_path = operation(ops.get_path)
    paths = operation(ops.paths)
    wait_path = operation(ops.wait_path)
    delete_operator_path = operation(ops.delete_operator_path)
    operator_trajectory = operation(ops.operator_trajectory)
    waypoints = operation(ops.waypoints)
    export_csv = operation(ops.export_csv)
    paths_geojson = operation(ops.paths_geojson)
    paths_geojson_bytes = operation(ops.paths_geojson_bytes)
    # --- the rest ---------------------------------------------------------------------------------
    presets = operation(ops.presets)
    limits = operation(ops.limits)
    ready = operation(ops.ready)

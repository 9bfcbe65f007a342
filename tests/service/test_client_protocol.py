"""The clients' protocol without I/O (roverpath/client/protocol.py): the server-sent-events
parser, the retry policy's bounds, and a call's steps walked by a Runner with made-up answers,
errors of the I/O raised where the steps asked."""

from __future__ import annotations

from typing import Any

import httpx
import pytest

from roverpath.client import operations as ops
from roverpath.client.protocol import (
    NEXT_LINE,
    ApiError,
    Emit,
    EventParser,
    Open,
    Pause,
    RetryPolicy,
    Runner,
    Send,
    Steps,
)

PLAN_ID = "a" * 32


def _answer(status: int, body: Any = None, headers: dict[str, str] | None = None) -> httpx.Response:
    return httpx.Response(status, json=body, headers=headers)


def test_events_come_out_at_the_blank_line_with_their_data_joined() -> None:
    parser = EventParser()
    lines = ["event: progress", 'data: {"a":', "data: 1}", ": keep-alive", "", "data: {}", ""]
    out = [parser.feed(line) for line in lines]
    assert out == [None, None, None, None, ("progress", {"a": 1}), None, ("message", {})]
    # an event without data is no event; with keepalives a comment is ("", {})
    quiet = EventParser(keepalives=True)
    assert [quiet.feed(line) for line in ["event: x", "", ":", ""]] == [None, None, ("", {}), None]


def test_the_retry_policy_is_bounded_by_count_and_by_total_wait() -> None:
    policy = RetryPolicy(max_retries=2, max_wait_s=10.0)
    limited = _answer(429, {"detail": "slow down"}, {"Retry-After": "4"})
    assert policy.delay_s(limited, 0, 0.0) == 4.0
    assert policy.delay_s(limited, 1, 4.0) == 4.0
    assert policy.delay_s(limited, 2, 8.0) is None  # the count
    assert policy.delay_s(limited, 1, 7.0) is None  # 7 + 4 s would pass the 10 s
    assert policy.delay_s(_answer(500, {}), 0, 0.0) is None  # not a refusal: never retried
    assert policy.delay_s(_answer(503, {}), 1, 0.0) == 1.0  # no Retry-After: back-off


def _walk(steps: Steps[Any], answers: list[Any], policy: RetryPolicy | None = None) -> Any:
    """Walk ``steps``, answering the effects in order from ``answers`` (an exception there is
    raised at that effect); (the effects, what was emitted, the result)."""
    runner = Runner(steps, policy or RetryPolicy(max_retries=3, max_wait_s=60.0))
    effects: list[Any] = []
    emitted: list[Any] = []
    for effect in runner:
        effects.append(effect)
        if isinstance(effect, Emit):
            emitted.append(effect.item)
            continue
        answer = answers.pop(0)
        if isinstance(answer, Exception):
            runner.fail(answer)
        else:
            runner.answer(answer)
    assert answers == [], "effects left unasked"
    return effects, emitted, runner.value


def test_a_call_is_sent_again_after_retry_after_and_its_answer_decoded() -> None:
    limited = _answer(429, {"detail": "wait"}, {"Retry-After": "3"})
    record = {"id": PLAN_ID, "status": "queued", "version": 1}
    effects, _, plan = _walk(ops.get_plan(PLAN_ID), [limited, None, _answer(200, record)])
    assert [type(e) for e in effects] == [Send, Pause, Send]
    assert effects[1] == Pause(3.0, backoff=True)
    assert effects[0].request.path == f"/api/v1/plans/{PLAN_ID}"
    assert plan == record


def test_an_error_answer_raises_its_problem_document() -> None:
    problem = {"type": "urn:roverpath:problem:not-found", "status": 404, "detail": "no plan"}
    with pytest.raises(ApiError) as info:
        _walk(ops.get_plan(PLAN_ID), [_answer(404, problem)])
    assert info.value.status == 404 and info.value.problem == problem
    assert str(info.value) == "no plan"
    # an answer that is not JSON keeps its reason and the start of its body
    with pytest.raises(ApiError) as info:
        _walk(ops.get_plan(PLAN_ID), [httpx.Response(502, text="<html>bad gateway</html>")])
    assert info.value.problem == {"title": "Bad Gateway", "detail": "<html>bad gateway</html>"}


def test_wait_reopens_a_dropped_stream_and_polls_when_one_is_refused() -> None:
    record = {"id": PLAN_ID, "status": "succeeded", "version": 5, "result": {"recommended": "B"}}
    progress = f'data: {{"id": "{PLAN_ID}", "status": "planning", "version": 2}}'
    seen: list[int] = []
    answers: list[Any] = [
        None,  # the stream opens
        "event: progress",
        progress,
        "",
        httpx.ReadError("dropped"),  # the connection drops: open again
        ApiError(429, {"detail": "too many streams"}),  # refused: poll instead
        _answer(200, {**record, "status": "simulating", "version": 3}, {"ETag": '"x.3"'}),
        None,  # the poll's pause
        _answer(200, {**record, "result": None}, {"ETag": '"x.5"'}),
        _answer(200, record),  # the finished plan, with its result
    ]
    effects, _, plan = _walk(
        ops.wait(PLAN_ID, on_progress=lambda p: seen.append(p["version"])), answers
    )
    kinds = [type(e).__name__ for e in effects]
    assert kinds == ["Open", *["NextLine"] * 4, "Open", "Send", "Pause", "Send", "Send"]
    assert effects[0].request.path == f"/api/v1/plans/{PLAN_ID}/events"
    assert effects[6].request.params == {"result": "false"} and effects[6].request.headers is None
    assert effects[8].request.headers == {"If-None-Match": '"x.3"'}  # conditional, after the first
    assert plan == record and seen == [2, 3, 5]


def test_events_emits_each_event_until_the_end() -> None:
    lines = ["event: progress", 'data: {"status": "queued"}', "", "event: end"]
    lines += ['data: {"status": "succeeded"}', "", "never read"]
    effects, emitted, _ = _walk(ops.events(PLAN_ID), [None, *lines[:-1]])
    assert isinstance(effects[0], Open) and effects[0].read_timeout_s is None
    assert effects.count(NEXT_LINE) == 6
    assert emitted == [("progress", {"status": "queued"}), ("end", {"status": "succeeded"})]

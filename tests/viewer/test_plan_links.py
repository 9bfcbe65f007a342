"""Plan links of the viewer (plan_links.py): which requests become the page, which redirect."""

from __future__ import annotations

from roverpath_viewer.plan_links import plan_of_path, route
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

PLAN = "0123456789abcdef0123456789abcdef"


def _get(path: str, *, websocket: bool = False) -> Request:
    headers = Headers([("Host", "x")] + ([("Upgrade", "websocket")] if websocket else []))
    return Request(path, headers)


def test_a_plan_path_is_served_the_page_and_names_its_plan() -> None:
    for path in (f"/plan/{PLAN}", f"/plan/{PLAN}/", f"/plan/{PLAN}?x=1"):
        routed = route(_get(path))
        assert isinstance(routed, Request) and routed.path == "/"
        assert plan_of_path(path) == PLAN


def test_the_query_form_redirects_to_the_path_form() -> None:
    answer = route(_get(f"/?plan={PLAN}"))
    assert isinstance(answer, Response) and answer.status_code == 302
    assert answer.headers["Location"] == f"/plan/{PLAN}"


def test_anything_else_reaches_viser_unchanged() -> None:
    for path in ("/", "/?plan=nothex", f"/?plan={PLAN}&plan={PLAN}", "/plan/../etc", "/plan/x"):
        request = _get(path)
        assert route(request) is request
        assert plan_of_path(path) is None
    handshake = _get(f"/plan/{PLAN}", websocket=True)
    assert route(handshake) is handshake  # the websocket keeps its path: the session reads it

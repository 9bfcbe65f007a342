"""Generated request ids: 32 hex digits, never repeated in a process or across a fork."""

from __future__ import annotations

import os
import re

from roverpath.observability.context import accepted_request_id, new_request_id

HEX_ID = re.compile(r"[0-9a-f]{32}")


def test_ids_are_32_hex_digits_and_distinct() -> None:
    ids = [new_request_id() for _ in range(10_000)]
    assert all(HEX_ID.fullmatch(i) for i in ids)
    assert len(set(ids)) == len(ids)


def test_a_forked_child_draws_its_own_prefix() -> None:
    parent = [new_request_id() for _ in range(3)]
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: report its next ids and leave at once
        os.close(read)
        os.write(write, " ".join(new_request_id() for _ in range(3)).encode())
        os._exit(0)
    os.close(write)
    child = os.read(read, 4096).decode().split()
    os.waitpid(pid, 0)
    os.close(read)
    assert len(child) == 3 and all(HEX_ID.fullmatch(i) for i in child)
    # the counter would give the child the parent's next ids: its own prefix keeps them apart
    assert {i[:16] for i in child}.isdisjoint({i[:16] for i in parent})
    assert set(child).isdisjoint({new_request_id() for _ in range(3)})


def test_a_plausible_client_id_is_kept_and_anything_else_replaced() -> None:
    assert accepted_request_id("ops-tool:42@a.b") == "ops-tool:42@a.b"
    for bad in ("", "x" * 129, "a b", "<script>", "id\r\nX-Evil: 1"):
        assert HEX_ID.fullmatch(accepted_request_id(bad))

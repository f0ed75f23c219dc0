"""impaired_loco.threads: every thread of the process, and a thread that ends meanwhile is not an error."""

from __future__ import annotations

import threading

from impaired_loco.threads import for_each_thread


def test_every_thread_is_visited_and_a_vanished_one_is_skipped():
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait)
    worker.start()
    try:
        seen: list[int] = []

        def apply(tid: int) -> None:
            seen.append(tid)
            if tid == worker.native_id:
                raise ProcessLookupError  # as when the thread ends between the listing and the call

        assert for_each_thread(apply) is None
        assert {threading.get_native_id(), worker.native_id} <= set(seen)
    finally:
        stop.set()
        worker.join()


def test_a_refusal_is_returned_as_its_reason():
    def refuse(tid: int) -> None:
        raise PermissionError("Operation not permitted")

    assert "not permitted" in for_each_thread(refuse)

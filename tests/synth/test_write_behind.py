"""The writer thread of ``data synth object``: order, completion, failures reach the caller."""

from __future__ import annotations

import threading

import pytest

from roadsight.synth.write_behind import write_behind


def test_every_item_is_written_before_it_is_yielded_in_order():
    written: list[int] = []
    seen = []
    for item in write_behind(range(7), written.append, depth=2):
        assert item in written
        seen.append(item)
    assert seen == list(range(7)) and written == list(range(7))


def test_writes_run_off_the_calling_thread():
    threads = set()
    list(write_behind(range(3), lambda _: threads.add(threading.get_ident())))
    assert threads and threading.get_ident() not in threads


def test_a_failed_write_is_raised_in_the_caller():
    def write(item: int) -> None:
        if item == 3:
            raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        list(write_behind(range(10), write))

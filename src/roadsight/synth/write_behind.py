"""Write frames on a background thread while the next frame renders.

Writing a frame is mostly PNG compression (zlib) and ``fsync``, and both release the GIL, so
one writer thread overlaps them with the (numpy) rendering of the next frame instead of
adding them to it. Frames are written in order, at most ``depth`` frames behind, so memory
stays bounded; a failed write is raised in the caller at the next frame or at the end.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")


def write_behind(items: Iterable[T], write: Callable[[T], object], depth: int = 2) -> Iterator[T]:
    """Yield each item of ``items`` once ``write(item)`` has finished for it."""
    pending: deque[tuple[T, Future]] = deque()
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="synth-writer") as pool:
        try:
            for item in items:
                pending.append((item, pool.submit(write, item)))
                while len(pending) > depth:
                    done, future = pending.popleft()
                    future.result()
                    yield done
            while pending:
                done, future = pending.popleft()
                future.result()
                yield done
        finally:
            for _, future in pending:
                future.cancel()

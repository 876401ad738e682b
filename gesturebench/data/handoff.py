"""A bounded queue from producer threads to one consumer that may stop listening at any time.

Why: a producer blocked on a full ``queue.Queue`` never learns that its consumer is gone (an
exception, a ``break``), and a thread that is never released is never joined. Every producer
here puts with a timeout and gives up once the consumer has called :meth:`Handoff.stop`; stop
also empties the queue, so nothing decoded is held after it.
"""

from __future__ import annotations

import contextlib
import queue
import threading
from typing import Generic, TypeVar

T = TypeVar("T")

__all__ = ["Handoff"]


class Handoff(Generic[T]):
    """At most ``depth`` items in flight; ``poll`` is how often a blocked producer checks for
    :meth:`stop`. :meth:`get` raises ``queue.Empty`` when ``timeout`` passes first."""

    def __init__(self, depth: int, *, poll: float = 0.05) -> None:
        self._queue: queue.Queue[T] = queue.Queue(maxsize=depth)
        self._stopped = threading.Event()
        self._poll = poll

    @property
    def stopped(self) -> bool:
        return self._stopped.is_set()

    def put(self, item: T) -> bool:
        """Wait for room; ``False`` (the item dropped) once the consumer has stopped."""
        while not self._stopped.is_set():
            with contextlib.suppress(queue.Full):
                self._queue.put(item, timeout=self._poll)
                return True
        return False

    def get(self, timeout: float | None = None) -> T:
        return self._queue.get(timeout=timeout)

    def stop(self) -> None:
        """No more items are taken, and those waiting are dropped (a producer blocked on a full
        queue wakes within ``poll``)."""
        self._stopped.set()
        with contextlib.suppress(queue.Empty):
            while True:
                self._queue.get_nowait()

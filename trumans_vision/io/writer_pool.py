"""A small pool of writer threads behind a bounded queue: file encoding and fsync overlap the next frame's
compute, memory stays bounded, and the first write error surfaces in the caller.

Each task is a plain callable that writes ONE file through :func:`trumans_vision.io.atomic_write` (so a
failed task leaves no partial file). Encoders (OpenCV, OpenImageIO, zlib) and ``fsync`` release the GIL,
so a couple of threads overlap them with torch work. Semantics:

* :meth:`WriterPool.submit` blocks while ``max_pending`` tasks wait (back-pressure: the producer never
  runs more than ``max_pending`` frames ahead of the disk);
* the first exception of any task is re-raised (the same exception object) by the next
  :meth:`~WriterPool.submit`, :meth:`~WriterPool.flush` or :meth:`~WriterPool.close`; tasks queued after a
  failure are dropped, never half-run;
* ``with WriterPool() as pool:`` flushes on a clean exit; on an exception it drops the queued tasks and
  waits for the running ones, so no thread writes after the ``with`` block;
* ``workers=0`` runs every task inline in :meth:`submit` (same results, no threads).

Example::

    with WriterPool(workers=2, max_pending=16) as pool:
        for frame in frames:
            img = render(frame)                      # compute
            pool.submit(write_png16, path(frame), img)  # encode + fsync in the background
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable

from trumans_vision._checks import UsageError

__all__ = ["WriterPool"]

_STOP = object()


class WriterPool:
    """Bounded writer pool (see the module docstring). Not reusable after :meth:`close`."""

    def __init__(self, workers: int = 2, max_pending: int = 16):
        if workers < 0:
            raise UsageError(f"workers: expected a count >= 0, got {workers}")
        if max_pending < 1:
            raise UsageError(f"max_pending: expected a positive queue size, got {max_pending}")
        self._error: BaseException | None = None
        self._lock = threading.Lock()
        self._closed = False
        self._q: queue.Queue = queue.Queue(maxsize=max_pending)
        self._threads = [threading.Thread(target=self._work, name=f"writer-{i}", daemon=True) for i in range(workers)]
        for t in self._threads:
            t.start()

    # ------------------------------------------------------------------------------------- producer
    def submit(self, fn: Callable, *args, **kwargs) -> None:
        """Queue ``fn(*args, **kwargs)``; blocks while the queue is full; raises the first earlier error."""
        if self._closed:
            raise RuntimeError("WriterPool: submit after close")
        self._raise()
        if not self._threads:
            fn(*args, **kwargs)
            return
        self._q.put((fn, args, kwargs))

    def flush(self) -> None:
        """Wait until every queued task has run; raise the first error of any task."""
        if self._threads:
            self._q.join()
        self._raise()

    def close(self, *, drop: bool = False) -> None:
        """Stop the threads (after running the queued tasks, or dropping them with ``drop``); raise the
        first task error unless ``drop``."""
        if self._closed:
            return
        if drop:
            self._fail(None)
        try:
            if not drop:
                self.flush()
        finally:
            self._closed = True
            for _ in self._threads:
                self._q.put(_STOP)
            for t in self._threads:
                t.join()

    def __enter__(self) -> WriterPool:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(drop=exc_type is not None)

    # --------------------------------------------------------------------------------------- worker
    def _work(self) -> None:
        while True:
            item = self._q.get()
            try:
                if item is _STOP:
                    return
                if self._error is None and not self._dropping:
                    fn, args, kwargs = item
                    try:
                        fn(*args, **kwargs)
                    except BaseException as e:  # noqa: BLE001 - handed to the producer
                        self._fail(e)
            finally:
                self._q.task_done()

    _dropping = False

    def _fail(self, e: BaseException | None) -> None:
        with self._lock:
            if e is None:
                self._dropping = True
            elif self._error is None:
                self._error = e

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error

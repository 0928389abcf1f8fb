"""trumans_vision.io.writer_pool: tasks all run, the queue bounds the producer, the first error surfaces,
a failing atomic write leaves no partial file."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from tests.fixtures.readonly import read_only_dir
from trumans_vision.io import atomic_write_bytes, read_png16, write_png16
from trumans_vision.io.writer_pool import WriterPool


@pytest.mark.parametrize("workers", [0, 1, 3])
def test_every_task_writes_its_file(tmp_path, workers):
    imgs = [np.full((4, 5), i * 1000, np.uint16) for i in range(20)]
    with WriterPool(workers=workers, max_pending=4) as pool:
        for i, img in enumerate(imgs):
            pool.submit(write_png16, tmp_path / f"{i:03d}.png", img)
    for i, img in enumerate(imgs):
        np.testing.assert_array_equal(read_png16(tmp_path / f"{i:03d}.png"), img)


def test_bounded_queue_blocks_the_producer():
    gate = threading.Event()
    pool = WriterPool(workers=1, max_pending=2)
    pool.submit(gate.wait)          # running
    pool.submit(lambda: None)       # queued 1
    pool.submit(lambda: None)       # queued 2: the queue is full now
    done = threading.Event()
    t = threading.Thread(target=lambda: (pool.submit(lambda: None), done.set()))
    t.start()
    time.sleep(0.3)
    assert not done.is_set()        # the fourth submit waits for room
    gate.set()
    t.join(5)
    assert done.is_set()
    pool.close()


def test_first_error_surfaces_and_later_tasks_are_dropped(tmp_path):
    ran = []

    def boom():
        raise OSError("disk full (simulated)")

    pool = WriterPool(workers=2, max_pending=8)
    pool.submit(boom)
    with pytest.raises(OSError, match="disk full"):
        for i in range(100):
            pool.submit(ran.append, i)
            time.sleep(0.01)
    assert len(ran) < 100
    pool.close(drop=True)
    with pytest.raises(RuntimeError, match="after close"):
        pool.submit(ran.append, 0)


def test_read_only_folder_fails_without_a_partial_file(tmp_path):
    with read_only_dir(tmp_path / "ro") as ro:
        with pytest.raises(PermissionError, match=str(ro)):
            with WriterPool(workers=2) as pool:
                pool.submit(atomic_write_bytes, ro / "a.bin", b"x" * 1000)
        assert list(ro.iterdir()) == []

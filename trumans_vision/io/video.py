"""Video decoding with verified seeks (OpenCV): :class:`VideoReader`, RGB (H, W, 3) uint8 frames."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError, UsageError

__all__ = ["VideoReader"]


class VideoReader:
    """Frames of one ``video_render/<seg>.pkl.mp4`` through OpenCV, as RGB (H, W, 3) uint8.

    Sequential reads decode forward; a backward or long forward jump seeks, then checks the decoder's
    reported position and, if it is not the requested frame, reopens and decodes forward from frame 0
    (so every returned frame is the frame asked for). Open lazily; ``close()`` or use as a context manager.
    """

    def __init__(self, path: str | Path, *, max_skip: int = 60):
        self.path = Path(path)
        self.max_skip = max_skip
        self._cap = None
        self._pos = 0  # index of the next frame the decoder returns
        self.seeks_verified = 0
        self.seek_fallbacks = 0

    def _open(self):
        import cv2

        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: video not found")
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise DataError(f"{self.path}: video cannot be opened (truncated or corrupt?)")
        self._cap = cap
        self._pos = 0
        return cap

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
        self._cap = None

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_cap"] = None
        d["_pos"] = 0
        return d

    @property
    def reported_frame_count(self) -> int:
        """Frame count from the container header (cheap; trust :meth:`count_frames` for truncation)."""
        import cv2

        cap = self._cap or self._open()
        return int(cap.get(cv2.CAP_PROP_FRAME_COUNT))

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        import cv2

        cap = self._cap or self._open()
        return int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))

    @property
    def fps(self) -> float:
        import cv2

        cap = self._cap or self._open()
        return float(cap.get(cv2.CAP_PROP_FPS))

    def _decode(self, index: int) -> np.ndarray:
        import cv2

        ok, frame = self._cap.read()
        if not ok or frame is None:
            self.close()
            raise DataError(f"{self.path}: frame {index} cannot be decoded (video truncated?)")
        self._pos += 1
        return cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)

    def _seek(self, index: int) -> bool:
        """Position the decoder so the next read returns frame ``index``; True when it used a seek."""
        import cv2

        cap = self._cap
        if 0 <= index - self._pos <= self.max_skip:
            self._seek_forward(index)
            return False
        cap.set(cv2.CAP_PROP_POS_FRAMES, index)
        if int(round(cap.get(cv2.CAP_PROP_POS_FRAMES))) == index:
            self._pos = index
            return True
        self._fallback(index)
        return False

    def _fallback(self, index: int) -> None:
        """Unreliable seek: reopen and decode forward from frame 0."""
        self.seek_fallbacks += 1
        self.close()
        self._open()
        self._seek_forward(index)

    def _seek_forward(self, index: int) -> None:
        while self._pos < index:
            if not self._cap.grab():
                self.close()
                raise DataError(f"{self.path}: frame {self._pos} cannot be decoded (video truncated?)")
            self._pos += 1

    def _timestamp_ok(self, index: int) -> bool:
        """The frame just decoded carries the timestamp of frame ``index`` (within half a frame)."""
        import cv2

        fps = self._cap.get(cv2.CAP_PROP_FPS)
        if not fps > 0:
            return True
        return abs(self._cap.get(cv2.CAP_PROP_POS_MSEC) - index * 1000.0 / fps) < 500.0 / fps

    def read(self, index: int) -> np.ndarray:
        """Frame ``index`` (0-based) -> (H, W, 3) uint8 RGB.

        After a seek the decoded frame's timestamp is checked; a mismatch falls back to sequential decoding.
        """
        if index < 0:
            raise UsageError(f"index: expected >= 0, got {index}")
        if self._cap is None:
            self._open()
        seeked = self._seek(index) if index != self._pos else False
        frame = self._decode(index)
        if seeked:
            if self._timestamp_ok(index):
                self.seeks_verified += 1
            else:
                self._fallback(index)
                frame = self._decode(index)
        return frame

    def frames(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]:
        """Decode frames ``start..stop-1`` sequentially (one verified seek to ``start`` if needed);
        ``stop=None`` reads to the end of the video. Frames are (H, W, 3) uint8 RGB."""
        import cv2

        if stop is not None and start >= stop:
            return
        if self._cap is None:
            self._open()
        i = start
        if start != self._pos:
            yield self.read(start)
            i += 1
        while stop is None or i < stop:
            if stop is not None:
                yield self._decode(i)
            else:
                ok, frame = self._cap.read()
                if not ok:
                    return
                self._pos += 1
                yield cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
            i += 1

    def count_frames(self) -> int:
        """Decode the whole video and count the frames (slow; exact)."""
        self.close()
        self._open()
        n = 0
        while self._cap.grab():
            n += 1
        self.close()
        return n

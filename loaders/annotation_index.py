"""A peer dataset's annotation index, built once into array files in the cache folder.

3DPW, RICH and DAMON keep their labels in pickles, XMLs, OBJs and object arrays that are slow to parse
and from which a sample's box needs a posed body. :class:`AnnotationIndex` holds what a sample needs
(boxes, keypoints, camera-frame parameters, contact bits, valid flags) as one ``.npy`` per array, one
row per sample, read with one ``pread`` per array (:class:`~trumans_vision.io.segment_arrays.NpyRows`),
so ``__getitem__`` decodes the image and reads rows::

    <cache>/annotations/<dataset>-<settings hash>-<sources hash>/
        meta.json        dataset, root, settings, sources [(path, size, mtime_ns)], builder version,
                         and what the builder adds (names tables, body blocks); written last
        <name>.npy       (N, ...) one row per sample (or per group of samples, e.g. RICH's contact rows
                         shared by the cameras of a frame)

``<cache>`` is ``$TRUMANS_VISION_CACHE`` (else ``$XDG_CACHE_HOME/trumans_vision``, else
``~/.cache/trumans_vision``): the dataset folder may be read-only. The sources hash covers every source
file's path, size and modification time, so editing, adding or removing a file gives a new key and the
index is rebuilt; the settings hash covers the loader arguments that change the arrays (topology, model
file, split ...). A build writes into a temporary folder renamed into place (concurrent first uses in
DataLoader workers or parallel jobs build at most once each and never see a partial index); folders of
the same dataset and settings with other sources are removed then. When the cache folder cannot be
written, the index is kept in memory (a warning says so) and rebuilt by the next process.

Example::

    idx = AnnotationIndex.open("3dpw", root, {"split": "train"}, sources, build=lambda: {"bbox": boxes})
    idx.row("bbox", 12)          # (4,) float32, one pread
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

__all__ = ["AnnotationIndex", "source_stamps", "pack_blocks", "unpack_blocks", "annotation_cache_dir"]

BUILDER_VERSION = 1


def annotation_cache_dir() -> Path:
    """``<cache>/annotations`` (see the module docstring for ``<cache>``)."""
    from trumans_vision.body.mannequin import cache_root

    return cache_root() / "annotations"


def source_stamps(paths: Sequence[str | Path]) -> list[list]:
    """``[[path, size, mtime_ns], ...]`` of ``paths`` (sorted; FileNotFoundError names a missing one)."""
    out = []
    for p in sorted(str(x) for x in paths):
        try:
            st = os.stat(p)
        except FileNotFoundError:
            raise FileNotFoundError(f"{p}: annotation source file not found") from None
        out.append([p, int(st.st_size), int(st.st_mtime_ns)])
    return out


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def pack_blocks(rows: Sequence[Mapping[str, np.ndarray]], blocks: Sequence[str]) -> tuple[np.ndarray, dict]:
    """Per-sample dicts of 1-D arrays -> one (N, D) float32 array and ``{block: [start, stop]}``."""
    spans, a = {}, 0
    widths = {}
    for k in blocks:
        widths[k] = max((np.asarray(r[k]).size for r in rows if k in r), default=0)
        spans[k] = [a, a + widths[k]]
        a += widths[k]
    out = np.zeros((len(rows), a), np.float32)
    for i, r in enumerate(rows):
        for k in blocks:
            if k in r:
                v = np.asarray(r[k], np.float32).reshape(-1)
                out[i, spans[k][0]:spans[k][0] + v.size] = v
    return out, spans


def unpack_blocks(row: np.ndarray, spans: Mapping[str, Sequence[int]]) -> dict[str, np.ndarray]:
    """One row of :func:`pack_blocks` -> ``{block: (n,) float32}``."""
    return {k: row[a:b] for k, (a, b) in spans.items()}


class AnnotationIndex:
    """Array rows of a built index: :meth:`row` (one pread), :meth:`read` (whole array), ``meta``.

    Holds no open file; pickles to DataLoader workers as a path and a small dict.
    """

    def __init__(self, folder: Path | None, meta: dict, arrays: dict | None = None):
        self.folder = folder
        self.meta = meta
        self._mem = arrays  # in-memory fallback when the cache cannot be written
        self._files: dict = {}

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_files"] = {}
        return d

    def _file(self, name: str):
        from trumans_vision.io.segment_arrays import NpyRows

        f = self._files.get(name)
        if f is None:
            if name not in self.meta["arrays"]:
                raise KeyError(f"annotation index {self.folder}: no array {name!r}")
            f = self._files[name] = NpyRows(self.folder / f"{name}.npy")
        return f

    def row(self, name: str, i: int) -> np.ndarray:
        """Row ``i`` of array ``name`` (a copy)."""
        if self._mem is not None:
            return np.array(self._mem[name][int(i)])
        return self._file(name).row(int(i))

    def read(self, name: str) -> np.ndarray:
        """The whole array ``name``."""
        if self._mem is not None:
            return np.array(self._mem[name])
        return self._file(name).read()

    @classmethod
    def open(cls, dataset: str, root: str | Path, settings: Mapping, sources: Sequence[str | Path],
             build: Callable[[], tuple[dict[str, np.ndarray], dict]]) -> AnnotationIndex:
        """The index of ``dataset`` at ``root`` for ``settings`` and the current state of ``sources``,
        built by ``build() -> (arrays, extra meta)`` when there is none yet (see the module docstring)."""
        stamps = source_stamps(sources)
        head = {"dataset": dataset, "root": str(Path(root).resolve()), "settings": dict(settings),
                "builder_version": BUILDER_VERSION}
        prefix = f"{dataset}-{_digest(head)}-"
        name = prefix + _digest(stamps)
        cache = annotation_cache_dir()
        final = cache / name
        meta = _read_meta(final)
        if meta is not None:
            return cls(final, meta)
        arrays, extra = build()
        meta = {**head, **extra, "sources": stamps, "arrays": sorted(arrays)}
        try:
            _write(cache, final, arrays, meta)
        except OSError as e:
            warnings.warn(f"annotation cache {cache} not writable ({e.strerror or e}); the {dataset} index stays "
                          "in memory and is rebuilt by the next process", stacklevel=3)
            return cls(None, meta, {k: np.asarray(v) for k, v in arrays.items()})
        for old in cache.glob(prefix + "*"):  # the same dataset and settings, older sources
            if old != final and old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
        return cls(final, _read_meta(final) or meta)


def _read_meta(folder: Path) -> dict | None:
    p = folder / "meta.json"
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError:
        return None  # a damaged entry is rebuilt


def _write(cache: Path, final: Path, arrays: Mapping[str, np.ndarray], meta: dict) -> None:
    import tempfile

    from trumans_vision.io import atomic_write_text
    from trumans_vision.io.segment_arrays import write_npy

    cache.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".tmp", dir=cache))
    try:
        for k, v in arrays.items():
            write_npy(tmp / f"{k}.npy", np.asarray(v))
        atomic_write_text(tmp / "meta.json", json.dumps(meta, sort_keys=True) + "\n")
        if final.exists() and _read_meta(final) is None:  # a damaged entry: replaced
            shutil.rmtree(final, ignore_errors=True)
        try:
            os.rename(tmp, final)
        except OSError:
            if _read_meta(final) is None:  # not another process's complete build: a real error
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)

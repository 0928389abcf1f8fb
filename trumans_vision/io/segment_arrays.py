"""Per-segment arrays of the rendered dataset, format version 2: one frame's rows read alone.

Format version 1 kept a segment's per-frame arrays in ``.npz`` archives (``contact.npz`` holds
signed distances T x 10475 float16, ~55 MB at T = 2660), so serving one frame read the whole
archive. Version 2 stores each array as an uncompressed C-order ``.npy`` file; a reader parses the
header once and reads one row with a single ``os.pread`` (bytes read = the row's bytes), so the
per-sample cost does not depend on the segment's length::

    <seg>/arrays/meta.json                    {"format_version": 2, "num_frames": T, "num_vertices": V,
                                               "pelvis_rest": [3] m, "gender", "body_model",
                                               "contact_threshold", "contact_clamp", "views": [...],
                                               "K": {view: 3x3}, "image_size": {view: [h, w]}}
    <seg>/arrays/frame_ids.npy                (T,) int64 frame ids (file names of the frame files)
    <seg>/arrays/frames.npy                   (T,) int64 global release frame indexes
    <seg>/arrays/body.npy                     (T, D) float32 world-frame SMPL-X parameters, the blocks (smplx
                                              names) side by side: meta["body_blocks"] = {name: [start, stop]}
    <seg>/arrays/contact.labels.npy           (T, ceil(V / 8)) uint8, labels bit-packed (np.packbits)
    <seg>/arrays/contact.signed.npy           (T, V) float16 signed distances, m, clamped
    <seg>/arrays/cam.<view>.world_to_cam.npy  (T, 4, 4) float64, TRUMANS world -> OpenCV camera
    <seg>/arrays/<row>.npy                    further rows of trumans_vision.rendered_format.ROWS, e.g. the
                                              per-view annotations ann.<view>.keypoints2d (T, 18, 3) ...

With the SMPL fit (``render --smpl-fit`` or ``migrate --smpl-fit``; ``meta["smpl"]`` says what is there)::

    <seg>/arrays/smpl.body.npy                (T, 85) float32 world-frame fitted SMPL parameters, blocks side
                                              by side: meta["smpl"]["body_blocks"] = {name: [start, stop]}
    <seg>/arrays/smpl.pelvis_rest.npy         (T, 3) float64 m, SMPL's rest pelvis for the row's betas
    <seg>/arrays/smpl.fit_mm.npy              (T, 2) float32 mm, fit residual: mean and max vertex distance
                                              to the SMPL-X mesh carried over by the correspondence
    <seg>/arrays/smpl.contact.labels.npy      (T, ceil(6890 / 8)) uint8, SMPL contact labels bit-packed
    <seg>/arrays/smpl.contact.signed.npy      (T, 6890) float16 signed distances of the fitted mesh, m, clamped

``meta.json`` is written last: a segment folder without it is incomplete. Every file goes through
:func:`trumans_vision.io.atomic_write`.

Example::

    write_segment_arrays(seg_dir, frame_ids=fids, frames=frames, body=params, pelvis_rest=j0,
                         cameras={"follow": (K, w2c, (484, 648))}, labels=bits, signed=signed)
    arr = SegmentArrays(seg_dir)
    arr.row("contact.signed", 1234)      # (10475,) float16, reads 20950 bytes
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError, UsageError

from .npy_header import read_npy_header_file

__all__ = ["ARRAYS_VERSION", "NpyRows", "write_npy", "write_segment_arrays", "add_segment_rows", "write_smpl_arrays",
           "SegmentArrays"]

ARRAYS_VERSION = 2


def write_npy(path: str | Path, array: np.ndarray) -> Path:
    """Write ``array`` as an uncompressed C-order ``.npy`` (no pickles), atomically."""
    from .atomic import atomic_write

    a = np.ascontiguousarray(array)
    with atomic_write(path) as tmp, open(tmp, "wb") as f:
        np.lib.format.write_array(f, a, allow_pickle=False)
    return Path(path)


class NpyRows:
    """Row access to one ``.npy`` file: the header is parsed on first use, each read is one ``pread``.

    Holds no open file (safe to pickle to DataLoader workers; no descriptor limits with many files).
    """

    def __init__(self, path: str | Path):
        self.path = str(path)
        self._hdr: tuple[int, tuple, np.dtype] | None = None
        self._row_bytes = 0

    def _header(self) -> tuple[int, tuple, np.dtype]:
        if self._hdr is None:
            if not os.path.isfile(self.path):
                raise FileNotFoundError(f"{self.path}: array file not found")
            h = read_npy_header_file(self.path)
            if h.fortran_order or h.dtype.hasobject:
                raise DataError(f"{self.path}: expected a C-order array without objects")
            self._hdr = (h.data_offset, h.shape, h.dtype)
            self._row_bytes = int(np.prod(h.shape[1:], dtype=np.int64)) * h.dtype.itemsize
        return self._hdr

    @property
    def shape(self) -> tuple:
        return self._header()[1]

    @property
    def dtype(self) -> np.dtype:
        return self._header()[2]

    def __len__(self) -> int:
        return int(self.shape[0])

    def rows(self, start: int, stop: int) -> np.ndarray:
        """Rows ``start:stop`` (a copy), reading only their bytes."""
        off, shape, dtype = self._header()
        n = int(shape[0])
        if not 0 <= start <= stop <= n:
            raise IndexError(f"{self.path}: rows {start}:{stop} out of range for {n} rows")
        row_bytes = self._row_bytes
        want = (stop - start) * row_bytes
        buf = bytearray(want)  # read straight into a writable buffer: the array needs no copy
        fd = os.open(self.path, os.O_RDONLY)
        try:
            got = os.preadv(fd, [buf], off + start * row_bytes) if want else 0
        finally:
            os.close(fd)
        if got != want:
            raise DataError(f"{self.path}: truncated (row {stop - 1} of {n} is past the end of the file)")
        return np.frombuffer(buf, dtype).reshape((stop - start,) + shape[1:])

    def row(self, i: int) -> np.ndarray:
        """Row ``i`` (shape ``shape[1:]``), reading only its bytes."""
        return self.rows(int(i), int(i) + 1)[0]

    def read(self) -> np.ndarray:
        """The whole array."""
        return self.rows(0, len(self))


def write_segment_arrays(seg_dir: str | Path, *, frame_ids: np.ndarray, frames: np.ndarray,
                         body: Mapping[str, np.ndarray], pelvis_rest: np.ndarray,
                         cameras: Mapping[str, tuple], gender: str = "male", body_model: str = "smplx",
                         labels: np.ndarray | None = None, signed: np.ndarray | None = None,
                         num_vertices: int | None = None, threshold: float | None = None,
                         clamp: float | None = None, smpl: Mapping | None = None,
                         rows: Mapping[str, np.ndarray] | None = None, meta_extra: Mapping | None = None) -> Path:
    """Write a segment's per-frame arrays in format version 2 (see the module docstring).

    Args:
        frame_ids, frames: (T,) int64.
        body: block name -> (T, n) world-frame SMPL-X parameters (stored float32).
        pelvis_rest: (3,) m, the body model's rest pelvis (moves bodies into cameras).
        cameras: view -> (K (3, 3), world_to_cam (T, 4, 4), image_size (h, w)).
        labels: (T, ceil(V / 8)) uint8 bit-packed contact labels; signed: (T, V) float16 m.
        smpl: the fitted SMPL rows (see :func:`write_smpl_arrays`), or None.
        rows: further rows, name -> (T, ...) array; each must be a row of
            :data:`trumans_vision.rendered_format.ROWS` (stored in its dtype, its shape checked).
        meta_extra: keys added to ``meta.json`` (e.g. the annotation record).
    Returns the ``arrays`` folder.
    """
    d = Path(seg_dir) / "arrays"
    T = len(frame_ids)
    meta = {"format_version": ARRAYS_VERSION, "num_frames": int(T), "gender": str(gender),
            "body_model": str(body_model), "pelvis_rest": [float(x) for x in np.asarray(pelvis_rest).ravel()],
            "views": list(cameras), "K": {}, "image_size": {}, "body_blocks": {}}
    write_npy(d / "frame_ids.npy", np.asarray(frame_ids, np.int64))
    write_npy(d / "frames.npy", np.asarray(frames, np.int64))
    cols, a = [], 0
    for k in sorted(body):
        b = np.asarray(body[k], np.float32).reshape(T, -1)
        meta["body_blocks"][k] = [a, a + b.shape[1]]
        a += b.shape[1]
        cols.append(b)
    write_npy(d / "body.npy", np.concatenate(cols, axis=1) if cols else np.zeros((T, 0), np.float32))
    for v, (K, w2c, size) in cameras.items():
        w2c = np.asarray(w2c, np.float64)
        if w2c.shape != (T, 4, 4):
            raise UsageError(f"cameras[{v!r}]: expected world_to_cam ({T}, 4, 4), got {w2c.shape}")
        write_npy(d / f"cam.{v}.world_to_cam.npy", w2c)
        meta["K"][v] = np.asarray(K, np.float64).tolist()
        meta["image_size"][v] = [int(x) for x in size]
    if labels is not None:
        write_npy(d / "contact.labels.npy", np.asarray(labels, np.uint8))
        write_npy(d / "contact.signed.npy", np.asarray(signed, np.float16))
        meta.update(num_vertices=int(num_vertices), contact_threshold=float(threshold),
                    contact_clamp=float(clamp))
    if smpl is not None:
        meta["smpl"] = _write_smpl(d, smpl, T)
    _write_rows(d, rows or {}, T, meta.get("num_vertices"))
    meta.update(meta_extra or {})
    _write_meta(d, meta)
    return d


def add_segment_rows(seg_dir: str | Path, rows: Mapping[str, np.ndarray], meta_extra: Mapping) -> Path:
    """Add ``rows`` (checked as in :func:`write_segment_arrays`) to a complete segment's ``arrays``, then
    rewrite its ``meta.json`` with ``meta_extra`` merged in (last: until then the segment reads as before).
    The result equals :func:`write_segment_arrays` called with the same rows and keys."""
    d = Path(seg_dir) / "arrays"
    meta = SegmentArrays(seg_dir).meta
    _write_rows(d, rows, int(meta["num_frames"]), meta.get("num_vertices"))
    _write_meta(d, {**meta, **dict(meta_extra)})
    return d


def _write_meta(d: Path, meta: Mapping) -> None:
    from .atomic import atomic_write_text

    atomic_write_text(d / "meta.json", json.dumps(meta, indent=1, sort_keys=True) + "\n")


def _write_rows(d: Path, rows: Mapping[str, np.ndarray], T: int, num_vertices) -> None:
    from trumans_vision.rendered_format import row_spec

    for name in sorted(rows):
        spec = row_spec(name)
        a = np.asarray(rows[name])
        dims = {"V": num_vertices, "V8": None if num_vertices is None else -(-int(num_vertices) // 8)}
        want = (T,) + tuple(dims.get(x, x) if isinstance(x, str) else x for x in spec.shape)
        ok = a.ndim == len(want) and all(not isinstance(w, int) or w == g for w, g in zip(want, a.shape))
        if not ok:
            raise UsageError(f"rows[{name!r}]: expected shape {want}, got {a.shape}")
        write_npy(d / f"{name}.npy", a.astype(spec.dtype, copy=False))


def _write_smpl(d: Path, smpl: Mapping, T: int) -> dict:
    body = smpl["body"]
    cols, a, blocks = [], 0, {}
    for k in sorted(body):
        b = np.asarray(body[k], np.float32).reshape(T, -1)
        blocks[k] = [a, a + b.shape[1]]
        a += b.shape[1]
        cols.append(b)
    fit = np.asarray(smpl["fit_mm"], np.float32)
    pelvis = np.asarray(smpl["pelvis_rest"], np.float64)
    if fit.shape != (T, 2) or pelvis.shape != (T, 3):
        raise UsageError(f"smpl: expected fit_mm ({T}, 2) and pelvis_rest ({T}, 3), got {fit.shape} and {pelvis.shape}")
    rows = {"smpl.body": np.concatenate(cols, axis=1), "smpl.pelvis_rest": pelvis, "smpl.fit_mm": fit}
    meta = {"body_blocks": blocks, "gender": str(smpl.get("gender", "neutral")), "num_vertices": 6890,
            "correspondence": str(smpl.get("correspondence", "")), "contact": smpl.get("labels") is not None}
    if smpl.get("labels") is not None:
        rows["smpl.contact.labels"] = np.asarray(smpl["labels"], np.uint8)
        rows["smpl.contact.signed"] = np.asarray(smpl["signed"], np.float16)
    _write_rows(d, rows, T, None)  # rows of trumans_vision.rendered_format.ROWS, checked there
    return meta


def write_smpl_arrays(seg_dir: str | Path, smpl: Mapping) -> Path:
    """Add fitted SMPL rows to a segment's complete v2 arrays (``meta.json`` rewritten last, with ``smpl``).

    ``smpl``: ``body`` (block -> (T, n): betas, global_orient, body_pose (69), transl; world frame),
    ``pelvis_rest`` (T, 3) m, ``fit_mm`` (T, 2) mean / max residual mm, ``gender``, ``correspondence`` (where
    the SMPL-X -> SMPL map came from), and optionally ``labels`` (T, ceil(6890 / 8)) uint8 bit-packed with
    ``signed`` (T, 6890) float16 m. Returns the ``arrays`` folder."""
    from .atomic import atomic_write_text

    arrays = SegmentArrays(seg_dir)
    meta = dict(arrays.meta)
    meta["smpl"] = _write_smpl(arrays.dir, smpl, int(meta["num_frames"]))
    atomic_write_text(arrays.dir / "meta.json", json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return arrays.dir


class SegmentArrays:
    """Reader of one segment's v2 arrays: ``meta`` (dict) and ``row(name, t)`` (one row, one pread).

    Opens nothing until asked; holds no open file.
    """

    def __init__(self, seg_dir: str | Path):
        self.dir = Path(seg_dir) / "arrays"
        self._meta: dict | None = None
        self._files: dict[str, NpyRows] = {}

    @property
    def meta(self) -> dict:
        if self._meta is None:
            p = self.dir / "meta.json"
            if not p.is_file():
                raise FileNotFoundError(f"{p}: segment arrays not found (incomplete segment or format version 1)")
            try:
                self._meta = json.loads(p.read_text())
            except json.JSONDecodeError:
                raise DataError(f"{p}: not valid JSON") from None
        return self._meta

    def array(self, name: str) -> NpyRows:
        """The ``.npy`` file ``name`` (e.g. ``"contact.signed"``, ``"body"``, ``"cam.ego.world_to_cam"``)."""
        if name not in self._files:
            self._files[name] = NpyRows(self.dir / f"{name}.npy")
        return self._files[name]

    def row(self, name: str, t: int) -> np.ndarray:
        return self.array(name).row(t)

    def body_row(self, t: int) -> dict[str, np.ndarray]:
        """World-frame SMPL-X parameters of row ``t``: block -> (n,) float32 (one read)."""
        r = self.row("body", t)
        return {k: r[a:b] for k, (a, b) in sorted(self.meta["body_blocks"].items())}

    @property
    def has_smpl(self) -> bool:
        """Whether the segment holds fitted SMPL rows (``smpl.*.npy``)."""
        return "smpl" in self.meta

    def smpl_body_row(self, t: int) -> dict[str, np.ndarray]:
        """World-frame fitted SMPL parameters of row ``t``: block -> (n,) float32 (one read)."""
        if not self.has_smpl:
            raise DataError(f"{self.dir / 'meta.json'}: no fitted SMPL rows (render or migrate with --smpl-fit)")
        r = self.row("smpl.body", t)
        return {k: r[a:b] for k, (a, b) in sorted(self.meta["smpl"]["body_blocks"].items())}

"""Where ``TrumansFrames`` gets its bytes: a compact numpy sample index and three sources of rows.

- :class:`FrameIndex`: the (segment, view, row) of every sample as a few numpy arrays (block starts
  per segment x view and the frame ids, 4 bytes per frame), built from the manifest alone, located
  with one ``searchsorted``. No per-sample Python objects; pickles to workers in microseconds.
- :class:`FileSource`: the rendered folder. Format version 2 reads a sample's rows from per-array
  ``.npy`` files (:mod:`trumans_vision.io.segment_arrays`, one ``pread`` per array); version 1 loads a
  segment's ``.npz`` archives whole into a small per-process cache (reading old datasets stays possible,
  at v1's cost).
- :class:`ShardSource`: WebDataset-convention tar shards written by ``trumans-vision pack``
  (:mod:`trumans_vision.loaders.trumans_shards`): one ``pread`` of ``index.npy`` gives the sample's
  member offsets, one ``pread`` per member reads it.

Every source returns the same :class:`Row` for a sample and the same file bytes, so
``TrumansFrames`` builds identical samples from any of them.
"""

from __future__ import annotations

import io
import json
import os
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError, UsageError
from trumans_vision.rendered_format import (
    EXT,
    FORMAT,
    MEMBER_OF,
    SHARDS_FORMAT,
    SMPLX_BLOCKS,
    frame_file,
    frame_path,
    npz_bytes,
    row_name,
)
from trumans_vision.view_labels import LABEL_FIELDS

__all__ = ["FrameIndex", "Row", "FileSource", "ShardSource", "SMPLX_BLOCKS", "EXT", "MEMBER_OF", "open_source",
           "slim_manifest", "SHARDS_FORMAT", "row_to_npz", "row_from_npz"]

_LRU = 8  # v1: segments whose .npz archives stay loaded per process


class FrameIndex:
    """Samples ordered segment-major, then view, then row; ``locate(i) -> (segment, view, row, frame_id)``.

    Args:
        segments: segment names (sorted by the caller); rows: (S,) frames per segment;
        frame_ids: (sum rows,) frame ids, segment after segment; views: view names served.
    Memory: 8 bytes per (segment, view) block + 4 bytes per frame (frame ids as int32).
    """

    def __init__(self, segments: list[str], rows: np.ndarray, frame_ids: np.ndarray, views: tuple[str, ...]):
        self.segments = list(segments)
        self.views = tuple(views)
        self.rows = np.asarray(rows, np.int64)
        self.frame_ids = np.asarray(frame_ids, np.int32)
        self._seg_pos = {s: i for i, s in enumerate(self.segments)}  # per segment, not per sample
        self.seg_start = np.concatenate([[0], np.cumsum(self.rows)]).astype(np.int64)  # into frame_ids
        block_rows = np.repeat(self.rows, len(self.views))
        self.block_start = np.concatenate([[0], np.cumsum(block_rows)]).astype(np.int64)

    @classmethod
    def from_manifest(cls, man: dict, segments: list[str], views: tuple[str, ...]) -> FrameIndex:
        entries = man.get("segments", {})
        rows = np.array([int(entries[s]["num_frames"]) for s in segments], np.int64)
        fids = [np.asarray(entries[s].get("frame_ids", ()), np.int32) for s in segments]
        for s, f, n in zip(segments, fids, rows):
            if len(f) != n:
                raise DataError(f"manifest segment {s}: {len(f)} frame ids for {n} frames")
        return cls(segments, rows, np.concatenate(fids) if fids else np.zeros(0, np.int32), views)

    def __len__(self) -> int:
        return int(self.block_start[-1])

    def locate(self, i: int) -> tuple[str, str, int, int]:
        b = int(np.searchsorted(self.block_start, i, side="right")) - 1
        s, v = divmod(b, len(self.views))
        t = int(i - self.block_start[b])
        return self.segments[s], self.views[v], t, int(self.frame_ids[self.seg_start[s] + t])

    def find(self, segment: str, view: str, frame_id: int) -> int:
        """Sample index of ``frame_id`` of ``segment`` in ``view`` (UsageError when absent)."""
        s = self._seg_pos[segment]
        hit = np.flatnonzero(self.frame_ids[self.seg_start[s]:self.seg_start[s + 1]] == int(frame_id))
        if not len(hit):
            raise UsageError(f"segment {segment}: no frame {frame_id}")
        return self.position(segment, view, int(hit[0]))

    def position(self, segment: str, view: str, row: int) -> int:
        """Inverse of :meth:`locate` (UsageError when absent)."""
        s, v = self._seg_pos[segment], self.views.index(view)
        return int(self.block_start[s * len(self.views) + v] + row)


@dataclass
class Row:
    """The per-frame arrays of one sample, as stored (world-frame body, uncut contact rows).

    K (3, 3) float32; world_to_cam (4, 4) float32; body: block -> (n,) float32 world frame;
    pelvis_rest (3,) float64 m; labels (ceil(V/8),) uint8 bit-packed or None; signed (V,) float16 m
    or None; instances: id (str) -> {"name", "class"}; ann: the view's annotation rows
    (:data:`trumans_vision.view_labels.LABEL_FIELDS` -> arrays; None for a render made before them). With
    the SMPL fit (read when asked, else None): smpl_body: block -> (n,) float32 world frame;
    smpl_pelvis_rest (3,) float64 m; smpl_fit_mm (2,) float32 (mean, max residual mm); smpl_labels (862,)
    uint8 bit-packed; smpl_signed (6890,) float16 m or None.
    """

    K: np.ndarray
    world_to_cam: np.ndarray
    body: dict
    pelvis_rest: np.ndarray
    gender: str
    num_vertices: int
    labels: np.ndarray | None
    signed: np.ndarray | None
    instances: dict
    ann: dict | None = None
    smpl_body: dict | None = None
    smpl_pelvis_rest: np.ndarray | None = None
    smpl_fit_mm: np.ndarray | None = None
    smpl_labels: np.ndarray | None = None
    smpl_signed: np.ndarray | None = None


def row_to_npz(row: Row) -> bytes:
    """A row as the ``.npz`` member of a tar shard (:func:`trumans_vision.rendered_format.npz_bytes`:
    uncompressed, no pickles, deterministic bytes); the annotation rows as ``ann.<field>``."""
    arrays = {"K": row.K, "world_to_cam": row.world_to_cam, "pelvis_rest": row.pelvis_rest,
              "num_vertices": np.int64(row.num_vertices), "gender": np.array(row.gender)}
    arrays.update({f"body.{k}": v for k, v in row.body.items()})
    if row.labels is not None:
        arrays["contact.labels"], arrays["contact.signed"] = row.labels, row.signed
    if row.ann is not None:
        arrays.update({f"ann.{k}": v for k, v in row.ann.items()})
    if row.smpl_body is not None:  # the SMPL fit, when the rendered folder has it
        arrays.update({f"smpl.body.{k}": v for k, v in row.smpl_body.items()})
        arrays["smpl.pelvis_rest"], arrays["smpl.fit_mm"] = row.smpl_pelvis_rest, row.smpl_fit_mm
        if row.smpl_labels is not None:
            arrays["smpl.contact.labels"], arrays["smpl.contact.signed"] = row.smpl_labels, row.smpl_signed
    return npz_bytes(arrays)


def row_from_npz(data: bytes, instances: dict, name: str) -> Row:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
    except Exception as e:  # noqa: BLE001 (zip / npy errors of a damaged member)
        raise DataError(f"{name}: not a readable .npz member ({e})") from None
    body = {k[5:]: a[k] for k in sorted(a) if k.startswith("body.")}
    ann = {f: a[f"ann.{f}"] for f in LABEL_FIELDS} if f"ann.{LABEL_FIELDS[0]}" in a else None
    smpl = {k[10:]: a[k] for k in sorted(a) if k.startswith("smpl.body.")} or None
    return Row(a["K"], a["world_to_cam"], body, a["pelvis_rest"], str(a["gender"]), int(a["num_vertices"]),
               a.get("contact.labels"), a.get("contact.signed"), instances, ann, smpl, a.get("smpl.pelvis_rest"),
               a.get("smpl.fit_mm"), a.get("smpl.contact.labels"), a.get("smpl.contact.signed"))


class FileSource:
    """Rows and frame files of a rendered folder (format version 1 or 2); caches are per process."""

    def __init__(self, root: Path, manifest: dict):
        self.root = Path(root)
        self._root_str = str(self.root)
        self.version = int(manifest.get("format_version", 1))
        self.has_contact = bool(manifest.get("contact"))
        self._cache: dict = {}

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_cache"] = {}
        return d

    def path(self, seg: str, view: str, modality: str, frame_id: int) -> str:
        return frame_path(self._root_str, seg, view, modality, frame_id)

    def read(self, seg: str, view: str, t: int, frame_id: int, modality: str) -> str:
        """What the decoders take for a frame file: here its path."""
        return self.path(seg, view, modality, frame_id)

    def instances(self, seg: str, view: str) -> dict:
        key = ("instances", seg, view)
        if key not in self._cache:
            p = self.root / seg / view / "instances.json"
            if not p.is_file():
                raise FileNotFoundError(f"{p}: instance table not found")
            self._cache[key] = json.loads(p.read_text())
        return self._cache[key]

    def _lru(self, key, load, size: int = _LRU, name: str = "lru"):
        lru = self._cache.setdefault(name, OrderedDict())
        if key in lru:
            lru.move_to_end(key)
            return lru[key]
        lru[key] = load()
        while len(lru) > size:
            lru.popitem(last=False)
        return lru[key]

    def row(self, seg: str, view: str, t: int, *, signed: bool = False, smpl: bool = False) -> Row:
        """Row ``t`` of ``seg`` seen from ``view``; ``signed`` also reads the signed distances, ``smpl`` the
        fitted SMPL rows (when the segment has them; format version 2)."""
        if self.version >= 2:
            return self._row_v2(seg, view, t, signed, smpl)
        return self._row_v1(seg, view, t, signed)

    def _row_v2(self, seg: str, view: str, t: int, signed: bool, smpl: bool = False) -> Row:
        from trumans_vision.io.segment_arrays import SegmentArrays

        a = self._lru(seg, lambda: SegmentArrays(self.root / seg), size=4096, name="arrays")  # headers only
        m = a.meta
        labels = sd = None
        if self.has_contact:
            labels = a.row("contact.labels", t)
            sd = a.row("contact.signed", t) if signed else None
        ann = None
        if "annotations" in m:
            ann = {f: a.row(row_name(f"ann.{{view}}.{f}", view), t) for f in LABEL_FIELDS}
        row = Row(np.asarray(m["K"][view], np.float32), a.row(f"cam.{view}.world_to_cam", t).astype(np.float32),
                  a.body_row(t), np.asarray(m["pelvis_rest"], np.float64), m.get("gender", "male"),
                  int(m.get("num_vertices", 0)), labels, sd, self.instances(seg, view), ann)
        if smpl and a.has_smpl:
            row.smpl_body = a.smpl_body_row(t)
            row.smpl_pelvis_rest = a.row("smpl.pelvis_rest", t)
            row.smpl_fit_mm = a.row("smpl.fit_mm", t)
            if m["smpl"].get("contact"):
                row.smpl_labels = a.row("smpl.contact.labels", t)
                row.smpl_signed = a.row("smpl.contact.signed", t) if signed else None
        return row

    def _row_v1(self, seg: str, view: str, t: int, signed: bool) -> Row:
        from trumans_vision.io import safe_load_npz

        def npz(name):
            return self._lru((seg, name), lambda: safe_load_npz(self.root / seg / f"{name}.npz"))

        cam = self._lru((seg, view), lambda: safe_load_npz(self.root / seg / view / "cameras.npz"), size=64 * _LRU,
                        name="cameras")
        b = npz("body")
        labels = sd = None
        nv = 0
        if self.has_contact:
            c = npz("contact")
            labels, nv = np.asarray(c["labels"][t], np.uint8), int(c["num_vertices"])
            sd = np.asarray(c["signed"][t]) if signed else None
        body = {k: np.asarray(b[k][t], np.float32) for k in SMPLX_BLOCKS if k in b}
        return Row(np.asarray(cam["K"], np.float32), np.asarray(cam["world_to_cam"][t], np.float32), body,
                   np.asarray(b["pelvis_rest"], np.float64), str(b.get("gender", np.array("male"))), nv,
                   labels, sd, self.instances(seg, view))


class ShardSource:
    """Rows and frame bytes from tar shards (``shards.json``, ``index.npy``, ``shard-*.tar``)."""

    def __init__(self, root: Path, info: dict):
        from trumans_vision.io.segment_arrays import NpyRows

        self.root = Path(root)
        self.members = list(info["members"])  # e.g. ["jpg", "depth.exr", "seg.png", "json", "npz"]
        self.shards = [s["name"] for s in info["shards"]]
        self.full = FrameIndex.from_manifest(info["manifest"], sorted(info["manifest"]["segments"]),
                                             tuple(info["views"]))
        info = dict(info, manifest=slim_manifest(info["manifest"]))
        self.info = info
        self._index = NpyRows(self.root / "index.npy")
        for s in info["shards"]:  # a truncated or missing shard is reported before any sample is read
            p = self.root / s["name"]
            if not p.is_file():
                raise FileNotFoundError(f"{p}: shard not found")
            size = p.stat().st_size
            if size < int(s["size"]):
                raise DataError(f"{p}: truncated shard ({size} bytes, the index expects {s['size']})")
        self._cache: dict = {}

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_cache"] = {}
        return d

    def _members(self, seg: str, view: str, t: int) -> dict:
        key = ("members", seg, view, t)
        hit = self._cache.get("last")
        if hit is not None and hit[0] == key:
            return hit[1]
        i = self.full.position(seg, view, t)
        r = self._index.row(i)
        shard = self.root / self.shards[int(r[0])]
        spans = [(m, int(r[1 + 2 * j]), int(r[2 + 2 * j])) for j, m in enumerate(self.members)
                 if int(r[2 + 2 * j]) >= 0]
        lo, hi = min(o for _, o, _ in spans), max(o + n for _, o, n in spans)
        fd = os.open(shard, os.O_RDONLY)
        try:
            data = os.pread(fd, hi - lo, lo)  # a sample's members are contiguous: one read
        finally:
            os.close(fd)
        if len(data) != hi - lo:
            raise DataError(f"{shard}: truncated shard (sample {i} is past the end of the file)")
        out = {m: data[o - lo:o - lo + n] for m, o, n in spans}
        out["_name"] = f"{shard}:{i}"
        self._cache["last"] = (key, out)
        return out

    def read(self, seg: str, view: str, t: int, frame_id: int, modality: str) -> tuple[str, bytes]:
        """What the decoders take for a frame file: (name, bytes)."""
        mem = self._members(seg, view, t)
        ext = MEMBER_OF[modality]
        if ext not in mem:
            raise DataError(f"{mem['_name']}: no {ext} member (modality {modality} not packed)")
        src = self.info.get("source")  # the rendered folder it was packed from (packs since issue 20)
        frame = str(frame_file(src or "", seg, view, modality, frame_id))
        return f"{mem['_name']}.{ext} (packed from {frame})", mem[ext]

    def instances(self, seg: str, view: str) -> dict:
        return self.info["instances"][seg][view]

    def row(self, seg: str, view: str, t: int, *, signed: bool = False, smpl: bool = False) -> Row:
        mem = self._members(seg, view, t)
        return row_from_npz(mem["npz"], self.instances(seg, view),
                            f"{mem['_name']}.npz (segment {seg}, view {view}, row {t})")


def slim_manifest(man: dict) -> dict:
    """The manifest without the per-frame lists of its segment entries (they live in a FrameIndex), so
    what is kept and pickled to workers holds no per-sample Python objects."""
    out = dict(man)
    out["segments"] = {k: {kk: vv for kk, vv in e.items() if kk != "frame_ids"}
                       for k, e in man.get("segments", {}).items()}
    return out


def open_source(root: Path):
    """(manifest, source) of a rendered folder or a shard folder (told apart by ``shards.json``)."""
    root = Path(root)
    sj = root / "shards.json"
    if sj.is_file():
        try:
            info = json.loads(sj.read_text())
        except json.JSONDecodeError:
            raise DataError(f"{sj}: not valid JSON") from None
        if info.get("format") != SHARDS_FORMAT:
            raise DataError(f"{sj}: not a trumans-vision shard index (format {info.get('format')!r})")
        return info["manifest"], ShardSource(root, info)
    man_path = root / "manifest.json"
    if not man_path.is_file():
        raise FileNotFoundError(f"{man_path}: rendered dataset manifest not found (run trumans-vision render)")
    try:
        man = json.loads(man_path.read_text())
    except json.JSONDecodeError:
        raise DataError(f"{man_path}: not a valid manifest (JSON)") from None
    if man.get("format") != FORMAT:
        raise DataError(f"{man_path}: not a trumans-vision rendered dataset (format {man.get('format')!r})")
    if int(man.get("format_version", 0)) not in (1, 2):
        raise DataError(f"{man_path}: format version {man.get('format_version')} not supported (expected 1 or 2)")
    return man, FileSource(root, man)

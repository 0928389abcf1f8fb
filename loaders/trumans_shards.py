"""Pack a rendered dataset into WebDataset-convention tar shards (``trumans-vision pack``).

One tar member group per sample, keyed ``<segment>/<view>/<frame_id:06d>`` (dots in names become
``_``, since WebDataset splits the extension at the first dot)::

    <key>.jpg          the rgb file, byte for byte (a render without rgb: the follow view's video frame,
                       JPEG-encoded at the job's quality)
    <key>.depth.exr    the depth EXR, byte for byte           (when rendered)
    <key>.seg.png      the 16-bit instance PNG, byte for byte  (when rendered)
    <key>.normal.exr   the normal EXR, byte for byte           (when rendered)
    <key>.json         {"segment", "view", "row", "frame", "instances"}
    <key>.npz          K (3, 3) float32, world_to_cam (4, 4) float32, world-frame ``body.<block>`` rows,
                       pelvis_rest (3,), gender, num_vertices, ``contact.labels`` bits + ``contact.signed``,
                       the view's annotation rows ``ann.<field>`` (when the render has them)

    <out>/shard-000000.tar ...      shards of at most ``shard_size`` bytes plus the tar record padding
                                    (< 10 KiB); a sample never straddles two, a bigger one gets its own
    <out>/index.npy                 (N, 1 + 2 M) int64: shard number, then (offset, size) per member
    <out>/shards.json               format, source folder, the rendered manifest, views, members, instance
                                    tables, shards (name, size, first sample, count); written last = the pack
                                    is complete

Every frame file is verified before it is packed (:func:`trumans_vision.io.integrity.image_problem`:
JPEG end marker, PNG ``IEND``, EXR chunk table; no decode): a damaged one stops the pack with a
DataError naming it. ``shards.json`` records the rendered folder (``source``), so a decode error read
back from a shard names the member and the frame file it was packed from.

Samples are in ``TrumansFrames(root, views=<all>)`` order, so ``TrumansFrames(out, ...)`` serves the
same samples from the shards (:class:`~trumans_vision.loaders.trumans_store.ShardSource`). Every file is
written to a temporary name and renamed; each finished shard leaves ``shard-K.done.json`` +
``shard-K.idx.npy``, and a re-run continues after the last finished shard (the output is
deterministic: fixed tar mtime/owner, so an interrupted and resumed pack equals an uninterrupted one).
"""

from __future__ import annotations

import json
import tarfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError, UsageError
from trumans_vision.io.integrity import image_problem

from .trumans_store import MEMBER_OF, SHARDS_FORMAT, FileSource, row_to_npz

__all__ = ["pack_rendered", "PackSummary", "parse_size", "MEMBER_OF"]

_OWNER = "trumans"


@dataclass
class PackSummary:
    """What a pack run did: output folder, samples, shards written now / found finished, total bytes."""

    out: Path
    samples: int
    written: int
    resumed: int
    bytes: int


def parse_size(text: str | int) -> int:
    """``"1GB"``, ``"500MB"``, ``"64KB"``, ``"1000"`` -> bytes (decimal units)."""
    if isinstance(text, int):
        return text
    s = str(text).strip().upper().replace(" ", "")
    units = {"KB": 10**3, "MB": 10**6, "GB": 10**9, "TB": 10**12, "K": 10**3, "M": 10**6, "G": 10**9, "B": 1}
    for u in sorted(units, key=len, reverse=True):
        if s.endswith(u):
            num, mult = s[: -len(u)], units[u]
            break
    else:
        num, mult = s, 1
    try:
        n = int(float(num) * mult)
    except ValueError:
        raise UsageError(f"shard_size: expected a size such as 1GB or 500MB, got {text!r}") from None
    if n < 1:
        raise UsageError(f"shard_size: expected a positive size, got {text!r}")
    return n


def _key(seg: str, view: str, fid: int) -> str:
    return f"{seg.replace('.', '_')}/{view.replace('.', '_')}/{int(fid):06d}"


def _jpeg_bytes(image) -> bytes:
    """(3, H, W) uint8 RGB -> JPEG bytes at the format's quality (what the job writes for rgb)."""
    import cv2

    from trumans_vision.rendered_format import JPEG_QUALITY

    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(np.ascontiguousarray(image.permute(1, 2, 0).numpy()),
                                                cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise DataError("cannot encode a JPEG member")
    return buf.tobytes()


def _sample_members(ds, src: FileSource, i: int, members: list[str]) -> tuple[str, dict]:
    seg, view, t, fid = ds._index.locate(i)
    row = src.row(seg, view, t, signed=True, smpl=True)
    out = {}
    for m, ext in MEMBER_OF.items():
        if ext in members:
            if m == "rgb" and ds._video_root is not None:  # a render without rgb: the video's frame
                out[ext] = _jpeg_bytes(ds.image(seg, view, t, fid))
                continue
            path = src.path(seg, view, m, fid)
            with open(path, "rb") as f:
                out[ext] = f.read()
            reason = image_problem(out[ext])  # structure only: microseconds, no decode
            if reason:
                raise DataError(f"{path}: {reason}; nothing of it was packed (render the segment again)")
    out["json"] = json.dumps({"segment": seg, "view": view, "row": t, "frame": fid,
                              "instances": row.instances}, sort_keys=True).encode()
    out["npz"] = row_to_npz(row)
    return _key(seg, view, fid), out


def _write_shard(path: Path, samples: list[tuple[str, dict]], members: list[str], k: int) -> np.ndarray:
    """Write one tar atomically; return its index rows (n, 1 + 2 M) int64 read back from the tar."""
    import webdataset as wds

    from trumans_vision.io import atomic_write

    with atomic_write(path) as tmp:
        with open(tmp, "wb") as fh, wds.TarWriter(fh, user=_OWNER, group=_OWNER, mode=0o444, encoder=False,
                                                  mtime=0) as tw:  # int: no PAX mtime header
            for key, mem in samples:
                tw.write({"__key__": key, **mem})
        pos = {}
        with tarfile.open(tmp, "r:") as tf:
            for ti in tf:
                key, ext = ti.name.split(".", 1)
                pos[(key, ext)] = (ti.offset_data, ti.size)
    rows = np.full((len(samples), 1 + 2 * len(members)), -1, np.int64)
    rows[:, 0] = k
    for n, (key, mem) in enumerate(samples):
        for j, ext in enumerate(members):
            if ext in mem:
                rows[n, 1 + 2 * j: 3 + 2 * j] = pos[(key, ext)]
    return rows


def pack_rendered(root: str | Path, out: str | Path, *, shard_size: int | str = "1GB",
                  progress: bool = True) -> PackSummary:
    """Pack every view and rendered modality of the rendered dataset ``root`` into tar shards in ``out``.

    Resumable: finished shards are kept and the run continues after them; a finished pack is left as is.
    Settings (source manifest, shard size) differ from a partial pack in ``out``: UsageError (one line).
    """
    from tqdm import tqdm

    from trumans_vision.io import atomic_write_text
    from trumans_vision.io.segment_arrays import write_npy

    from .trumans_frames import TrumansFrames

    root, out = Path(root), Path(out)
    size_limit = parse_size(shard_size)
    if (root / "shards.json").is_file():
        raise UsageError(f"{root}: already a shard folder (pack reads a rendered dataset)")
    TrumansFrames(root, views=(), modalities=())  # validates the folder (one-line errors)
    man = json.loads((root / "manifest.json").read_text())  # with the frame ids, for the shard index
    mods = [m for m in man["modalities"] if m in MEMBER_OF]
    # without rgb the image comes from the source release's video (or a one-line error on how to get it)
    ds = TrumansFrames(root, views=tuple(man["views"]), modalities=tuple(mods))
    mods = ["rgb"] + [m for m in mods if m != "rgb"]
    src = ds._source
    members = [MEMBER_OF[m] for m in mods] + ["json", "npz"]
    out.mkdir(parents=True, exist_ok=True)
    if (out / "shards.json").is_file():
        info = json.loads((out / "shards.json").read_text())
        return PackSummary(out, int(info["num_samples"]), 0, len(info["shards"]),
                           sum(int(s["size"]) for s in info["shards"]))
    settings = {"source": str(root.resolve()), "segments": sorted(man["segments"]), "views": man["views"],
                "members": members, "shard_size": size_limit, "samples": len(ds)}
    sp = out / ".pack.json"
    if sp.is_file() and json.loads(sp.read_text()) != settings:
        raise UsageError(f"{sp}: a partial pack with other settings is in {out}; choose another OUT")
    atomic_write_text(sp, json.dumps(settings, sort_keys=True))
    for p in out.glob(".shard-*.tmp*"):  # temporaries of a killed run
        p.unlink()
    shards, first, k = [], 0, 0
    while (out / f"shard-{k:06d}.done.json").is_file():  # finished shards of an earlier run
        d = json.loads((out / f"shard-{k:06d}.done.json").read_text())
        if not (out / d["name"]).is_file() or (out / d["name"]).stat().st_size != d["size"]:
            break
        shards.append(d)
        first = d["first"] + d["count"]
        k += 1
    resumed = k
    bar = tqdm(total=len(ds), initial=first, desc="pack", unit="sample", disable=not progress)
    i, pending = first, None
    try:
        while i < len(ds):
            batch, nbytes = [], 1024  # the end-of-archive blocks
            while i < len(ds):
                if pending is None:
                    key, mem = _sample_members(ds, src, i, members)
                    pending = (key, mem, sum(512 + -(-len(v) // 512) * 512 for v in mem.values()))
                if batch and nbytes + pending[2] > size_limit:
                    break  # the next sample goes to the next shard (a single big sample gets its own)
                batch.append(pending[:2])
                nbytes += pending[2]
                pending = None
                i += 1
                bar.update(1)
            name = f"shard-{k:06d}.tar"
            rows = _write_shard(out / name, batch, members, k)
            write_npy(out / f"shard-{k:06d}.idx.npy", rows)
            d = {"name": name, "size": (out / name).stat().st_size, "first": i - len(batch), "count": len(batch)}
            atomic_write_text(out / f"shard-{k:06d}.done.json", json.dumps(d, sort_keys=True))
            shards.append(d)
            k += 1
    finally:
        bar.close()
    from trumans_vision.io.segment_arrays import NpyRows

    index = np.concatenate([NpyRows(out / f"shard-{j:06d}.idx.npy").read() for j in range(k)]) if k else \
        np.zeros((0, 1 + 2 * len(members)), np.int64)
    write_npy(out / "index.npy", index)
    pman = dict(man)
    pman["modalities"] = mods
    instances = {s: {v: src.instances(s, v) for v in man["views"]} for s in sorted(man["segments"])}
    info = {"format": SHARDS_FORMAT, "version": 1, "source": str(root.resolve()), "manifest": pman,
            "views": list(man["views"]),
            "members": members, "num_samples": len(ds), "instances": instances, "shards": shards,
            "key": "<segment>/<view>/<frame_id:06d>"}
    atomic_write_text(out / "shards.json", json.dumps(info, indent=1, sort_keys=True) + "\n")
    return PackSummary(out, len(ds), k - resumed, resumed, sum(int(s["size"]) for s in shards))

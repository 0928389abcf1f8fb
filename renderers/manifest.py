"""The rendered dataset's manifest: ``<out>/manifest.d/<seg>.json`` per complete segment and their merge
``<out>/manifest.json`` (rebuilt under an exclusive lock on ``<out>/.manifest.lock``, so concurrent shards never
lose each other's entries); the job header and the check that a resumed run uses the same settings."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

from trumans_vision._checks import DataError, UsageError
from trumans_vision.rendered_format import ANNOTATIONS_VERSION, FORMAT, FORMAT_VERSION

__all__ = ["FORMAT", "FORMAT_VERSION", "HEADER_KEYS", "job_header", "read_manifest", "merge_manifest",
           "check_header", "merge_header_views", "write_json", "write_segment_entry"]

HEADER_KEYS = ("format", "format_version", "source_release", "rotation", "views", "view_spec", "modalities",
               "contact", "contact_threshold", "contact_clamp", "every", "scale",
               "appearance", "smpl_fit", "follow_intrinsics")
"""Keys that must match between a resumed run and the manifest already in ``out`` (and the body-model
record's keys, :data:`trumans_vision.body.provenance.MODEL_KEYS`, compared apart for a clearer message;
``follow_intrinsics`` by its K, wherever the file lies)."""


def job_header(release_root, settings, *, body_model, smpl_fit: dict | None = None) -> dict:
    """The manifest header of one job (everything but the per-view intrinsics and image sizes), written from
    its :class:`~trumans_vision.renderers.settings.RenderSettings`: the settings that change the outputs
    (``rotation``, ``views`` names and ``view_spec``, ``modalities``, ``contact``, ``contact_threshold``,
    ``contact_clamp``, ``every``, ``scale``; ``appearance`` only when it is not the default look;
    ``follow_intrinsics`` = ``{"K", "source"}`` only when the follow view's intrinsics were given, e.g. by
    ``trumans-vision calibrate``: without it the follow K is the 76-degree guess).

    The body model is recorded by :func:`trumans_vision.body.provenance.model_record`: ``body_model``
    (type), ``gender``, ``num_vertices``, ``mannequin``, ``body_model_file`` (name),
    ``body_model_sha256`` and ``flat_hand_mean`` (how the hand poses were read). ``smpl_fit``: the SMPL fit's
    record (:func:`~trumans_vision.renderers.smpl_fit.smpl_record`), stored only when the fit is on.
    ``annotations``: the version of the per-view annotation rows every segment holds
    (:data:`~trumans_vision.rendered_format.ANNOTATIONS_VERSION`).
    """
    from trumans_vision.body.provenance import model_record

    s = settings
    header = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "source_release": str(Path(release_root).resolve()),
        "rotation": s.rotation, "views": s.view_names, "view_spec": s.views,
        "modalities": list(s.modalities), "contact": s.contact, "contact_threshold": s.threshold,
        "contact_clamp": s.clamp, "every": s.every, "scale": s.scale, "annotations": ANNOTATIONS_VERSION,
        **model_record(body_model),
    }
    if s.active_appearance is not None:
        header["appearance"] = s.active_appearance.header()
    if s.follow_intrinsics is not None:
        K, source = s.follow_intrinsics
        header["follow_intrinsics"] = {"K": K.tolist(), "source": source}
    if smpl_fit is not None:
        header["smpl_fit"] = smpl_fit
    return header


def write_json(path: Path, obj) -> None:
    from trumans_vision.io import atomic_write_text

    atomic_write_text(path, json.dumps(obj, indent=1, sort_keys=True) + "\n")


def read_manifest(out: str | Path) -> dict | None:
    """The merged manifest of ``out`` (None when there is none)."""
    p = Path(out) / "manifest.json"
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError:
        raise DataError(f"{p}: not a valid manifest (JSON)") from None


@contextlib.contextmanager
def _locked(out: Path):
    import fcntl

    out.mkdir(parents=True, exist_ok=True)
    with open(out / ".manifest.lock", "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def merge_manifest(out: str | Path, header: dict) -> dict:
    """Re-merge ``manifest.json`` from ``header`` and every ``manifest.d/<seg>.json`` (under a lock)."""
    out = Path(out)
    with _locked(out):
        parts = {}
        d = out / "manifest.d"
        if d.is_dir():
            for p in sorted(d.glob("*.json")):
                e = json.loads(p.read_text())
                parts[e["name"]] = e
        man = dict(header)
        man["segments"] = {k: parts[k] for k in sorted(parts)}
        write_json(out / "manifest.json", man)
    return man


def check_header(out: Path, header: dict) -> None:
    """Stop (UsageError, one line) when ``out`` holds a rendered dataset with other settings or made with
    another body model (a licensed model resumed onto mannequin frames would mix the two)."""
    from trumans_vision.body.provenance import describe_model, model_mismatch

    old = read_manifest(out)
    if old is None:
        return
    if old.get("annotations") != header.get("annotations"):
        raise UsageError(f"{out / 'manifest.json'}: output was rendered before the per-view annotation rows "
                         f"(version {old.get('annotations')}, this run writes {header.get('annotations')}); run "
                         f"trumans-vision migrate {out} first, then resume")
    why = model_mismatch(old, header)
    if why is not None:
        raise UsageError(f"{out / 'manifest.json'}: output was rendered with the {describe_model(old)} body "
                         f"model, this run uses the {describe_model(header)} ({why}); choose another OUT "
                         "or the same --model-path / --flat-hand-mean")
    def value(d, k):
        v = d.get(k)
        return v.get("K") if k == "follow_intrinsics" and isinstance(v, dict) else v

    diff = [k for k in HEADER_KEYS if value(old, k) != value(header, k)]
    if diff:
        k = diff[0]
        raise UsageError(f"{out / 'manifest.json'}: output holds a rendered dataset with other settings "
                         f"({k}: {value(old, k)!r} there, {value(header, k)!r} asked); choose another OUT")


def merge_header_views(out: Path, header: dict) -> None:
    """Final merge; keeps intrinsics written by other shards (same settings, so the same values)."""
    old = read_manifest(out) or {}
    for key in ("intrinsics", "image_size"):
        merged = dict(old.get(key, {}))
        merged.update(header.get(key, {}))
        header[key] = merged
    merge_manifest(out, header)


def write_segment_entry(out: Path, seg, frame_ids, view_names: list[str], *, appearance: dict | None = None) -> None:
    """``manifest.d/<seg>.json``: written last, it marks the segment complete. ``appearance``: the segment's
    appearance record (palette, lighting, textured meshes), stored only when given."""
    entry = {"name": seg.name, "scene": seg.scene, "num_frames": int(len(frame_ids)),
             "frame_ids": [int(x) for x in frame_ids], "views": view_names, "complete": True}
    if appearance is not None:
        entry["appearance"] = appearance
    write_json(Path(out) / "manifest.d" / f"{seg.name}.json", entry)

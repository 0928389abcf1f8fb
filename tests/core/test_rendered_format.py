"""The rendered format is defined once (trumans_vision/rendered_format.py): its literals appear nowhere
else in the package, its encoders and decoders round-trip, its row table is enforced by the writer."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from trumans_vision._checks import UsageError

PACKAGE = Path(__file__).resolve().parents[2]
SOURCES = [p for d in ("trumans_vision", "loaders", "renderers", "train") for p in (PACKAGE / d).rglob("*.py")]


ONE = ["trumans_vision/rendered_format.py"]


@pytest.mark.parametrize("pattern,where", [
    (r'"trumans-vision-rendered"', ONE), (r'"trumans-vision-shards"', ONE), (r'06d\}\.\{', ONE),
    (r'JPEG_QUALITY = \d', ONE),
    # trumans_vision/intrinsics.py versions its own file (the calibration JSON of issue 18), not the render
    (r'\bFORMAT_VERSION = \d', ONE + ["trumans_vision/intrinsics.py"]),
    # the extension / member tables the job and the loaders each kept before: none is left
    (r'"depth": "depth\.exr"', []), (r'"normal": "exr"', [])])
def test_the_format_literals_live_in_one_module(pattern, where):
    """Names, versions, extensions, the frame template and the JPEG quality are written once (code lines;
    comments do not count)."""
    hits = [str(p.relative_to(PACKAGE)) for p in SOURCES
            if any(re.search(pattern, ln) and not ln.lstrip().startswith("#") for ln in p.read_text().splitlines())]
    assert sorted(hits) == sorted(where), hits


def test_modalities_round_trip_and_the_path_template(tmp_path):
    from trumans_vision.rendered_format import MODALITIES, frame_file, frame_path

    g = np.random.default_rng(0)
    depth = (g.random((6, 5)) * 3).astype(np.float32)
    seg = g.integers(0, 3000, (6, 5)).astype(np.uint16)
    normal = g.normal(size=(6, 5, 3)).astype(np.float16).astype(np.float32)
    for name, a in (("depth", depth), ("seg", seg), ("normal", normal)):
        p = frame_file(tmp_path, "seg_a", "follow", name, 7)
        assert str(p) == frame_path(str(tmp_path), "seg_a", "follow", name, 7)
        assert p == tmp_path / "seg_a" / "follow" / name / f"000007.{MODALITIES[name].ext}"
        p.parent.mkdir(parents=True, exist_ok=True)
        MODALITIES[name].write(p, a)
        back = MODALITIES[name].read(p)
        back = back[:, :, 0] if name == "depth" else back
        np.testing.assert_array_equal(back, a)
        np.testing.assert_array_equal(MODALITIES[name].decode(p.read_bytes(), str(p)).reshape(back.shape), back)
    rgb = g.integers(0, 256, (6, 5, 3)).astype(np.uint8)
    p = frame_file(tmp_path, "seg_a", "ego", "rgb", 7)
    p.parent.mkdir(parents=True, exist_ok=True)
    MODALITIES["rgb"].write(p, rgb)
    assert p.suffix == ".jpg" and MODALITIES["rgb"].read(p).shape == (3, 6, 5)


def test_the_writer_enforces_the_row_table_and_npz_is_deterministic(tmp_path):
    from trumans_vision.rendered_format import ROWS, npz_bytes, row_spec, write_segment_arrays

    T = 3
    kw = dict(frame_ids=np.arange(T), frames=np.arange(T), body={"transl": np.zeros((T, 3))},
              pelvis_rest=np.zeros(3), cameras={"follow": (np.eye(3), np.tile(np.eye(4), (T, 1, 1)), (4, 5))})
    with pytest.raises(UsageError, match=r"segment array 'fit\.smpl': not a row of the rendered format"):
        write_segment_arrays(tmp_path / "a", rows={"fit.smpl": np.zeros((T, 3))}, **kw)
    with pytest.raises(UsageError, match=r"rows\['ann\.follow\.keypoints2d'\]: expected shape \(3, 18, 3\)"):
        write_segment_arrays(tmp_path / "b", rows={"ann.follow.keypoints2d": np.zeros((T, 17, 3))}, **kw)
    write_segment_arrays(tmp_path / "c", rows={"ann.follow.visible_fraction": np.ones(T)}, **kw)
    a = np.load(tmp_path / "c" / "arrays" / "ann.follow.visible_fraction.npy")
    assert a.dtype == np.float32 and row_spec("ann.ego.box_seg") is ROWS["ann.{view}.box_seg"]
    x = {"b": np.arange(4), "a": np.eye(2)}
    assert npz_bytes(x) == npz_bytes(dict(reversed(list(x.items()))))
    import io

    with np.load(io.BytesIO(npz_bytes(x))) as z:
        np.testing.assert_array_equal(z["a"], np.eye(2))

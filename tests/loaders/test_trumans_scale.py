"""Format version 2 and the compact index: same samples as v1, a sample reads only its own rows."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from tests.fixtures.rendered import assert_same, copy_as, link_frame, read_segment, render_quarter

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def rendered(trumans_synth, tmp_path_factory):
    return render_quarter(trumans_synth, tmp_path_factory.mktemp("scale") / "rendered", ("rgb", "depth", "seg"), 20)


@pytest.fixture(scope="module")
def both(rendered, tmp_path_factory):
    base = tmp_path_factory.mktemp("versions")
    return copy_as(rendered, base / "v1", 1), copy_as(rendered, base / "v2", 2)



def test_v2_arrays_equal_v1_archives(both):
    """The v2 .npy files hold the v1 npz arrays exactly (read back with plain np.load / zipfile)."""
    import json

    v1, v2 = both
    man = json.loads((v2 / "manifest.json").read_text())
    for seg in man["segments"]:
        a, b = read_segment(v1, seg, man["views"]), read_segment(v2, seg, man["views"])
        assert np.array_equal(a["signed"], b["signed"]) and a["signed"].dtype == b["signed"].dtype == np.float16
        assert np.array_equal(a["labels"], b["labels"]) and b["labels"].shape[1] == 1310
        for k in a["body"]:
            assert np.array_equal(a["body"][k].astype(np.float32), b["body"][k])
        for v in man["views"]:
            assert np.array_equal(a["cams"][v][1], b["cams"][v][1])


def test_v1_and_v2_serve_identical_samples(both):
    from trumans_vision.loaders import TrumansFrames

    v1, v2 = both
    for kw in ({}, {"contact_threshold": 0.05}):
        a = TrumansFrames(v1, views=("follow", "ego"), **kw)
        b = TrumansFrames(v2, views=("follow", "ego"), **kw)
        assert len(a) == len(b) == 8
        for i in range(len(a)):
            assert_same(a[i], b[i])


def test_index_is_numpy_and_matches_brute_force(both):
    from trumans_vision.loaders import TrumansFrames

    v2 = both[1]
    ds = TrumansFrames(v2, views=("follow", "ego"))
    man = __import__("json").loads((v2 / "manifest.json").read_text())
    brute = [(s, v, t, man["segments"][s]["frame_ids"][t]) for s in sorted(man["segments"]) for v in ("follow", "ego")
             for t in range(man["segments"][s]["num_frames"])]
    assert [ds._index.locate(i) for i in range(len(ds))] == brute
    arrays = [x for x in vars(ds._index).values() if isinstance(x, np.ndarray)]
    per_sample = sum(a.nbytes for a in arrays) / len(ds)
    assert per_sample < 16  # 4 frames x 2 views here; ~4 bytes per frame at release scale
    assert "frame_ids" not in next(iter(ds.manifest["segments"].values()))  # no per-frame lists kept
    assert ds._index.find(brute[5][0], brute[5][1], brute[5][3]) == 5


def _rchar() -> int:
    with open("/proc/self/io") as f:
        return int(next(line for line in f if line.startswith("rchar")).split()[1])


@pytest.mark.skipif(not __import__("os").path.exists("/proc/self/io"), reason="needs /proc/self/io (Linux)")
def test_cold_getitem_reads_only_its_rows(both, tmp_path):
    """A 2000-row segment: the first sample read from it reads far less than its arrays (v2), while v1
    reads its whole contact archive (the test fails on the v1 layout)."""
    from trumans_vision.loaders import TrumansFrames

    rows = 2000
    src = both[1]
    got = {}
    for version in (1, 2):
        root = copy_as(src, tmp_path / f"long_v{version}", version, rows=rows)
        ds = TrumansFrames(root, views=("follow",))
        segs = ds.segments
        warm = ds._index.position(segs[0], "follow", 3)
        cold = ds._index.position(segs[1], "follow", 1234)
        for i in (warm, cold):
            seg, view, t = ds.locate(i)
            link_frame(src, root, seg, view, t, ("rgb", "depth", "seg"))
        fresh = pickle.loads(pickle.dumps(ds))  # as a DataLoader worker gets it
        fresh[warm]  # once per worker (imports, body model, its file check): not what is measured
        r0 = _rchar()
        s = fresh[cold]
        got[version] = _rchar() - r0
        assert s["meta"]["frame"] == 1234
    seg_arrays = rows * (10475 * 2 + 1310)  # signed + labels of one segment, bytes
    assert got[2] < seg_arrays / 50, got
    assert got[1] > seg_arrays * 0.9, got  # the v1 layout reads the segment


def test_construction_reads_manifest_only_and_pickles_small(both, tmp_path):
    import json

    from trumans_vision.loaders import TrumansFrames

    root = copy_as(both[1], tmp_path / "v2", 2)
    man = json.loads((root / "manifest.json").read_text())
    import shutil

    for seg in man["segments"]:  # no per-segment file is opened by __init__: remove them all
        shutil.rmtree(root / seg)
    ds = TrumansFrames(root, views=("follow", "ego"))
    assert len(ds) == 8
    with pytest.raises(FileNotFoundError, match="meta.json"):
        ds[0]
    assert len(pickle.dumps(ds)) < 20000

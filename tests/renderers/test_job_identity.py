"""The regeneration job's outputs are byte-identical to those of the code before the issue-12 work on the
synthetic release, except for the deliberate changes listed in CHANGES.

``golden/job_digests.json``: digests written by ``tests/renderers/golden/job_digests.py`` with main at
cc9a096 (issue-10 layout, issue-11 format v2, issue-13/15 manifest keys, none of the issue-12 work; earlier
bases e8f4b05, c24409c and 7088156 gave the same frame files; only the per-segment arrays' format, the
manifest keys and the float64 rounding of some camera poses moved). Re-generate it there when main
changes the outputs. ``golden/job_digests_changed.json``:
the new digests of the files a deliberate change touched (CHANGES) or added (ADDED), nothing else."""

from __future__ import annotations

import fnmatch
import json
import sys
from pathlib import Path

import pytest
import torch

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

GOLDEN = Path(__file__).parent / "golden"
# Deliberate changes: file pattern -> why (their digests are in job_digests_changed.json)
CHANGES = {
    "*/normal/*.exr": "normals turned towards the camera by the sign of n . view ray instead of n_z (wrong at "
                      "grazing angles near the edge of a wide view); shaded RGB is unchanged (two-sided |n . l|)",
    "*/arrays/meta.json": "issue 19: the 'annotations' record of the per-view rows (version, maps used)",
    "manifest.json": "issue 19: 'annotations': 1 in the header (every segment holds the per-view rows)",
}
# Deliberate additions: file pattern -> why (their digests are pinned in job_digests_changed.json too)
ADDED = {
    "*/arrays/ann.*.npy": "issue 19: per-view annotation rows (camera-frame orient/transl, COCO-18 keypoints, "
                          "boxes from seg and vertices, visible fraction); every other file is unchanged",
}


def _old_outputs(base: dict, changed: dict, run: str) -> dict:
    """Digests of what the job wrote before issue 19: the golden files with the earlier deliberate change
    (normals) applied."""
    return {k: changed[run][k] if k in changed[run] and fnmatch.fnmatch(k, "*/normal/*.exr") else v
            for k, v in base[run].items()}


@pytest.fixture(scope="module")
def body():
    from trumans_vision.body import BodyModel

    # one thread, as golden/job_digests.py renders (and as the whole suite runs: test modules set it when
    # collected): with two, MKL's results depend on buffer alignment, so any change of allocations moves the
    # last bit of some depths
    torch.set_num_threads(1)

    return BodyModel("smplx", gender="male")


def _golden():
    sys.path.insert(0, str(GOLDEN))
    try:
        import job_digests
    finally:
        sys.path.remove(str(GOLDEN))
    return job_digests


@pytest.fixture(scope="module")
def rendered_all(trumans_synth, tmp_path_factory, body):
    out = tmp_path_factory.mktemp("identity")
    return out, _golden().render_all(trumans_synth.root, out, body)


def test_outputs_identical_to_the_golden_commit(rendered_all):
    _, got = rendered_all
    base = json.loads((GOLDEN / "job_digests.json").read_text())
    changed = json.loads((GOLDEN / "job_digests_changed.json").read_text())
    for run in base:
        added = sorted(set(got[run]) - set(base[run]))
        assert set(base[run]) <= set(got[run]), run
        assert added and all(any(fnmatch.fnmatch(k, pat) for pat in ADDED) for k in added), run
        deliberate = [k for k in got[run] if any(fnmatch.fnmatch(k, pat) for pat in {**CHANGES, **ADDED})]
        assert set(changed[run]) <= set(deliberate) and set(added) <= set(changed[run]), run
        for k in got[run]:
            want = changed[run][k] if k in changed[run] else base[run][k]
            assert got[run][k] == want, f"{run}: {k} differs from the golden digest"
        assert any(changed[run][k] != base[run][k] for k in changed[run] if k in base[run])  # the change is real


def _strip_annotations(out):
    """What the job wrote before issue 19: the same folder without the ann.* rows and their two records
    (meta.json / manifest.json in the job's serialization)."""
    for m in out.glob("*/arrays/meta.json"):
        meta = json.loads(m.read_text())
        del meta["annotations"]
        m.write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
        for p in m.parent.glob("ann.*.npy"):
            p.unlink()
    man = json.loads((out / "manifest.json").read_text())
    del man["annotations"]
    (out / "manifest.json").write_text(json.dumps(man, indent=1, sort_keys=True) + "\n")


def test_a_render_from_before_the_rows_loads_with_a_hint_and_migrates_to_the_fresh_bytes(rendered_all, tmp_path,
                                                                                         trumans_synth):
    import shutil

    import numpy as np

    from trumans_vision.cli import main
    from trumans_vision.loaders import TrumansFrames
    from trumans_vision.loaders.trumans_frames import StaleRenderWarning

    out, _ = rendered_all
    fresh = out / "quarter"
    old = tmp_path / "old"
    shutil.copytree(fresh, old)
    _strip_annotations(old)
    base = json.loads((GOLDEN / "job_digests.json").read_text())
    changed = json.loads((GOLDEN / "job_digests_changed.json").read_text())
    assert _golden().tree(old) == _old_outputs(base, changed, "quarter")  # exactly the old job's outputs
    kw = {"views": ("follow", "ego"), "modalities": ("rgb", "depth", "seg")}
    with pytest.warns(StaleRenderWarning, match=r"^[^\n]*run: trumans-vision migrate [^\n]*$"):
        stale = TrumansFrames(old, **kw)
    new = TrumansFrames(fresh, **kw)
    for i in range(len(new)):
        a, b = stale[i], new[i]
        for k in ("image", "depth", "segmentation", "bbox", "has_bbox", "contact", "K"):
            assert torch.equal(a[k], b[k]), k
        assert (a["keypoints2d"] - b["keypoints2d"]).abs().max() <= 1e-4
        assert (a["body"]["transl"] - b["body"]["transl"]).abs().max() <= 1e-6
    # resuming the old folder with this code: one line, saying to migrate first (nothing written)
    assert main(["render", str(trumans_synth.root), str(old), "--views", "follow,ego", "--modalities",
                 "rgb,depth,seg,normal", "--every", "20", "--scale", "0.25", "--quiet"]) == 2
    assert main(["migrate", str(old), "--quiet"]) == 0
    files = sorted(p.relative_to(fresh) for p in fresh.rglob("*") if p.is_file() and p.name != ".manifest.lock")
    assert files == sorted(p.relative_to(old) for p in old.rglob("*") if p.is_file() and p.name != ".manifest.lock")
    for p in files:
        assert (old / p).read_bytes() == (fresh / p).read_bytes(), p  # byte-identical to the fresh render
    assert np.load(old / files[0].parts[0] / "arrays" / "ann.follow.keypoints2d.npy").shape[1:] == (18, 3)

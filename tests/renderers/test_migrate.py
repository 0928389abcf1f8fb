"""`trumans-vision migrate`: a version 1 folder becomes the version 2 folder the job writes, resumably."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.fixtures.rendered import assert_same, copy_as, render_quarter

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def rendered(trumans_synth, tmp_path_factory):
    return render_quarter(trumans_synth, tmp_path_factory.mktemp("migrate") / "rendered", ("rgb", "seg"), 20)


def test_migrate_gives_the_jobs_v2_files_and_samples(rendered, tmp_path, monkeypatch):
    import trumans_vision.renderers.migrate as mg
    from trumans_vision.cli import main
    from trumans_vision.loaders import TrumansFrames

    old = copy_as(rendered, tmp_path / "old", 1)
    segs = sorted(json.loads((old / "manifest.json").read_text())["segments"])
    assert (old / segs[0] / "contact.npz").is_file() and not (old / segs[0] / "arrays").exists()
    real, calls = mg._migrate_segment, {"n": 0}

    def dying(*a, **k):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt("killed")
        return real(*a, **k)

    monkeypatch.setattr(mg, "_migrate_segment", dying)
    with pytest.raises(KeyboardInterrupt):
        mg.migrate_to_v2(old, progress=False)
    assert json.loads((old / "manifest.json").read_text())["format_version"] == 1  # still a v1 folder
    assert len(TrumansFrames(old, views=("follow", "ego"), modalities=("rgb", "seg"))) == 8
    monkeypatch.setattr(mg, "_migrate_segment", real)
    assert main(["migrate", str(old), "--quiet"]) == 0
    assert json.loads((old / "manifest.json").read_text())["format_version"] == 2
    for seg in segs:
        assert not (old / seg / "contact.npz").exists() and not (old / seg / "follow" / "cameras.npz").exists()
        for p in sorted((rendered / seg / "arrays").glob("*.npy")):
            assert (old / seg / "arrays" / p.name).read_bytes() == p.read_bytes(), p.name
        a = json.loads((rendered / seg / "arrays" / "meta.json").read_text())
        assert json.loads((old / seg / "arrays" / "meta.json").read_text()) == a
    kw = {"views": ("follow", "ego"), "modalities": ("rgb", "seg")}
    x, y = TrumansFrames(rendered, **kw), TrumansFrames(old, **kw)
    for i in range(len(x)):
        assert_same(x[i], y[i])
    s = mg.migrate_to_v2(old, progress=False)  # a finished folder: nothing to do
    assert s.migrated == [] and s.removed == 0 and len(s.skipped) == 2
    np.testing.assert_array_equal(np.load(old / segs[0] / "arrays" / "frame_ids.npy"), [0, 20])

"""Tar shards: pack -> TrumansFrames over the shards equals TrumansFrames over the folder, resume, damage."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.fixtures.rendered import assert_same, render_quarter

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def rendered(trumans_synth, tmp_path_factory):
    return render_quarter(trumans_synth, tmp_path_factory.mktemp("shards") / "rendered",
                          ("rgb", "depth", "seg", "normal"), 10)


@pytest.fixture(scope="module")
def packed(rendered, tmp_path_factory):
    from trumans_vision.loaders.trumans_shards import pack_rendered

    out = tmp_path_factory.mktemp("packed") / "shards"
    s = pack_rendered(rendered, out, shard_size="300KB", progress=False)
    assert s.samples == 16 and s.written >= 3
    return out


def _files(d):
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


def test_shards_serve_identical_samples(rendered, packed):
    from trumans_vision.loaders import TrumansFrames

    for kw in ({"views": ("follow", "ego"), "modalities": ("rgb", "depth", "seg", "normal")},
               {"views": ("ego",), "contact_threshold": 0.05},
               {"views": ("follow",), "split": "train"}):
        a, b = TrumansFrames(rendered, **kw), TrumansFrames(packed, **kw)
        assert len(a) == len(b) > 0
        for i in range(len(a)):
            assert_same(a[i], b[i])


def test_shards_are_webdataset_tars(rendered, packed):
    """The webdataset package itself reads the shards: one key per sample, members byte-equal to the files."""
    import webdataset as wds

    info = json.loads((packed / "shards.json").read_text())
    urls = [str(packed / s["name"]) for s in info["shards"]]
    n = 0
    for smp in wds.WebDataset(urls, shardshuffle=False):
        meta = json.loads(smp["json"])
        assert smp["__key__"] == f"{meta['segment']}/{meta['view']}/{meta['frame']:06d}"
        for ext, m, e in (("jpg", "rgb", "jpg"), ("depth.exr", "depth", "exr"), ("seg.png", "seg", "png"),
                          ("normal.exr", "normal", "exr")):
            assert smp[ext] == (rendered / meta["segment"] / meta["view"] / m / f"{meta['frame']:06d}.{e}").read_bytes()
        z = np.load(__import__("io").BytesIO(smp["npz"]))
        assert z["K"].shape == (3, 3) and z["contact.signed"].shape == (10475,)
        n += 1
    assert n == info["num_samples"] == 16
    sizes = [s["size"] for s in info["shards"]]
    assert all(s <= 300_000 + 10240 for s in sizes) and len(sizes) >= 4  # the asked size + tar record padding


def test_interrupted_pack_resumes_to_identical_shards(rendered, packed, tmp_path, monkeypatch):
    import trumans_vision.loaders.trumans_shards as ts

    real = ts._write_shard
    calls = {"n": 0}

    def dying(path, *a, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            with open(path.parent / f".{path.name}.partial.tmp", "wb") as f:  # what a kill leaves behind
                f.write(b"x" * 1000)
            raise KeyboardInterrupt("killed")
        return real(path, *a, **k)

    out = tmp_path / "shards"
    monkeypatch.setattr(ts, "_write_shard", dying)
    with pytest.raises(KeyboardInterrupt):
        ts.pack_rendered(rendered, out, shard_size="300KB", progress=False)
    assert not (out / "shards.json").exists() and (out / "shard-000001.tar").exists()
    monkeypatch.setattr(ts, "_write_shard", real)
    s = ts.pack_rendered(rendered, out, shard_size="300KB", progress=False)
    assert s.resumed == 2 and s.written >= 1
    assert _files(out) == _files(packed)


def test_truncated_shard_is_named(packed, tmp_path):
    import shutil

    from trumans_vision._checks import DataError
    from trumans_vision.loaders import TrumansFrames

    bad = tmp_path / "bad"
    shutil.copytree(packed, bad)
    p = bad / "shard-000001.tar"
    p.write_bytes(p.read_bytes()[:5000])
    with pytest.raises(DataError, match=r"shard-000001\.tar: truncated shard"):
        TrumansFrames(bad, views=("follow", "ego"))


def test_pack_refuses_other_settings_and_shard_input(rendered, packed, tmp_path):
    from trumans_vision.loaders.trumans_shards import pack_rendered, parse_size

    assert parse_size("1GB") == 10**9 and parse_size("500MB") == 5 * 10**8 and parse_size("64KB") == 64000
    with pytest.raises(ValueError, match="shard_size"):
        parse_size("big")
    with pytest.raises(ValueError, match="already a shard folder"):
        pack_rendered(packed, tmp_path / "x", progress=False)
    (tmp_path / "y").mkdir()
    (tmp_path / "y" / ".pack.json").write_text(json.dumps({"shard_size": 1}))
    with pytest.raises(ValueError, match="other settings"):
        pack_rendered(rendered, tmp_path / "y", progress=False)


def test_cli_pack_and_damaged_shard_one_line(rendered, packed, tmp_path, capsys):
    import shutil

    from trumans_vision.cli import main
    from trumans_vision.loaders import TrumansFrames

    out = tmp_path / "cli_shards"
    assert main(["pack", str(rendered), str(out), "--shard-size", "300KB", "--quiet"]) == 0
    assert "16 samples" in capsys.readouterr().out
    assert _files(out) == _files(packed)
    bad = tmp_path / "bad"
    shutil.copytree(packed, bad)
    p = bad / "shard-000002.tar"
    p.write_bytes(p.read_bytes()[:-3000])
    code = main(["export-coco", str(bad), str(tmp_path / "c.json"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "shard-000002.tar: truncated shard" in err
    assert main(["pack", str(tmp_path / "nothing"), str(tmp_path / "o")]) == 2
    assert "manifest.json" in capsys.readouterr().err
    assert len(TrumansFrames(packed, views=("follow",))) == 8


def _frame_file(root, k: int, modality: str = "rgb"):
    """(path of sample k's frame file in the rendered folder, (segment, view, frame id))."""
    from trumans_vision.loaders import TrumansFrames

    ds = TrumansFrames(root, views=("follow", "ego"))
    seg, view, t = ds.locate(k)
    man = json.loads((root / "manifest.json").read_text())
    fid = man["segments"][seg]["frame_ids"][t]
    return root / seg / view / modality / f"{fid:06d}.{'jpg' if modality == 'rgb' else 'exr'}", (seg, view, fid)


@pytest.mark.parametrize("modality, reason", [("rgb", "truncated JPEG"), ("depth", "truncated EXR")])
def test_pack_stops_at_a_damaged_frame_naming_it(rendered, tmp_path, capsys, modality, reason):
    """`pack` verifies every frame file it packs: a truncated one stops it (exit 2) with one line naming
    the file, and no shard index is written (it used to pack the damaged bytes)."""
    import shutil

    from trumans_vision.cli import main

    bad = tmp_path / "rendered"
    shutil.copytree(rendered, bad)
    path, _ = _frame_file(bad, 5, modality)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    code = main(["pack", str(bad), str(tmp_path / "shards"), "--shard-size", "300KB", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert f"{path}: {reason}" in err
    assert not (tmp_path / "shards" / "shards.json").exists()


def test_a_damaged_member_read_back_from_shards_names_its_source_frame(rendered, packed, tmp_path, capsys):
    """A JPEG member damaged inside a shard (its end marker overwritten, the tar intact): the one-line
    error names the member and the rendered frame file it was packed from."""
    import shutil

    from trumans_vision.cli import main
    from trumans_vision.io.segment_arrays import NpyRows

    bad = tmp_path / "shards"
    shutil.copytree(packed, bad)
    info = json.loads((bad / "shards.json").read_text())
    k, j = 6, info["members"].index("jpg")
    row = NpyRows(bad / "index.npy").row(k)
    shard = bad / info["shards"][int(row[0])]["name"]
    off, size = int(row[1 + 2 * j]), int(row[2 + 2 * j])
    tar = bytearray(shard.read_bytes())
    assert tar[off + size - 2:off + size] == b"\xff\xd9"
    tar[off + size - 2:off + size] = b"\x00\x00"
    shard.write_bytes(bytes(tar))
    source, (seg, view, fid) = _frame_file(rendered, k)
    code = main(["export-coco", str(bad), str(tmp_path / "c.json"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert f"{shard}:{k}.jpg (packed from {source.resolve()})" in err and "truncated JPEG" in err

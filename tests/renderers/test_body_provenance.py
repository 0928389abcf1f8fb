"""Which body model made a rendered dataset: recorded in the manifest, enforced on resume and on load,
passed by --model-path, and used for the follow camera."""

import hashlib
import json

import numpy as np
import pytest

from tests.fixtures.models import write_other_smplx
from trumans_vision.cli import main

FAST = ["--views", "follow", "--modalities", "rgb,depth,seg", "--scale", "0.25", "--every", "20", "--quiet"]


@pytest.fixture(scope="module")
def other(tmp_path_factory):
    return write_other_smplx(tmp_path_factory.mktemp("other_model"))


@pytest.fixture(scope="module")
def runs(trumans_synth, other, tmp_path_factory):
    """Two renders of one segment: on the default mannequin (a) and with --model-path (b)."""
    tmp = tmp_path_factory.mktemp("provenance")
    seg = trumans_synth.segments[0]["name"]
    a, b = tmp / "a", tmp / "b"
    assert main(["render", str(trumans_synth.root), str(a), "--segments", seg, *FAST]) == 0
    assert main(["render", str(trumans_synth.root), str(b), "--segments", seg, "--model-path", str(other), *FAST]) == 0
    return {"a": a, "b": b, "seg": seg, "root": trumans_synth.root}


def _one_line(capsys):
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_manifest_records_the_body_model(runs, other):
    from trumans_vision.body import BodyModel

    ma = json.loads((runs["a"] / "manifest.json").read_text())
    mb = json.loads((runs["b"] / "manifest.json").read_text())
    mann = BodyModel("smplx", gender="male").model_file
    assert ma["body_model"] == "smplx" and ma["gender"] == "male" and ma["num_vertices"] == 10475
    assert ma["mannequin"] is True and ma["flat_hand_mean"] is True and ma["body_model_file"] == "SMPLX_MALE.npz"
    assert ma["body_model_sha256"] == hashlib.sha256(mann.read_bytes()).hexdigest()
    theirs = other / "smplx" / "SMPLX_MALE.npz"
    assert mb["mannequin"] is False and mb["body_model_sha256"] == hashlib.sha256(theirs.read_bytes()).hexdigest()


def test_resume_with_another_body_model_exits_2_with_one_line(runs, other, capsys):
    before = {p: p.read_bytes() for p in sorted(runs["a"].rglob("*")) if p.is_file()}
    code = main(["render", str(runs["root"]), str(runs["a"]), "--segments", runs["seg"], "--model-path", str(other),
                 *FAST])
    line = _one_line(capsys)
    assert code == 2 and "manifest.json" in line and "mannequin smplx male" in line and "licensed smplx male" in line
    code = main(["render", str(runs["root"]), str(runs["a"]), "--segments", runs["seg"], "--flat-hand-mean", "false",
                 *FAST])
    line = _one_line(capsys)
    assert code == 2 and "flat_hand_mean: True there, False here" in line
    after = {p: p.read_bytes() for p in sorted(runs["a"].rglob("*")) if p.is_file()}
    assert after == before  # nothing written, nothing lost
    # the same model resumes (nothing left to do)
    assert main(["render", str(runs["root"]), str(runs["a"]), "--segments", runs["seg"], *FAST]) == 0


def test_follow_camera_uses_the_jobs_body_model(runs, other):
    """The follow camera is recovered about the rest pelvis of the job's model, not the default one."""
    from trumans_vision.body import rest_pelvis
    from trumans_vision.cameras import follow_cameras
    from trumans_vision.loaders import TrumansFrames
    from trumans_vision.release import TrumansRelease

    rel = TrumansRelease(runs["root"])
    seg = rel.segment(runs["seg"])
    fids = list(np.asarray(rel.array("frame_id")[seg.start:seg.stop]))
    j0 = rest_pelvis("smplx", "male", model_path=str(other))
    assert abs(j0[1] - rest_pelvis("smplx", "male")[1]) > 0.02  # the other model's pelvis is 3 cm higher
    want = follow_cameras(rel, runs["seg"], pelvis_rest=j0).world_to_cam
    a = TrumansFrames(runs["a"], keypoints=False)
    b = TrumansFrames(runs["b"], model_path=other, keypoints=False)
    assert len(a) == len(b) == 2
    for i in range(len(b)):
        sa, sb = a[i], b[i]
        local = fids.index(int(sb["meta"]["frame"]))
        np.testing.assert_allclose(sb["world_to_cam"].numpy(), want[local], atol=1e-5)
        assert np.abs(sb["world_to_cam"].numpy() - sa["world_to_cam"].numpy()).max() > 1e-3


def test_loader_refuses_contact_of_another_model_unless_transferred(runs, other, capsys):
    from trumans_vision._checks import DataError
    from trumans_vision.loaders import TrumansFrames

    with pytest.raises(DataError, match="contact labels are vertex ids of the mannequin smplx male"):
        TrumansFrames(runs["a"], model_path=other)
    with pytest.raises(DataError, match="licensed smplx male"):
        TrumansFrames(runs["b"])  # rendered on the other model, loaded on the mannequin
    same = TrumansFrames(runs["b"], model_path=other)[0]
    assert same["has_contact"]
    native = TrumansFrames(runs["a"])
    moved = TrumansFrames(runs["a"], model_path=other, transfer_contact=True)
    for i in range(len(native)):
        c0, c1 = native[i]["contact"], moved[i]["contact"]
        assert (c0 == c1).float().mean() > 0.995  # templates 3 cm apart: a near-identity correspondence
    # the command line: one line, exit 2 (check reads the rendered dataset through TrumansFrames)
    code = main(["check", str(runs["a"]), "--dataset", "trumans", "--model-path", str(other), "--limit", "1",
                 "--no-pictures", "--out", str(runs["a"].parent / "chk_bad")])
    line = _one_line(capsys)
    assert code == 2 and "contact labels are vertex ids" in line


def test_check_with_model_path(runs, other, capsys):
    out = runs["b"].parent / "chk_b"
    assert main(["check", str(runs["b"]), "--dataset", "trumans", "--model-path", str(other), "--limit", "1",
                 "--no-pictures", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["check", str(runs["b"]), "--dataset", "trumans", "--limit", "1", "--no-pictures",
                 "--out", str(out) + "_default"]) == 2
    assert "contact labels are vertex ids" in _one_line(capsys)

"""Body-model records: what a manifest keeps and how two records are compared."""

import numpy as np

from trumans_vision.body import BodyModel, write_mannequins
from trumans_vision.body.provenance import describe_model, file_sha256, model_mismatch, model_record


def test_record_and_mismatch(tmp_path):
    bm = BodyModel("smplx", gender="male")
    rec = model_record(bm)
    assert rec["body_model"] == "smplx" and rec["gender"] == "male" and rec["num_vertices"] == 10475
    assert rec["mannequin"] is True and rec["flat_hand_mean"] is True
    import hashlib

    assert rec["body_model_sha256"] == hashlib.sha256(bm.model_file.read_bytes()).hexdigest()
    assert model_mismatch(rec, dict(rec)) is None
    assert model_mismatch(rec, model_record(BodyModel("smplx", gender="male", flat_hand_mean=False))) == \
        "flat_hand_mean: True there, False here"
    # another file with the same counts (here: a mannequin copy with one vertex moved) differs by its hash
    p = write_mannequins(tmp_path / "m")["smplx/male"]
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["v_template"] = arrays["v_template"].copy()
    arrays["v_template"][0, 0] += 1e-3
    other = tmp_path / "other" / p.name
    other.parent.mkdir()
    np.savez(other, **arrays)
    rec2 = model_record(BodyModel("smplx", gender="male", model_path=other))
    assert file_sha256(other) != rec["body_model_sha256"]
    assert model_mismatch(rec, rec2).startswith("body_model_sha256:")
    assert "mannequin smplx male (10475 vertices" in describe_model(rec)
    old = {k: v for k, v in rec.items() if k != "flat_hand_mean"}  # a manifest from before the key existed
    assert model_mismatch(old, rec) is None

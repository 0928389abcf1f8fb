"""The paper-style table, topology conversion for mixed batches, the recipe transform."""

import pytest
import torch

from tests.train.synthetic import SchemaSamples
from trumans_vision._checks import DataError
from trumans_vision.sample import validate_sample
from trumans_vision.train.data import RecipeTransform, to_body_model
from trumans_vision.train.eval import format_table


def test_table4_layout():
    rows = [{"title": "3DPW", "task": "mesh", "protocol": "3dpw-official", "dataset": "3dpw", "split": "test",
             "n": 35515, "mpve": 101.33, "mpjpe": 88.21, "pa_mpjpe": 54.44},
            {"title": "3DPW + TRUMANS (2:1)", "task": "mesh", "protocol": "3dpw-official", "dataset": "3dpw",
             "split": "test", "n": 35515, "mpve": 88.8, "mpjpe": 77.2, "pa_mpjpe": 46.4}]
    lines = format_table(rows).splitlines()
    assert lines[0] == "Table 4 layout: mesh estimation on 3dpw (test), protocol 3dpw-official"
    assert lines[1].split("  ")[0].strip() == "Training data" and "PA-MPJPE (mm) ↓" in lines[1]
    assert set(lines[2]) == {"-"}
    assert lines[3].split() == ["3DPW", "101.3", "88.2", "54.4", "35515"]
    assert lines[4].split()[-4:] == ["88.8", "77.2", "46.4", "35515"]
    same = format_table([dict(rows[0], step=10), dict(rows[0], step=20)]).splitlines()
    assert same[3].startswith("3DPW @ step 10") and same[4].startswith("3DPW @ step 20")
    with pytest.raises(ValueError, match="one task"):
        format_table(rows + [dict(rows[0], protocol="h36m-14")])


def test_table5_layout():
    row = {"title": "DAMON + TRUMANS (1:1)", "task": "contact", "protocol": "deco", "dataset": "damon",
           "split": "test", "n": 12, "precision": 0.5, "recall": 0.25, "f1": 1 / 3, "geo_fp_cm": 18.874,
           "geo_fn_cm": 3.1}
    t = format_table([row]).splitlines()
    assert t[0].startswith("Table 5 layout: contact estimation on damon (test), protocol deco")
    assert t[3].split()[-6:] == ["0.500", "0.250", "0.333", "18.87", "3.10", "12"]


def test_to_body_model_smplx_to_smpl_and_back():
    s = SchemaSamples(n=1, body_model="smplx")[0]
    t = to_body_model(s, "smpl")
    validate_sample(t)
    assert t["body"]["body_model"] == "smpl" and t["body"]["body_pose"].shape == (69,)
    assert torch.equal(t["body"]["body_pose"][:63], s["body"]["body_pose"])
    assert torch.equal(t["body"]["body_pose"][63:], torch.zeros(6))  # SMPL hand joints 22-23
    back = to_body_model(t, "smplx")
    validate_sample(back)
    assert torch.equal(back["body"]["body_pose"], s["body"]["body_pose"])
    c = SchemaSamples(n=1, body_model="smplx", contact=True)[0]
    dropped = to_body_model(c, "smpl", task="mesh")
    assert not bool(dropped["has_contact"]) and dropped["contact"].shape == (6890,)
    with pytest.raises(DataError, match="ask its loader for smpl labels"):
        to_body_model(c, "smpl", task="contact")


def test_recipe_transform_fixed_size_and_k():
    s = SchemaSamples(n=1, hw=(72, 88))[0]
    out = RecipeTransform((32, 32), "smplx", validate=True)(s)
    assert out["image"].shape == (3, 32, 32) and out["depth"].shape == (1, 32, 32)
    # the crop is a square of side 1.2 * max(box w, h) = 1.2 * 57.6 around the box centre (44, 36)
    side = 1.2 * 0.8 * 72
    x0, y0 = 44 - side / 2, 36 - side / 2
    sc = 32 / side
    want = torch.tensor([[100 * sc, 0, (44 - x0) * sc], [0, 100 * sc, (36 - y0) * sc], [0, 0, 1]])
    torch.testing.assert_close(out["K"], want, atol=1e-4, rtol=1e-5)

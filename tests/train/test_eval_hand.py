"""evaluate() pinned by hand: tiny evaluation sets with known predictions, numbers computed here.

The predictions come from an *oracle* plugged in through the model contract: it copies the batch's
ground truth and changes it in known ways (a 90 degree global rotation; chosen contact vertices).
Expected values use only the rest joints / vertices of the body models and the formulas of the
protocols (rotations about the root joint, a numpy Umeyama fit, counts of vertices).
"""

import numpy as np
import pytest
import torch

from trumans_vision.body import BodyModel
from trumans_vision.geometry import axis_angle_to_matrix
from trumans_vision.metrics import H36M_TO_J14
from trumans_vision.sample import NUM_VERTICES, make_sample
from trumans_vision.train.eval import evaluate, format_table
from trumans_vision.train.loop import CHECKPOINT_FORMAT
from trumans_vision.train.recipe import load_recipe

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")
ORACLE = "tests.train.test_eval_hand:Oracle"


class Oracle(torch.nn.Module):
    """Known predictions: mesh = GT with ``rotate_deg`` about z added to frames ``rotate_frames``;
    contact = probability 0.9 on vertices ``range(*pred[frame])``, 0.1 elsewhere."""

    def __init__(self, task, body_model, rotate_frames=(), rotate_deg=90.0, pred=()):
        super().__init__()
        self.task, self.body_model = task, body_model
        self.rotate_frames, self.rotate_deg, self.pred = list(rotate_frames), float(rotate_deg), list(pred)

    def forward(self, batch):
        frames = [int(f) for f in batch["meta"]["frame"]]
        if self.task == "contact":
            p = torch.full((len(frames), NUM_VERTICES[self.body_model]), 0.1)
            for i, f in enumerate(frames):
                p[i, slice(*self.pred[f])] = 0.9
            return {"contact": p}
        body = {k: batch["body"][k].clone() for k in ("global_orient", "body_pose", "betas")}
        for i, f in enumerate(frames):
            if f in self.rotate_frames:
                body["global_orient"][i] = torch.tensor([0.0, 0.0, np.deg2rad(self.rotate_deg)])
        return {"body": body}


class Tiny(torch.utils.data.Dataset):
    """Samples from a list of specs: gender, has_body, has_keypoints2d, contact vertex range or None."""

    def __init__(self, specs, body_model):
        self.specs, self.body_model = specs, body_model

    def __len__(self):
        return len(self.specs)

    def __getitem__(self, i):
        s = self.specs[i]
        body = {"gender": s.get("gender", "neutral")} if s.get("body", True) else None
        kp = np.c_[np.arange(18.0) + 5, np.full(18, 10.0), np.ones(18)] if s.get("kp", True) else None
        contact = None
        if "contact" in s and s["contact"] is not None:
            contact = np.zeros(NUM_VERTICES[self.body_model], np.float32)
            contact[slice(*s["contact"])] = 1.0
        return make_sample(image=torch.zeros(3, 16, 16, dtype=torch.uint8), K=np.eye(3), world_to_cam=np.eye(4),
                           body=body, bbox=[2, 2, 14, 14], dataset="tiny", sequence="hand", frame=i,
                           body_model=self.body_model, keypoints2d=kp, contact=contact)


def checkpoint(tmp_path, task, body_model, protocol, args):
    recipe = load_recipe({"name": f"hand_{task}", "title": "hand values", "task": task, "body_model": body_model,
                          "datasets": {"tiny": {"loader": "tests.train.test_eval_hand:Tiny"}},
                          "model": {"name": ORACLE, "args": args}, "eval": {"protocol": protocol}})
    path = tmp_path / f"{task}_{body_model}.pt"
    torch.save({"format": CHECKPOINT_FORMAT, "recipe": recipe, "step": 0, "model": {}}, path)
    return path


def rest(body_model, gender):
    out = BodyModel(body_model, gender=gender)({"betas": torch.zeros(1, 10)})
    return out.vertices[0].double().numpy(), out.joints[0].double().numpy()


def umeyama_np(x, y):
    """x moved onto y by the best similarity (peers.md's formula), numpy float64."""
    mx, my = x.mean(0), y.mean(0)
    a, b = (x - mx).T, (y - my).T
    k = a @ b.T
    u, _, vt = np.linalg.svd(k)
    z = np.eye(3)
    z[2, 2] = np.sign(np.linalg.det(u @ vt))
    r = vt.T @ z @ u.T
    s = np.trace(r @ k) / (a**2).sum()
    return s * x @ r.T + (my - s * r @ mx)


def err_mm(p, g):
    return float(np.linalg.norm(p - g, axis=-1).mean() * 1000)


RZ = axis_angle_to_matrix(torch.tensor([0.0, 0.0, np.pi / 2])).double().numpy()
MESH_SPECS = [{"gender": "neutral"}, {"gender": "male"}, {"gender": "neutral"},
              {"gender": "female", "kp": False}, {"body": False}]


def test_mesh_3dpw_official_by_hand(tmp_path):
    """Gender split inside a batch, samples without 2D keypoints or without a body dropped, SMPL."""
    ck = checkpoint(tmp_path, "mesh", "smpl", "3dpw-official", {"rotate_frames": [2]})
    res = evaluate(ck, dataset="tiny", dataset_obj=Tiny(MESH_SPECS, "smpl"), batch_size=2, progress=False,
                   device="cpu")
    vn, jn = rest("smpl", "neutral")
    vm, jm = rest("smpl", "male")
    # sample 0: prediction = GT -> 0. sample 1: the same parameters on the neutral vs the male body.
    # sample 2: the prediction is the GT turned 90 degrees about z around the root joint.
    # samples 3 (no keypoints2d) and 4 (no body) do not count under 3dpw-official.
    jn_r, jm_r, rot = jn - jn[0], jm - jm[0], (jn - jn[0]) @ RZ.T
    mpjpe = [0.0, err_mm(jn_r, jm_r), err_mm(rot, jn_r)]
    mpve = [0.0, err_mm(vn - jn[0], vm - jm[0]), err_mm((vn - jn[0]) @ RZ.T, vn - jn[0])]
    pa = [0.0, err_mm(umeyama_np(jn_r, jm_r), jm_r), 0.0]
    assert res["n"] == 3
    assert mpjpe[1] > 5 and mpjpe[2] > 100  # the cases are not trivial
    assert res["mpjpe"] == pytest.approx(np.mean(mpjpe), abs=0.02)
    assert res["mpve"] == pytest.approx(np.mean(mpve), abs=0.02)
    assert res["pa_mpjpe"] == pytest.approx(np.mean(pa), abs=0.02)
    row = format_table([res]).splitlines()[3].split()
    assert row[-4:] == [f"{np.mean(mpve):.1f}", f"{np.mean(mpjpe):.1f}", f"{np.mean(pa):.1f}", "3"]
    # had GT been posed with the neutral body for everyone, sample 1 would count 0
    assert np.mean(mpjpe) - np.mean([0.0, 0.0, mpjpe[2]]) > 1.0


def test_mesh_h36m14_on_smplx_by_hand(tmp_path):
    """SMPL-X topology, a regressor protocol (joints = regressor @ vertices), no keypoint requirement."""
    idx = np.linspace(0, NUM_VERTICES["smplx"] - 1, 17).astype(int)
    reg = np.zeros((17, NUM_VERTICES["smplx"]))
    reg[np.arange(17), idx] = 1.0  # joint j = vertex idx[j]
    ck = checkpoint(tmp_path, "mesh", "smplx", "h36m-14", {"rotate_frames": [2]})
    res = evaluate(ck, dataset="tiny", dataset_obj=Tiny(MESH_SPECS, "smplx"), batch_size=2, regressor=reg,
                   progress=False, device="cpu")
    vn, _ = rest("smplx", "neutral")
    j14 = list(H36M_TO_J14)

    def case(v_pred, v_gt):
        jp, jg = v_pred[idx] - v_pred[idx[0]], v_gt[idx] - v_gt[idx[0]]
        return (err_mm(jp[j14], jg[j14]), err_mm(v_pred - v_pred[idx[0]], v_gt - v_gt[idx[0]]),
                err_mm(umeyama_np(jp[j14], jg[j14]), jg[j14]))

    cases = [case(vn, vn), case(vn, rest("smplx", "male")[0]),
             case((vn - rest("smplx", "neutral")[1][0]) @ RZ.T, vn), case(vn, rest("smplx", "female")[0])]
    mpjpe, mpve, pa = (np.mean([c[i] for c in cases]) for i in range(3))
    assert res["n"] == 4  # the sample without keypoints counts here; the one without a body does not
    assert res["mpjpe"] == pytest.approx(mpjpe, abs=0.02)
    assert res["mpve"] == pytest.approx(mpve, abs=0.02)
    assert res["pa_mpjpe"] == pytest.approx(pa, abs=0.02)
    assert cases[2][2] == pytest.approx(0.0, abs=1e-4) and cases[2][0] > 100


def path_metric(tmp_path, n_rows=20):
    """A (6890, 6890) .npy geodesic matrix whose first rows are |i - j| cm (a path graph); rows past
    ``n_rows`` are never read by these cases."""
    v = NUM_VERTICES["smpl"]
    d = np.lib.format.open_memmap(tmp_path / "geo.npy", mode="w+", dtype=np.float32, shape=(v, v))
    d[:n_rows] = 0.01 * np.abs(np.arange(n_rows)[:, None] - np.arange(v)[None, :])
    d.flush()
    del d
    return tmp_path / "geo.npy"


CONTACT_SPECS = [{"contact": (0, 10)}, {"contact": (0, 10)}, {"contact": None}, {"contact": (0, 4)},
                 {"contact": (0, 0)}]
PRED = [(0, 5), (0, 20), (0, 7), (0, 4), (0, 5)]


@pytest.mark.parametrize("protocol", ["deco", "bstro"])
def test_contact_per_sample_and_per_batch_by_hand(tmp_path, protocol):
    ck = checkpoint(tmp_path, "contact", "smpl", protocol, {"pred": PRED})
    res = evaluate(ck, dataset="tiny", dataset_obj=Tiny(CONTACT_SPECS, "smpl"), batch_size=2,
                   geodesic_matrix=str(path_metric(tmp_path)), progress=False, device="cpu")
    # s0: GT 0-9, pred 0-4: P 1, R 1/2, F1 2/3; FP 0, FN (1+2+3+4+5)/10 cm
    # s1: GT 0-9, pred 0-19: P 1/2, R 1, F1 2/3; FP (1+...+10)/20 cm, FN 0
    # s2: no contact label: not counted.  s3: GT = pred = 0-3: 1, 1, 1; 0, 0
    # s4: no GT, pred 0-4: DECO P 0, R 1, F1 0; BSTRO 0, 0, 0. FP 0 (every vertex is a GT column),
    #     FN = mean over all 6890 vertices of the distance to the nearest of 0-4: sum_{k=1}^{6885} k / 6890 cm
    r4 = 1.0 if protocol == "deco" else 0.0
    fn4 = 6885 * 6886 / 2 / 6890
    per = {"precision": [1, 0.5, 1, 0], "recall": [0.5, 1, 1, r4], "f1": [2 / 3, 2 / 3, 1, 0],
           "geo_fp_cm": [0, 5.5 / 2, 0, 0], "geo_fn_cm": [1.5, 0, 0, fn4]}
    batches = [[0, 1], [2], [3]]  # batches of 2 samples: (s0, s1), (s2, s3) with s2 dropped, (s4)
    assert res["n"] == 4
    for k, v in per.items():
        assert res[k] == pytest.approx(np.mean(v), abs=1e-4), k  # per sample
        assert res[f"{k}_batch_mean"] == pytest.approx(np.mean([np.mean([v[i] for i in b]) for b in batches]),
                                                       abs=1e-4), k  # mean of per-batch means
    assert res["f1"] == pytest.approx(7 / 12) and res["f1_batch_mean"] == pytest.approx(5 / 9)
    table = format_table([res])
    assert table.splitlines()[3].split()[-6:-3] == [f"{np.mean(per['precision']):.3f}",
                                                    f"{np.mean(per['recall']):.3f}", "0.583"]
    assert "mean over samples, per sample" in table and "_batch_mean" in table


def test_auto_geodesic_reads_the_smpl_matrix_of_the_body_model_folder(tmp_path, monkeypatch):
    """``geodesic: auto`` (the contact recipes' default): the SMPL matrix when the body-model folder holds
    ``smpl_neutral_geodesic_dist.npy`` (same numbers as passing it), else exact geodesics; the result and
    the table say which."""
    from trumans_vision.train.eval import resolve_geodesic

    monkeypatch.delenv("TRUMANS_VISION_BODY_MODELS", raising=False)
    folder = tmp_path / "models"
    (folder / "smpl").mkdir(parents=True)
    matrix = path_metric(tmp_path)
    matrix.rename(folder / "smpl" / "smpl_neutral_geodesic_dist.npy")
    found = folder / "smpl" / "smpl_neutral_geodesic_dist.npy"
    assert resolve_geodesic("auto", "smpl", None, folder) == ("matrix", found)
    assert resolve_geodesic("auto", "smplx", None, folder) == ("exact", None)   # an SMPL matrix only
    assert resolve_geodesic("auto", "smpl", None, tmp_path / "elsewhere") == ("exact", None)
    assert resolve_geodesic("auto", "smpl", "given.npy", None) == ("matrix", "given.npy")
    assert resolve_geodesic(None, "smpl", None, folder) == ("edges", None)
    monkeypatch.setenv("TRUMANS_VISION_BODY_MODELS", str(folder))
    assert resolve_geodesic("auto", "smpl", None, None) == ("matrix", found)
    monkeypatch.delenv("TRUMANS_VISION_BODY_MODELS")

    ck = checkpoint(tmp_path, "contact", "smpl", "deco", {"pred": PRED})
    auto = evaluate(ck, dataset="tiny", dataset_obj=Tiny(CONTACT_SPECS, "smpl"), batch_size=2, geodesic="auto",
                    model_path=folder, progress=False, device="cpu")
    given = evaluate(ck, dataset="tiny", dataset_obj=Tiny(CONTACT_SPECS, "smpl"), batch_size=2,
                     geodesic_matrix=str(found), progress=False, device="cpu")
    assert auto["geodesic"] == "matrix" and auto["geodesic_source"] == str(found)
    assert auto["geo_fn_cm"] == given["geo_fn_cm"] and auto["geo_fp_cm"] == given["geo_fp_cm"]
    note = next(line for line in format_table([auto]).splitlines() if line.startswith("geodesic = "))
    assert note.endswith(f"; from {found}")
    exact = evaluate(ck, dataset="tiny", dataset_obj=Tiny(CONTACT_SPECS, "smpl"), batch_size=2, geodesic="auto",
                     progress=False, device="cpu")                    # the mannequins' folder has no matrix
    assert exact["geodesic"] == "exact" and exact["geodesic_source"].startswith("the smpl mesh of ")
    assert "geodesic = exact surface geodesics" in format_table([exact])

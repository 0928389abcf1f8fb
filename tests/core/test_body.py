"""Mannequin body models and BodyModel: counts, posing, shape, symmetry, determinism, resolution order."""

from __future__ import annotations

import contextlib
import io
import shutil

import numpy as np
import pytest
import smplx
import torch

from trumans_vision.body import (
    BodyModel,
    MannequinWarning,
    _geometry,
    body_part_vertices,
    flip_map,
    joint_flip_map,
    mannequin_dir,
    write_mannequins,
)
from trumans_vision.body import mannequin as mq
from trumans_vision.body import model as model_mod
from trumans_vision.body._mesh import check_closed
from trumans_vision.body._sdf import body_sdf
from trumans_vision.io import safe_load_pickle


@pytest.fixture(scope="session")
def mq_root():
    """The user-cache mannequins (generated on first use; read-only here)."""
    torch.set_num_threads(1)
    return mannequin_dir()


@pytest.fixture()
def cache_env(mq_root, tmp_path, monkeypatch):
    """A private cache already holding the mannequins (so mannequin_dir() does not regenerate)."""
    folder = tmp_path / "cache" / mq_root.name
    shutil.copytree(mq_root, folder)
    monkeypatch.setenv("TRUMANS_VISION_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv(model_mod.ENV_VAR, raising=False)
    return folder


def _create(root, model_type, **kw):
    with contextlib.redirect_stdout(io.StringIO()):
        return smplx.create(str(root), model_type=model_type, **kw).requires_grad_(False)


def _load(root, model_type, gender="neutral"):
    path = root / model_type / mq.model_filename(model_type, gender)
    if model_type == "smplx":
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    return safe_load_pickle(path, encoding="latin1")


@pytest.mark.parametrize("model_type,nv,nf,nj", [("smplx", 10475, 20908, 55), ("smpl", 6890, 13776, 24)])
def test_smplx_create_counts(mq_root, model_type, nv, nf, nj):
    for gender in ("neutral", "male", "female"):
        d = _load(mq_root, model_type, gender)
        assert d["v_template"].shape == (nv, 3) and d["f"].shape == (nf, 3)
        assert d["J_regressor"].shape == (nj, nv) and d["weights"].shape == (nv, nj)
        assert d["kintree_table"][0, 0] == 2 ** 32 - 1
        assert d["v_template"].dtype == np.float32
    m = _create(mq_root, model_type, use_pca=False)
    out = m(return_verts=True)
    assert tuple(out.vertices.shape) == (1, nv, 3)
    assert out.joints[:, :nj].shape == (1, nj, 3)
    expected = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
    assert m.parents[:22].tolist() == expected
    # 1.70 m tall, soles at y = -0.93, pelvis joint at the origin
    y = out.vertices[0, :, 1]
    assert abs(float(y.max() - y.min()) - 1.70) < 0.005
    assert torch.allclose(out.joints[0, 0], torch.zeros(3), atol=1e-6)


@pytest.mark.parametrize("model_type", ["smplx", "smpl"])
def test_left_elbow_moves_hand_not_feet(mq_root, model_type):
    m = _create(mq_root, model_type, use_pca=False)
    rest = m().vertices[0]
    body_pose = torch.zeros(1, m.NUM_BODY_JOINTS * 3)
    body_pose[0, 17 * 3 + 1] = -1.0  # joint 18 = left_elbow, 1 rad about y
    posed = m(body_pose=body_pose).vertices[0]
    move = (posed - rest).norm(dim=1)
    parts = body_part_vertices(model_type, model_path=mq_root)
    assert move[parts["left_hand"]].min() > 0.15  # the whole hand swings by > 15 cm
    assert move[parts["right_hand"]].max() < 1e-6
    feet = np.concatenate([parts["left_foot"], parts["right_foot"]])
    assert move[feet].max() < 1e-6


@pytest.mark.parametrize("model_type", ["smplx", "smpl"])
def test_betas_change_height_and_girth(mq_root, model_type):
    m = _create(mq_root, model_type)
    heights, widths = [], []
    for b in np.linspace(-2, 2, 5):
        betas = torch.zeros(1, 10)
        betas[0, 0] = float(b)
        y = m(betas=betas).vertices[0, :, 1]
        heights.append(float(y.max() - y.min()))
        betas = torch.zeros(1, 10)
        betas[0, 1] = float(b)
        v = m(betas=betas).vertices[0]
        waist = (v[:, 1] - 0.1).abs() < 0.02
        widths.append(float(v[waist, 0].max() - v[waist, 0].min()))
    assert np.all(np.diff(heights) > 0.05)  # > 5 cm per unit of beta 0
    assert np.all(np.diff(widths) > 0.01)
    assert abs(heights[2] - 1.70) < 0.005


@pytest.mark.parametrize("model_type", ["smplx", "smpl"])
def test_flip_map_mirrors_exactly(mq_root, model_type):
    fm = flip_map(model_type, model_path=mq_root)
    n = mq.COUNTS[model_type][0]
    assert fm.shape == (n,) and fm.dtype == np.int64
    assert np.array_equal(fm[fm], np.arange(n))
    v = _load(mq_root, model_type)["v_template"]
    assert np.array_equal(v[fm] * np.array([-1, 1, 1], np.float32), v)
    jf = joint_flip_map(model_type)
    names = mq.sk.joint_names(model_type)
    assert np.array_equal(jf[jf], np.arange(len(names)))
    assert names[jf[names.index("left_elbow")]] == "right_elbow" and jf[0] == 0
    # the skinning is mirror-symmetric too
    w = _load(mq_root, model_type)["weights"]
    np.testing.assert_allclose(w[fm][:, jf], w, atol=1e-6)


def test_generation_is_deterministic(mq_root):
    _geometry._CACHE.pop("smpl", None)
    first = mq.generate("smpl", "female")
    _geometry._CACHE.pop("smpl")
    second = mq.generate("smpl", "female")
    assert first.keys() == second.keys()
    for k in first:
        assert np.array_equal(np.asarray(first[k]), np.asarray(second[k])), k
    # and byte-identical to the cached file written by another process
    assert mq._pkl_bytes(second) == (mq_root / "smpl" / "SMPL_FEMALE.pkl").read_bytes()


def test_cache_key_hashes_every_generator_module():
    """The cache folder is named after a hash of GENERATOR_SOURCES: every body module the generator
    imports (transitively) must be in it, or a change there would reuse files made by other code."""
    import ast
    from pathlib import Path

    here = Path(mq.__file__).parent
    seen, todo = set(), ["mannequin.py"]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        for n in ast.walk(ast.parse((here / name).read_text())):
            if isinstance(n, ast.ImportFrom) and n.level == 1:
                mods = [a.name for a in n.names] if n.module is None else [n.module.split(".")[0]]
                todo += [f"{m}.py" for m in mods if (here / f"{m}.py").is_file()]
    generator = seen - {"model.py", "shared.py"}  # posing code imported lazily by helpers, not by generate()
    assert {"_geometry.py", "_surface.py", "_rig.py", "_sdf.py", "_shape.py", "_mesh.py", "skeleton.py"} <= generator
    assert generator <= set(mq.GENERATOR_SOURCES), sorted(generator - set(mq.GENERATOR_SOURCES))


def test_meshes_are_closed(mq_root):
    d = _load(mq_root, "smpl")
    ok, chi = check_closed(d["f"].astype(np.int64))
    assert ok and chi == 2 and len(np.unique(d["f"])) == 6890
    d = _load(mq_root, "smplx")
    f = d["f"].astype(np.int64)
    body, eyes = f[:18732], f[18732:]
    assert check_closed(body) == (True, 2) and len(np.unique(body)) == 9368
    assert check_closed(eyes[:1088]) == (True, 2) and check_closed(eyes[1088:]) == (True, 2)
    unused = np.setdiff1d(np.arange(10475), np.unique(f))
    assert np.array_equal(unused, np.arange(10460, 10475))
    assert (body_sdf(d["v_template"][unused]) < -0.01).all()  # inside the head
    assert (d["v_template"][unused, 1] > 0.6).all()
    assert (d["lmk_faces_idx"] < len(f)).all() and (d["dynamic_lmk_faces_idx"] < len(f)).all()
    np.testing.assert_allclose(d["lmk_bary_coords"].sum(1), 1.0, atol=1e-5)


@pytest.mark.parametrize("model_type", ["smplx", "smpl"])
def test_vertex_ids_sit_at_body_places(mq_root, model_type):
    from smplx.vertex_ids import vertex_ids

    ids = vertex_ids["smplx" if model_type == "smplx" else "smplh"]
    v = _load(mq_root, model_type)["v_template"]
    p = {k: v[i] for k, i in ids.items()}
    assert abs(p["nose"][0]) < 0.005 and p["nose"][2] > 0.11 and 0.62 < p["nose"][1] < 0.68
    assert p["leye"][0] > 0.02 and p["reye"][0] < -0.02 and p["leye"][2] > 0.09
    assert p["lear"][0] > 0.085 and p["rear"][0] < -0.085
    for f in ("thumb", "index", "middle", "ring", "pinky"):
        assert p["l" + f][0] > 0.75 and p["r" + f][0] < -0.75
    assert p["lindex"][0] > 0.85 and p["lthumb"][2] > 0.07
    for s in ("L", "R"):
        assert p[s + "BigToe"][2] > 0.13 and p[s + "SmallToe"][2] > 0.1 and p[s + "Heel"][2] < -0.07
        assert p[s + "Heel"][1] < -0.9
    assert abs(p["LBigToe"][0]) < abs(p["LSmallToe"][0])


def test_smpl_and_smplx_share_the_body(mq_root):
    gen = torch.Generator().manual_seed(0)
    pose = (torch.rand(1, 63, generator=gen) - 0.5) * 0.6
    betas = (torch.rand(1, 10, generator=gen) - 0.5) * 2
    vx = _create(mq_root, "smplx", use_pca=False)(body_pose=pose, betas=betas).vertices[0]
    vs = _create(mq_root, "smpl")(body_pose=torch.cat([pose, torch.zeros(1, 6)], 1), betas=betas).vertices[0]
    rx, rs = _load(mq_root, "smplx")["v_template"], _load(mq_root, "smpl")["v_template"]
    from scipy.spatial import cKDTree

    _, nn = cKDTree(rx[:9368]).query(rs)
    d = (vs - vx[nn]).norm(dim=1)
    assert float(d.median()) < 0.01 and float(d.max()) < 0.05


def test_body_parts(mq_root):
    parts = body_part_vertices("smplx", model_path=mq_root)
    v = _load(mq_root, "smplx")["v_template"]
    fm = flip_map("smplx", model_path=mq_root)
    for name in ("head", "left_hand", "right_hand", "left_foot_sole", "right_foot_sole", "buttocks",
                 "left_thigh", "right_thigh", "torso", "left_arm", "right_arm"):
        assert len(parts[name]) > 20, name
    for left in ("hand", "foot_sole", "thigh", "arm"):
        assert np.array_equal(np.sort(fm[parts[f"left_{left}"]]), parts[f"right_{left}"])
    assert (v[parts["left_foot_sole"], 1] < -0.9).all() and (v[parts["left_foot_sole"], 0] > 0).all()
    assert (v[parts["head"], 1] > 0.5).all() and (v[parts["left_hand"], 0] > 0.6).all()
    b = v[parts["buttocks"]]
    assert (b[:, 2] < 0).all() and (b[:, 1] < 0.05).all() and (b[:, 1] > -0.3).all()


def test_body_model_forward_and_checks(cache_env, monkeypatch):
    monkeypatch.setattr(model_mod, "_ANNOUNCED", False)
    monkeypatch.delenv(model_mod._ANNOUNCED_ENV, raising=False)
    with pytest.warns(MannequinWarning, match="mannequin"):
        bm = BodyModel("smplx")
    assert bm.is_mannequin and bm.num_vertices == 10475 and bm.source == "mannequin"
    assert bm.faces.shape == (20908, 3) and bm.faces.dtype == torch.int64
    assert bm.parents.shape == (55,) and bm.parents[0] == -1
    pose = torch.zeros(2, 63)
    pose[1, 17 * 3 + 1] = -1.0
    out = bm({"body_pose": pose, "body_model": "smplx", "gender": "neutral"})
    assert out.vertices.shape == (2, 10475, 3) and out.joints.shape == (2, 55, 3)
    full = bm({k: torch.zeros(2, n) for k, n in bm._widths().items()})
    assert torch.equal(full.vertices[0], out.vertices[0])
    rj = bm.rest_joints()
    assert rj.shape == (1, 55, 3)
    torch.testing.assert_close(rj[0], out.joints[0], atol=1e-6, rtol=0)
    betas = torch.zeros(2, 10)
    betas[1, 0] = 1.0
    rj = bm.rest_joints(betas)
    assert rj[1, 15, 1] > rj[0, 15, 1] + 0.01  # taller: the head joint rises
    with pytest.raises(ValueError, match=r"^betas: expected shape \(B, 10\), got \(2, 16\)$"):
        bm({"betas": torch.zeros(2, 16)})
    with pytest.raises(ValueError, match=r"^body_pose: expected shape \(3, 63\) or \(1, 63\), got \(2, 63\)$"):
        bm({"betas": torch.zeros(3, 10), "body_pose": pose})
    one = bm({"betas": betas[1:], "body_pose": pose})  # one shape for the whole batch
    assert one.vertices.shape == (2, 10475, 3)
    torch.testing.assert_close(one.vertices[1], bm({"betas": betas[1:], "body_pose": pose[1:]}).vertices[0])
    with pytest.raises(ValueError, match="unknown key"):
        bm({"left_hand": torch.zeros(1, 3)})
    with pytest.raises(ValueError, match="body_model"):
        bm({"body_model": "smpl"})
    with warnings_none():
        bm2 = BodyModel("smpl")  # announced once per process only
    out = bm2({"betas": torch.zeros(3, 10)})
    assert out.vertices.shape == (3, 6890, 3) and out.joints.shape == (3, 24, 3)


@contextlib.contextmanager
def warnings_none():
    import warnings

    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        yield
    assert not [w for w in rec if issubclass(w.category, MannequinWarning)]


def test_resolution_order(cache_env, mq_root, tmp_path, monkeypatch):
    explicit = tmp_path / "explicit"
    env = tmp_path / "env"
    shutil.copytree(mq_root / "smpl", explicit / "smpl")
    shutil.copytree(mq_root / "smpl", env)
    monkeypatch.setenv(model_mod.ENV_VAR, str(env))
    path, source = model_mod.resolve_model_file("smpl", "neutral", explicit)
    assert source == "model_path" and path == explicit / "smpl" / "SMPL_NEUTRAL.pkl"
    path, source = model_mod.resolve_model_file("smpl", "male")
    assert source == "env" and path == env / "SMPL_MALE.pkl"
    bm = BodyModel("smpl", model_path=explicit / "smpl" / "SMPL_NEUTRAL.pkl")
    assert bm.source == "model_path" and bm.is_mannequin  # the file itself says it is a mannequin
    monkeypatch.delenv(model_mod.ENV_VAR)
    path, source = model_mod.resolve_model_file("smplx", "female")
    assert source == "mannequin" and path == cache_env / "smplx" / "SMPLX_FEMALE.npz"
    with pytest.raises(FileNotFoundError) as e:
        BodyModel("smplx", model_path=tmp_path / "nowhere")
    assert "nowhere" in str(e.value) and "\n" not in str(e.value)
    monkeypatch.setenv(model_mod.ENV_VAR, str(tmp_path / "empty_env"))
    (tmp_path / "empty_env").mkdir()
    with pytest.raises(FileNotFoundError, match="TRUMANS_VISION_BODY_MODELS.*SMPLX_NEUTRAL.npz"):
        BodyModel("smplx")


def test_cli_models(cache_env, tmp_path, capsys):
    from trumans_vision.cli import main

    assert main(["models", "mannequin", "--out", str(tmp_path / "out")]) == 0
    text = capsys.readouterr().out
    paths = write_mannequins(tmp_path / "again", use_cache=True)
    assert paths["smplx/male"].read_bytes() == (tmp_path / "out" / "smplx" / "SMPLX_MALE.npz").read_bytes()
    assert "10475" in text and "20908" in text and "6890" in text and "13776" in text
    assert (tmp_path / "out" / "smpl" / "SMPL_FEMALE.pkl").is_file()
    assert main(["models"]) == 0
    assert str(cache_env) in capsys.readouterr().out


def test_shared_skeleton_and_gradients(cache_env):
    bx, bs = BodyModel("smplx"), BodyModel("smpl")
    betas = torch.linspace(-1, 1, 10)[None]
    torch.testing.assert_close(bx.rest_joints(betas)[:, :22], bs.rest_joints(betas)[:, :22], atol=2e-3, rtol=0)
    pose = torch.full((1, 63), 0.1, requires_grad=True)
    out = bx({"body_pose": pose})
    out.joints[0, 20].sum().backward()  # the left wrist depends on the left arm chain only
    g = pose.grad.reshape(21, 3).norm(dim=1)
    chain = [2, 5, 8, 12, 15, 17]  # body_pose rows of spine1, spine2, spine3, left_collar, shoulder, elbow
    assert (g[chain] > 0).all() and g[[0, 3, 6, 9, 10, 11]].abs().max() == 0


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_body_model_on_cuda(cache_env):
    cpu, gpu = BodyModel("smplx"), BodyModel("smplx", device="cuda")
    pose = torch.randn(4, 63, generator=torch.Generator().manual_seed(1)) * 0.3
    out = gpu({"body_pose": pose})  # inputs on the CPU are moved to the model's device
    assert out.vertices.device.type == "cuda" and gpu.faces.device.type == "cuda"
    torch.testing.assert_close(out.vertices.cpu(), cpu({"body_pose": pose}).vertices, atol=1e-4, rtol=0)

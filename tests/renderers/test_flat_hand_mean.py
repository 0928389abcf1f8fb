"""--flat-hand-mean false: the rendered hands are the hands smplx poses with flat_hand_mean=False.

The reference is independent of the job: the release's arrays as the synthesiser wrote them, posed by
``smplx.create(..., flat_hand_mean=False)`` directly, moved into a camera placed next to the right
hand, and ray cast in float64 numpy against every body triangle (Moller-Trumbore). The synthetic hand
poses are zero, so flat and relaxed-mean hands differ by the whole mean hand pose.
"""

import contextlib
import io
import json
import warnings

import numpy as np
import pytest
import torch

from trumans_vision.cli import main

H = W = 96
F = 260.0


def _pose_smplx(arrays, frame, flat_hand_mean):
    import smplx

    from trumans_vision.body import resolve_model_file

    path, _ = resolve_model_file("smplx", "male")
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        m = smplx.create(str(path), model_type="smplx", gender="male", use_pca=False, ext="npz",
                         flat_hand_mean=flat_hand_mean, num_betas=10, num_expression_coeffs=10)
    a = {k: torch.as_tensor(np.asarray(arrays[k][frame : frame + 1], np.float32))
         for k in ("human_orient", "human_pose", "human_transl", "left_hand_pose", "right_hand_pose")}
    with torch.no_grad():
        out = m(global_orient=a["human_orient"], body_pose=a["human_pose"], transl=a["human_transl"],
                left_hand_pose=a["left_hand_pose"], right_hand_pose=a["right_hand_pose"],
                betas=torch.zeros(1, 10), expression=torch.zeros(1, 10), jaw_pose=torch.zeros(1, 3),
                return_verts=True)
    return out.vertices[0].numpy().astype(np.float64), m.faces.astype(np.int64)


def _look_at(eye, target):
    """OpenCV world_to_cam (4, 4) at ``eye`` looking at ``target`` (world y up)."""
    z = (target - eye) / np.linalg.norm(target - eye)
    y = np.array([0.0, -1.0, 0.0]) - z * -z[1]
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z])
    T[:3, 3] = -T[:3, :3] @ eye
    return T


def _ray_cast(verts_cam, faces, K, h, w, chunk=256):
    """float64 depth (H, W) along z (0 = miss) and hit face (H, W) (-1 = miss), all triangles."""
    v = verts_cam
    ids = np.flatnonzero((v[faces][:, :, 2] > 0.01).all(1))  # faces wholly in front (the view is close)
    uv = (v @ K.T)[:, :2] / v[:, 2:3]
    lo, hi = uv[faces[ids]].min(1), uv[faces[ids]].max(1)
    ids = ids[(hi[:, 0] >= 0) & (lo[:, 0] <= w) & (hi[:, 1] >= 0) & (lo[:, 1] <= h)]
    f = faces[ids]
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    e1, e2 = b - a, c - a
    Kinv = np.linalg.inv(K)
    uu, vv = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    rays = np.stack([uu, vv, np.ones_like(uu)], -1).reshape(-1, 3) @ Kinv.T  # d_z = 1: t is the depth
    depth = np.zeros(len(rays))
    face = np.full(len(rays), -1)
    for s in range(0, len(rays), chunk):
        d = rays[s : s + chunk, None, :]
        p = np.cross(d, e2[None])
        det = (p * e1[None]).sum(-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            bu = (-a[None] * p).sum(-1) * inv
            q = np.cross(-a, e1)[None]
            bv = (d * q).sum(-1) * inv
            t = (e2[None] * q).sum(-1) * inv
        ok = (np.abs(det) > 1e-15) & (bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (t > 0.01)
        t = np.where(ok, t, np.inf)
        j = t.argmin(1)
        tt = t[np.arange(len(j)), j]
        hit = np.isfinite(tt)
        depth[s : s + chunk][hit] = tt[hit]
        face[s : s + chunk][hit] = ids[j[hit]]
    return depth.reshape(h, w), face.reshape(h, w)


@pytest.fixture(scope="module")
def rendered(trumans_synth, tmp_path_factory):
    from trumans_vision.body import body_part_vertices

    arrays = trumans_synth.arrays
    seg = trumans_synth.segments[1]  # the table segment; its local frame 0 is the rendered one
    frame = int(seg["start"])
    verts, faces = _pose_smplx(arrays, frame, flat_hand_mean=False)
    hand = body_part_vertices("smplx")["right_hand"]
    centre = verts[hand].mean(0)
    pelvis_dir = centre - verts.mean(0)
    pelvis_dir[1] = 0.0
    eye = centre + 0.38 * pelvis_dir / np.linalg.norm(pelvis_dir) + np.array([0.0, 0.12, 0.0])
    T = _look_at(eye, centre)
    K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1.0]])
    tmp = tmp_path_factory.mktemp("flat_hand")
    cam = tmp / "hand.npz"
    np.savez(cam, K=K, world_to_cam=T, image_size=np.array([H, W]))
    out = tmp / "out"
    code = main(["render", str(trumans_synth.root), str(out), "--views", f"file:{cam}", "--modalities", "rgb,depth,seg",
                 "--no-contact", "--segments", seg["name"], "--every", "40", "--flat-hand-mean", "false", "--quiet"])
    assert code == 0
    return {"out": out, "seg": seg, "frame": frame, "T": T, "K": K, "verts": verts, "faces": faces, "hand": hand,
            "arrays": arrays}


def test_rendered_hand_depth_equals_an_independent_ray_cast(rendered):
    from trumans_vision.loaders import TrumansFrames

    r = rendered
    v_cam = r["verts"] @ r["T"][:3, :3].T + r["T"][:3, 3]
    depth, face = _ray_cast(v_cam, r["faces"], r["K"], H, W)
    hand_faces = np.isin(r["faces"], r["hand"]).all(1)
    on_hand = (face >= 0) & hand_faces[np.maximum(face, 0)]
    assert on_hand.sum() > 0.25 * H * W  # the hand fills the view
    ds = TrumansFrames(r["out"], views=["file_hand"], modalities=["depth", "seg"])
    assert len(ds) == 1
    s = ds[0]
    got = s["depth"][0].numpy().astype(np.float64)
    np.testing.assert_allclose(s["world_to_cam"].numpy(), r["T"], atol=1e-6)
    human = [int(k) for k, v in json.loads(s["meta"]["instances"]).items() if v["class"] == "human"]
    assert np.isin(s["segmentation"].numpy()[on_hand], human).mean() > 0.99
    err = np.abs(got[on_hand] - depth[on_hand])
    assert np.mean(err < 1e-4) > 0.99, np.percentile(err, [50, 99, 100])
    # the check can tell the two hands apart: flat hands put the surface elsewhere on many hand pixels
    flat, _ = _pose_smplx(r["arrays"], r["frame"], flat_hand_mean=True)
    flat_depth, _ = _ray_cast(flat @ r["T"][:3, :3].T + r["T"][:3, 3], r["faces"], r["K"], H, W)
    differs = on_hand & (np.abs(flat_depth - depth) > 5e-3)
    assert differs.sum() > 0.05 * on_hand.sum()  # 10% of the hand pixels on this view
    assert np.mean(np.abs(got[differs] - depth[differs]) < 1e-4) > 0.99


def test_manifest_records_it_and_the_loader_poses_with_it(rendered):
    from trumans_vision.loaders import TrumansFrames

    r = rendered
    man = json.loads((r["out"] / "manifest.json").read_text())
    assert man["flat_hand_mean"] is False
    ds = TrumansFrames(r["out"], views=["file_hand"], modalities=["rgb"])
    assert ds.flat_hand_mean is False
    got = ds.posed_vertices(0)
    want = r["verts"] @ r["T"][:3, :3].T + r["T"][:3, 3]
    np.testing.assert_allclose(got, want, atol=2e-5)

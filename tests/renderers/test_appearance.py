"""Appearance: UV transfer onto the release meshes, body palettes and textures, room light, shading."""

import logging
import shutil

import numpy as np
import pytest
import torch

from tests.renderers.meshes import box, uv_sphere
from tests.renderers.texref import checker, uv_cube
from trumans_vision._checks import DataError
from trumans_vision.io.textured import Material, TexturedMesh, write_textured_obj
from trumans_vision.renderers import rasterize
from trumans_vision.renderers.appearance import AppearanceOptions, PartAppearance, SegmentAppearance, shade_appearance
from trumans_vision.renderers.looks import Lighting, body_palette, room_lighting, segment_rng
from trumans_vision.renderers.scene import SoupLayout
from trumans_vision.renderers.shading import shade_lambert
from trumans_vision.renderers.texture import MipTexture, TextureSet
from trumans_vision.renderers.uv_transfer import transfer_uvs


def test_transfer_uvs_finds_each_face_twin_in_any_order():
    tv, tf, tuv = uv_cube((0.0, 0.0, 0.0), 1.0)
    tm = TexturedMesh(tv, tf, tuv, (np.arange(12) // 6).astype(np.int32), [])
    # the release mesh: 8 shared corners (OBJ precision), faces shuffled, corners rotated, one face without twin
    corners, inv = np.unique(np.round(tv, 3), axis=0, return_inverse=True)
    rv = corners + 3e-7
    rng = np.random.default_rng(0)
    order = rng.permutation(12)
    rf = inv.reshape(-1)[tf][order]
    rf = np.roll(rf, 1, axis=1)
    rf = np.concatenate([rf, [[0, 1, 2]]])                         # no textured face has these corners
    rv = np.concatenate([rv, [[5.0, 5.0, 5.0]]])
    rf[-1] = [0, 1, 8]
    cuv, mat, frac = transfer_uvs(rv, rf, tm)
    assert frac == pytest.approx(12 / 13)
    want = np.roll(tuv[order], 1, axis=1)
    np.testing.assert_array_equal(cuv[:12], want)
    np.testing.assert_array_equal(mat[:12], (order // 6).astype(np.int32))
    assert np.isnan(cuv[12]).all() and mat[12] == -1
    # 2 mm off in every axis: no twin (tolerance 0.1 mm) and no coplanar face (1 mm)
    cuv2, _, frac2 = transfer_uvs(rv + 0.002, rf, tm)
    assert frac2 == 0 and np.isnan(cuv2).all()
    # shifted 1 cm within the planes of the y and z sides: those are covered by their planar UV map
    cuv3, mat3, frac3 = transfer_uvs(rv + [0.01, 0, 0], rf, tm)
    sides = np.abs(np.cross(rv[rf[:, 1]] - rv[rf[:, 0]], rv[rf[:, 2]] - rv[rf[:, 0]]))[:12].argmax(1)
    assert frac3 == pytest.approx(8 / 13) and ((mat3[:12] >= 0) == (sides != 0)).all()


def test_body_palette_is_seeded_per_segment_and_follows_the_parts():
    from trumans_vision.body.parts import body_part_vertices

    parts = body_part_vertices("smplx")
    col, rec = body_palette(segment_rng(0, "seg_a"), parts, 10475)
    col2, rec2 = body_palette(segment_rng(0, "seg_a"), parts, 10475)
    np.testing.assert_array_equal(col, col2)
    assert rec == rec2
    others = [body_palette(segment_rng(s, n), parts, 10475)[1] for s, n in ((1, "seg_a"), (0, "seg_b"), (0, "seg_c"))]
    assert all(o["top"] != rec["top"] for o in others)
    np.testing.assert_allclose(col[parts["head"]], np.broadcast_to(rec["skin"], col[parts["head"]].shape), atol=1e-4)
    np.testing.assert_allclose(col[parts["left_foot"]], np.broadcast_to(rec["shoes"], (len(parts["left_foot"]), 3)),
                               atol=1e-4)
    torso_only = np.setdiff1d(parts["torso"], parts["buttocks"])
    np.testing.assert_allclose(col[torso_only], np.broadcast_to(rec["top"], (len(torso_only), 3)), atol=1e-4)
    arm = col[parts["left_arm"]]
    np.testing.assert_allclose(arm, np.broadcast_to(rec["top"] if rec["long_sleeves"] else rec["skin"], arm.shape),
                               atol=1e-4)


def test_room_lighting_is_seeded_and_comes_from_above():
    a, b = room_lighting(segment_rng(0, "s")), room_lighting(segment_rng(0, "s"))
    assert a.record() == b.record()
    for s in range(20):
        li = room_lighting(segment_rng(s, "s"))
        assert 1 <= len(li.directions) <= 2 and 0.3 <= li.ambient <= 0.45
        np.testing.assert_allclose(np.linalg.norm(li.directions, axis=1), 1.0, atol=1e-9)
        assert (li.directions[:, 1] >= np.sin(np.radians(35)) - 1e-9).all()


def _soup():
    v1, f1 = box((0.0, 0.0, 3.0), (1.0, 0.6, 0.8))
    v2, f2 = uv_sphere(10, 0.4, (0.7, 0.2, 2.5))
    v = torch.cat([v1, v2])
    f = torch.cat([f1, f2 + len(v1)])
    return v, f


def _flat_app(colors: np.ndarray, lighting=None) -> SegmentAppearance:
    nf = len(colors)
    part = PartAppearance(np.full((nf, 3, 2), np.nan, np.float32), np.full(nf, -1, np.int32), colors.astype(np.float32))
    empty = PartAppearance(np.zeros((0, 3, 2), np.float32), np.zeros(0, np.int32), np.zeros((0, 3), np.float32))
    return SegmentAppearance(TextureSet.pack([]), part, [], empty, lighting)


def _scene_only(v, f) -> SoupLayout:
    """The layout of a soup that is all scene (no objects, no body faces)."""
    return SoupLayout.build((len(v), len(f)), [], (), 0)


def test_flat_headlight_appearance_equals_shade_lambert():
    v, f = _soup()
    K = torch.tensor([[80.0, 0, 40], [0, 80.0, 30], [0, 0, 1]])
    frags = rasterize(v, f, K, (60, 80))
    cols = np.random.default_rng(0).uniform(0, 1, (len(f), 3)).astype(np.float32)
    want = shade_lambert(frags, v, f, face_colors=torch.from_numpy(cols))
    got = shade_appearance(frags, v, f, K, _flat_app(cols), _scene_only(v, f))
    assert torch.equal(want, got)                                          # one Lambert: shading.lambert_intensity
    from trumans_vision.renderers.shading import normal_map

    n = -normal_map(frags, v, f).permute(1, 2, 0)                           # given normals, other orientation
    assert torch.equal(shade_appearance(frags, v, f, K, _flat_app(cols), _scene_only(v, f), normals=n), got)


def test_room_light_on_a_floor_matches_hand_computed_lambert():
    # a floor (world y = 0, normal +y) seen from 2 m above looking straight down
    v = torch.tensor([[-2.0, 0, -2], [2, 0, -2], [2, 0, 2], [-2, 0, 2]])
    f = torch.tensor([[0, 2, 1], [0, 3, 2]])
    R = torch.tensor([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])              # camera z = world -y (down), y = world +z
    vc = v @ R.T + torch.tensor([0, 0, 2.0])
    K = torch.tensor([[20.0, 0, 10], [0, 20.0, 10], [0, 0, 1]])
    frags = rasterize(vc, f, K, (20, 20))
    assert bool(frags.mask.all())
    el = np.radians(60.0)
    light = Lighting(0.3, np.array([[np.cos(el), np.sin(el), 0.0]]), np.array([0.6]))
    rgb = shade_appearance(frags, vc, f, K, _flat_app(np.full((2, 3), 0.5, np.float32), light), _scene_only(vc, f), R)
    want = round(0.5 * (0.3 + 0.6 * np.sin(el)) * 255)
    assert set(rgb.unique().tolist()) == {want}
    light_below = Lighting(0.3, np.array([[0.0, -1.0, 0.0]]), np.array([0.6]))   # one-sided: no light from below
    rgb2 = shade_appearance(frags, vc, f, K, _flat_app(np.full((2, 3), 0.5, np.float32), light_below),
                            _scene_only(vc, f), R)
    assert set(rgb2.unique().tolist()) == {round(0.5 * 0.3 * 255)}


def test_room_light_on_a_grazing_wall_lights_its_visible_side():
    """A wall near the edge of a wide view, tilted so that its visible side's normal has n_z > 0: turned
    towards the camera along the view ray (as the normal maps), not by the sign of n_z, it is lit by a
    light on its visible side and dark (ambient only) for a light behind it."""
    from trumans_vision.renderers.shading import normal_map

    a = np.radians(10.0)
    zs, ys = (0.3, 3.0), (-1.0, 1.0)
    v = torch.tensor([[1.0 + z * np.tan(a), y, z] for z in zs for y in ys], dtype=torch.float32)
    f = torch.tensor([[0, 1, 3], [0, 3, 2]])
    K = torch.tensor([[10.0, 0, 20], [0, 10.0, 20], [0, 0, 1]])
    frags = rasterize(v, f, K, (40, 40))
    hit = frags.mask
    assert int(hit.sum()) > 100
    visible = torch.tensor([-np.cos(a), 0.0, np.sin(a)], dtype=torch.float32)   # n . p < 0 on the whole wall
    n = normal_map(frags, v, f).permute(1, 2, 0)[hit]
    assert float((n - visible).abs().max()) < 1e-5 and float(visible[2]) > 0.1
    R = torch.eye(3)
    front = Lighting(0.3, np.array([[-1.0, 0.0, 0.0]]), np.array([0.6]))           # on the visible side
    back = Lighting(0.3, np.array([[1.0, 0.0, 0.0]]), np.array([0.6]))
    lit = shade_appearance(frags, v, f, K, _flat_app(np.full((2, 3), 0.5, np.float32), front), _scene_only(v, f), R)
    dark = shade_appearance(frags, v, f, K, _flat_app(np.full((2, 3), 0.5, np.float32), back), _scene_only(v, f), R)
    want = 0.5 * (0.3 + 0.6 * np.cos(a)) * 255
    assert np.abs(lit.permute(1, 2, 0)[hit].numpy() - want).max() <= 0.5 + 1e-3
    assert set(dark.permute(1, 2, 0)[hit].unique().tolist()) == {round(0.5 * 0.3 * 255)}
    assert (lit.permute(1, 2, 0)[~hit] == 0).all()


@pytest.fixture(scope="module")
def segment_scene(trumans_synth):
    from trumans_vision.body import BodyModel
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.scene import load_segment_scene

    rel = TrumansRelease(trumans_synth.root)
    seg = rel.segments[0]
    bm = BodyModel("smplx", gender="male")
    frames = np.arange(seg.start, seg.stop, 10)
    return load_segment_scene(rel, seg, frames, bm.faces.numpy(), contact=False), bm


def _licensed_like_folder(tmp_path, bm, faces_ok=True):
    """A body-model folder with the mannequin file, a UV layout and one texture (the documented convention)."""
    d = tmp_path / "models" / "smplx"
    d.mkdir(parents=True)
    shutil.copy(bm.model_file, d / bm.model_file.name)
    v = bm.smplx.v_template.numpy()
    f = bm.faces.numpy().astype(np.int64)
    ang = np.arctan2(v[:, 0], v[:, 2]) / (2 * np.pi) + 0.5                # cylindrical UVs
    uv = np.stack([ang, (v[:, 1] - v[:, 1].min()) / np.ptp(v[:, 1])], 1).astype(np.float32)
    if not faces_ok:
        f = f[:, [0, 2, 1]]
    mesh = TexturedMesh(v.astype(np.float32), f, uv[f], np.zeros(len(f), np.int32),
                        [Material("skin", np.ones(3, np.float32))])
    write_textured_obj(d / "smplx_uv.obj", mesh)
    (d / "textures").mkdir()
    import cv2

    cv2.imwrite(str(d / "textures" / "a.png"), checker(4, 8, a=(0, 0, 255), b=(0, 255, 0)))   # BGR: red / green
    return d


def test_body_texture_from_the_model_folder(segment_scene, tmp_path, caplog):
    from trumans_vision.body import BodyModel

    sc, bm = segment_scene
    d = _licensed_like_folder(tmp_path, bm)
    bm2 = BodyModel("smplx", gender="male", model_path=d / bm.model_file.name)
    app = SegmentAppearance.build(AppearanceOptions(body="texture"), sc, bm2)
    assert app.record()["body"] == {"look": "texture", "texture": "a.png"}
    assert (app.body.material == 0).all() and not np.isnan(app.body.corner_uv).any()
    # every rendered body pixel is a shade of the texture's red or green (bilinear blends of the two)
    body_v = bm2.smplx.v_template.numpy().astype(np.float32)
    vc = torch.from_numpy(body_v - body_v.mean(0) + [0, 0, 2.5]) * torch.tensor([1.0, -1.0, 1.0])
    f = bm2.faces.to(torch.int64)
    K = torch.tensor([[200.0, 0, 50], [0, 200.0, 80], [0, 0, 1]])
    frags = rasterize(vc, f, K, (160, 100))
    albedo = shade_albedo_of(app, frags, vc, f, K)
    hit = frags.mask
    assert int(hit.sum()) > 2000
    assert float(albedo[hit][:, 2].max()) < 1e-6                             # no blue anywhere
    assert float(albedo[hit][:, 0].max()) > 0.99 and float(albedo[hit][:, 1].max()) > 0.99
    bad = _licensed_like_folder(tmp_path / "bad", bm, faces_ok=False)
    bm3 = BodyModel("smplx", gender="male", model_path=bad / bm.model_file.name)
    with pytest.raises(DataError, match="smplx_uv.obj"):
        SegmentAppearance.build(AppearanceOptions(body="texture"), sc, bm3)
    with caplog.at_level(logging.WARNING):
        app = SegmentAppearance.build(AppearanceOptions(body="texture"), sc, bm)     # mannequin folder: none
    assert app.record()["body"]["look"] == "palette" and "smplx_uv.obj" in caplog.text


def shade_albedo_of(app, frags, vc, f, K):
    from trumans_vision.renderers.texture import shade_albedo

    return shade_albedo(frags, torch.from_numpy(app.body.corner_uv), torch.from_numpy(app.body.material),
                        torch.from_numpy(app.body.color), app.textures, vertices_cam=vc, faces=f, K=K)


def test_segment_appearance_textures_scene_and_objects(segment_scene, trumans_synth, tmp_path, caplog):
    from trumans_vision.synthetic.textures import write_synth_textures

    sc, bm = segment_scene
    out = tmp_path / "tex"
    write_synth_textures(trumans_synth.root, out)
    app = SegmentAppearance.build(AppearanceOptions(out, body="palette", lighting="room", seed=3), sc, bm)
    rec = app.record()
    assert rec["textured"][f"Scene_mesh/{sc.scene}.obj"] == 1.0
    assert all(v == 1.0 for v in rec["textured"].values()) and len(rec["textured"]) == 1 + len(sc.objects)
    assert {"skin", "top", "bottom", "shoes"} <= set(rec["body"]) and "lighting" in rec
    assert (app.scene.material >= 0).mean() > 0.5                            # floor + walls textured
    cuv, mat, col = app.face_arrays(sc.layout(0), torch.device("cpu"))
    assert len(sc.layout(0).objects) == len(sc.objects)                     # every object present
    assert len(mat) == len(sc.scene_faces) + sum(len(o.faces) for o in sc.objects) + len(sc.body_faces)
    # a missing twin keeps flat colours and is listed
    (out / "Scene_mesh" / f"{sc.scene}.glb").unlink()
    app2 = SegmentAppearance.build(AppearanceOptions(out), sc, bm)
    assert app2.record()["untextured"] == [f"Scene_mesh/{sc.scene}.obj"]
    assert (app2.scene.material == -1).all()
    np.testing.assert_array_equal(app2.scene.color, sc.scene_face_colors)
    with pytest.raises(FileNotFoundError, match="nowhere"):
        AppearanceOptions(tmp_path / "nowhere")
    with pytest.raises(ValueError, match="body"):
        AppearanceOptions(body="shiny")
    assert AppearanceOptions().is_default and not AppearanceOptions(lighting="room").is_default
    assert MipTexture  # re-exported helpers stay importable


def test_transfer_uvs_across_the_other_quad_diagonal():
    # textured: a unit quad on z = 0 split along 1-3, planar UVs = 2 * (x, y); release: split along 0-2
    tv = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    tf = np.array([[0, 1, 3], [1, 2, 3]])
    tm = TexturedMesh(tv, tf, (2 * tv[tf][..., :2]).astype(np.float32), np.array([4, 4], np.int32), [])
    rf = np.array([[0, 1, 2], [0, 2, 3], [0, 1, 2]])
    rv = tv.copy()
    cuv, mat, frac = transfer_uvs(rv, rf[:2], tm)
    assert frac == 1.0 and (mat == 4).all()
    np.testing.assert_allclose(cuv, 2 * rv[rf[:2]][..., :2], atol=1e-6)
    # a face off the plane (2 mm) or outside every textured face is not covered
    off = rv + [0, 0, 0.002]
    cuv2, mat2, frac2 = transfer_uvs(off, rf[:2], tm)
    assert frac2 == 0 and (mat2 == -1).all() and np.isnan(cuv2).all()
    far = rv + [3.0, 0, 0]
    assert transfer_uvs(far, rf[:2], tm)[2] == 0

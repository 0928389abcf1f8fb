"""Textured mesh reader: a glTF written by trimesh and a hand-written OBJ + MTL give the same pixels."""

import cv2
import numpy as np
import pytest
import torch

from tests.renderers.texref import bilinear_repeat, checker, ray_cast_bary
from trumans_vision._checks import DataError
from trumans_vision.io.textured import (
    Material,
    TexturedMesh,
    read_textured_mesh,
    write_textured_gltf,
    write_textured_obj,
)
from trumans_vision.renderers import rasterize
from trumans_vision.renderers.texture import MipTexture, shade_albedo

K = np.array([[64.0, 0.0, 32.0], [0.0, 64.0, 32.0], [0.0, 0.0, 1.0]])
TEX = checker(8, 4, corner=(255, 0, 0))
# a y-up world quad (x right, y up) facing +z, and a flat blue triangle beside it (second material)
QUAD_V = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0], [1.2, -1, 0], [1.8, -1, 0], [1.5, 0, 0]], float)
QUAD_UV = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)


def _obj_text(tmp_path, zup=False):
    (tmp_path / "checker.png").write_bytes(cv2.imencode(".png", TEX[:, :, ::-1])[1].tobytes())
    (tmp_path / "m.mtl").write_text("newmtl tex\nKd 0.8 0.8 0.8\nmap_Kd checker.png\n\nnewmtl blue\nKd 0 0 1\n")
    v = QUAD_V @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]).T if zup else QUAD_V   # y-up -> Blender z-up
    lines = ["mtllib m.mtl"] + [f"v {a} {b} {c}" for a, b, c in v]
    lines += [f"vt {a} {b}" for a, b in QUAD_UV]
    lines += ["usemtl tex", "f 1/1 2/2 3/3 4/4", "usemtl blue", "f -3 -2 -1"]    # a quad (fan) and a triangle
    p = tmp_path / ("z.obj" if zup else "m.obj")
    p.write_text("\n".join(lines) + "\n")
    return p


def _gltf_by_trimesh(tmp_path):
    import trimesh
    from PIL import Image

    mat = trimesh.visual.material.PBRMaterial(baseColorTexture=Image.fromarray(TEX), baseColorFactor=[255] * 4)
    quad = trimesh.Trimesh(QUAD_V[:4], [[0, 1, 2], [0, 2, 3]], process=False,
                           visual=trimesh.visual.TextureVisuals(uv=QUAD_UV, material=mat))
    blue = trimesh.Trimesh(QUAD_V[4:], [[0, 1, 2]], process=False,
                           visual=trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(
                               baseColorFactor=[0, 0, 255, 255])))
    scene = trimesh.Scene()
    scene.add_geometry(quad, geom_name="quad")
    scene.add_geometry(blue, geom_name="blue", transform=np.eye(4))
    p = tmp_path / "m.glb"
    p.write_bytes(scene.export(file_type="glb"))
    return p


def _render(m: TexturedMesh):
    # camera at z = +2 looking down -z (world y up -> camera y down)
    w2c = np.diag([1.0, -1.0, -1.0])
    vc = (m.vertices.astype(np.float64) @ w2c.T + [0, 0, 2.0]).astype(np.float32)
    frags = rasterize(torch.from_numpy(vc), torch.from_numpy(m.faces), torch.from_numpy(K.astype(np.float32)), (64, 64))
    texs = [MipTexture.from_image(mt.texture) if mt.texture is not None else None for mt in m.materials]
    cols = np.stack([m.materials[i].color if i >= 0 else np.ones(3) for i in m.face_material]).astype(np.float32)
    alb = shade_albedo(frags, torch.from_numpy(m.corner_uv), torch.from_numpy(m.face_material.astype(np.int64)),
                       torch.from_numpy(cols), texs, vertices_cam=torch.from_numpy(vc), faces=torch.from_numpy(m.faces),
                       K=torch.from_numpy(K))
    return alb.numpy(), frags.face_id.numpy(), vc


def test_gltf_and_obj_mtl_give_the_same_pixels(tmp_path):
    g = read_textured_mesh(_gltf_by_trimesh(tmp_path))
    o = read_textured_mesh(_obj_text(tmp_path))
    assert len(o.faces) == 3 and o.face_material.tolist() == [0, 0, 1]
    assert [m.name for m in o.materials] == ["tex", "blue"]
    np.testing.assert_array_equal(o.materials[0].color, 1.0)      # Kd is ignored under map_Kd
    np.testing.assert_array_equal(o.materials[1].color, [0, 0, 1])
    assert np.isnan(o.corner_uv[2]).all()
    ga, gf, gv = _render(g)
    oa, of, ov = _render(o)
    np.testing.assert_array_equal(ga, oa)
    assert (oa[4, 4] == [1, 0, 0]).all() and (oa[4, 12] == [0, 0, 0]).all() and (oa[12, 12] == [1, 1, 1]).all()
    np.testing.assert_array_equal(oa[of == 2], np.broadcast_to([0.0, 0.0, 1.0], oa[of == 2].shape))
    # against the independent reference on the quad
    face, bary, _ = ray_cast_bary(ov, o.faces, K, 64, 64)
    ok = (face == of) & (face >= 0) & (face < 2)
    ref = bilinear_repeat(TEX, (bary[..., None] * np.nan_to_num(o.corner_uv)[face.clip(0)]).sum(-2))
    assert ok.sum() > 1500
    assert np.abs(oa - ref)[ok].max() < 2e-5


def test_blender_z_up_obj_maps_to_y_up(tmp_path):
    o = read_textured_mesh(_obj_text(tmp_path))
    z = read_textured_mesh(_obj_text(tmp_path, zup=True), up="z")
    np.testing.assert_allclose(z.vertices, o.vertices, atol=1e-6)
    np.testing.assert_array_equal(_render(z)[0], _render(o)[0])
    as_is = read_textured_mesh(_obj_text(tmp_path, zup=True))       # the wrong reading: the quad lies flat
    assert np.ptp(as_is.vertices[:4, 1]) == 0 and np.ptp(o.vertices[:4, 2]) == 0


def test_our_writers_round_trip(tmp_path):
    o = read_textured_mesh(_obj_text(tmp_path))
    write_textured_obj(tmp_path / "out" / "w.obj", o)
    write_textured_gltf(tmp_path / "out" / "w.glb", o)
    a = _render(o)[0]
    np.testing.assert_array_equal(_render(read_textured_mesh(tmp_path / "out" / "w.obj"))[0], a)
    np.testing.assert_array_equal(_render(read_textured_mesh(tmp_path / "out" / "w.glb"))[0], a)


def test_bad_files_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.glb"):
        read_textured_mesh(tmp_path / "nope.glb")
    p = _obj_text(tmp_path)
    (tmp_path / "checker.png").unlink()
    with pytest.raises(DataError, match="m.mtl.*checker.png"):
        read_textured_mesh(p)
    bad = tmp_path / "b.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl missing\nf 1 2 3\n")
    with pytest.raises(DataError, match=r"b.obj:4: material 'missing'"):
        read_textured_mesh(bad)
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/5 2/1 3/1\nvt 0 0\n")
    with pytest.raises(DataError, match="b.obj"):
        read_textured_mesh(bad)
    (tmp_path / "c.glb").write_bytes(b"not a gltf")
    with pytest.raises(DataError, match="c.glb"):
        read_textured_mesh(tmp_path / "c.glb")
    with pytest.raises(ValueError, match="up"):
        read_textured_mesh(p, up="x")
    m = TexturedMesh(np.zeros((3, 3), np.float32), np.array([[0, 1, 2]]), np.zeros((1, 3, 2), np.float32),
                     np.array([-1], np.int32), [Material("a", np.ones(3, np.float32))])
    assert write_textured_obj(tmp_path / "d.obj", m).is_file()

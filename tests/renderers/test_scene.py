"""renderers.scene: the soup layout (scene, present objects, body) is the order of every per-frame array the
job builds: geometry, the device soup of the frame renderer, the appearance's face arrays, contact pieces."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def scene_with_absences(trumans_synth):
    """Segment 0 (three objects) with objects 0 and 1 absent in some frames (the synthetic release keeps
    every object in every frame, which would hide a wrong order)."""
    from trumans_vision.body import BodyModel
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.scene import load_segment_scene

    rel = TrumansRelease(trumans_synth.root)
    seg = rel.segments[0]
    frames = np.arange(seg.start, seg.stop, 5, dtype=np.int64)
    bm = BodyModel("smplx", gender="male")
    sc = load_segment_scene(rel, seg, frames, bm.faces.numpy(), contact=True)
    assert len(sc.objects) == 3
    for i, every in ((0, 3), (1, 2)):
        pres = np.array(sc.objects[i].present, bool)
        pres[::every] = False
        sc.objects[i].present = pres
    with torch.no_grad():
        body = bm({k: torch.from_numpy(v) for k, v in rel.body_params(frames).items()}).vertices
    return sc, body


def test_layout_is_the_order_of_geometry(scene_with_absences):
    from trumans_vision.renderers.scene import HUMAN_ID, SCENE_ID

    sc, body = scene_with_absences
    seen = set()
    for k in range(len(sc.frames)):
        lay = sc.layout(k)
        present = [i for i, o in enumerate(sc.objects) if o.present[k]]
        assert lay.objects == tuple(present) and sc.layout(k) is lay
        seen.add(lay.objects)
        geo = sc.geometry(k, body[k].numpy())
        # independent: the parts' vertices posed here, their faces shifted by the running vertex count
        parts = [(sc.scene_vertices, sc.scene_faces, SCENE_ID)]
        for i in present:
            o, T = sc.objects[i], sc.objects[i].poses[k]
            parts.append((o.vertices @ T[:3, :3].T + T[:3, 3], o.faces, o.instance))
        parts.append((body[k].numpy(), sc.body_faces, HUMAN_ID))
        nv = nf = 0
        for p, (v, f, inst) in enumerate(parts):
            assert lay.vertex_starts[p] == nv and lay.face_starts[p] == nf
            np.testing.assert_array_equal(geo.vertices[nv:nv + len(v)], v.astype(np.float32))
            rows = lay.faces_of(p if p < len(parts) - 1 else -1)
            assert (rows.start, rows.stop) == (nf, nf + len(f))
            np.testing.assert_array_equal(geo.faces[rows], f + nv)
            assert (geo.face_instance[rows] == inst).all()
            nv, nf = nv + len(v), nf + len(f)
        assert len(geo.vertices) == nv and lay.num_faces == nf == len(geo.faces)
        assert geo.body == slice(lay.body_start, nv)
        pieces, poses = sc.contact_pieces(k)
        assert pieces[len(sc.pieces):] == [sc.objects[i].piece for i in present]
        assert all(p is None for p in poses[:len(sc.pieces)])
    assert len(seen) >= 3                                                   # several presence patterns


def test_frame_renderer_and_appearance_follow_the_layout(scene_with_absences):
    from trumans_vision.renderers.appearance import AppearanceOptions, SegmentAppearance
    from trumans_vision.renderers.frames import SegmentRenderer

    sc, body = scene_with_absences
    renderer = SegmentRenderer(sc, {}, (), "unused")
    app = SegmentAppearance.build(AppearanceOptions(), sc, None)           # flat: the soup's own colours
    for k in range(len(sc.frames)):
        geo = sc.geometry(k, body[k].numpy())
        lay = sc.layout(k)
        faces, inst, cols = renderer._soup(lay)
        assert torch.equal(faces, torch.from_numpy(geo.faces))
        assert torch.equal(inst, torch.from_numpy(geo.face_instance))
        assert torch.equal(cols, torch.from_numpy(geo.face_colors))
        assert torch.equal(renderer._vertices(lay, k, body[k]), torch.from_numpy(geo.vertices))
        cuv, mat, col = app.face_arrays(app.frame(sc, k).layout, torch.device("cpu"))
        assert torch.equal(col, torch.from_numpy(geo.face_colors)) and len(mat) == len(cuv) == lay.num_faces

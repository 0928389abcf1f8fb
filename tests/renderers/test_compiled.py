"""The opt-in compiled path (``torch.compile``) against the eager path, which stays the reference.

* the compiled rasterizer gives the eager fragments bit for bit (depth, face id, barycentrics) on the
  eager tests' hard cases (shared edges through pixel centres, ties, near-plane and guard-band clipping,
  a camera inside a room, culling, tiny distant faces), batched views and the job's own views, and it
  does not recompile for other triangle counts;
* the compiled shading kernels of one view equal the eager shading of the same fragments within 1/255
  (flat Lambert, textured + palette + room light, head light), segmentation identical, normals to 1e-5;
* the compiled job on the synthetic release: depth, segmentation, contact and every array byte-identical
  to the eager job (so within 1e-6 m and on all pixels), RGB JPEGs within 2/255 decoded (a 1/255 input
  difference re-quantised by JPEG), normal EXRs (float16) within one float16 step.

Compiling is slow (tens of seconds per kernel at the first use; inductor caches the result on disk, see
renderers/compiling.py), so the tests share module fixtures. They skip, with the reason, where
``torch.compile`` does not work; the fallback itself is tested without a compiler in a subprocess.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.renderers.meshes import box, grid_plane, uv_sphere

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

K64 = torch.tensor([[60.0, 0.0, 32.0], [0.0, 60.0, 24.0], [0.0, 0.0, 1.0]])
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def compiler():
    from trumans_vision.renderers import compiling

    torch.set_num_threads(1)
    if not compiling.available("cpu"):
        pytest.skip(f"torch.compile does not work here ({compiling.disabled_reason()})")


@pytest.fixture(scope="module")
def body():
    from trumans_vision.body import BodyModel

    return BodyModel("smplx", gender="male")


def _same(a, b) -> bool:
    return torch.equal(a.depth, b.depth) and torch.equal(a.face_id, b.face_id) and torch.equal(a.bary, b.bary)


def _scenes():
    """(name, vertices, faces, K, size, keywords) of the eager rasterizer tests' hard cases."""
    g = np.random.default_rng(7)
    out = []
    v, f = uv_sphere(24, 0.5, (0.0, 0.0, 2.0))
    out.append(("closed sphere", v, f, K64, (48, 64), {}))
    out.append(("sphere culled", v, f, K64, (48, 64), {"cull_backfaces": True}))
    v, f = grid_plane(8, 6, -32 / 60, 32 / 60, -24 / 60, 24 / 60, 1.0)    # edges through pixel centres
    out.append(("grid on pixel centres", v, f, K64, (48, 64), {}))
    v, f = box((0.0, 0.0, 0.0), (5.0, 3.0, 5.0))
    out.append(("inside a room", v, f, K64, (48, 64), {}))
    out.append(("floor through the near plane", torch.tensor([[-2.0, 0.5, -1.0], [2.0, 0.5, -1.0], [0.0, 0.5, 6.0]]),
                torch.tensor([[0, 1, 2]]), K64, (48, 64), {"near": 0.05}))
    out.append(("20 km ground, guard band", torch.tensor([[-1e4, 0.4, -1e4], [1e4, 0.4, -1e4], [0.0, 0.4, 1e4]]),
                torch.tensor([[0, 1, 2]]), K64, (48, 64), {}))
    n = 40
    centers = g.uniform([-1.2, -0.9, -0.3], [1.2, 0.9, 3.0], size=(n, 1, 3))
    v = torch.from_numpy((centers + g.normal(0, 0.5, size=(n, 3, 3))).reshape(-1, 3).astype(np.float32))
    out.append(("random overlapping", v, torch.arange(3 * n).reshape(n, 3), K64, (48, 64), {"near": 0.05}))
    twin = torch.cat([v[:30], v[:30]])                                     # exact depth ties: smaller id wins
    out.append(("exact ties", twin, torch.arange(60).reshape(20, 3), K64, (48, 64), {}))
    v, f = uv_sphere(16, 0.4, (0.01, -0.02, 400.0))                        # sub-pixel faces 400 m away
    far = torch.tensor([[2400.0, 0.0, 32.0], [0.0, 2400.0, 24.0], [0.0, 0.0, 1.0]])
    out.append(("distant small faces", v, f, far, (48, 64), {}))
    big = torch.tensor([[1000.0, 0.0, 320.0], [0.0, 1000.0, 240.0], [0.0, 0.0, 1.0]])
    v, f = uv_sphere(40, 0.6, (0.1, 0.0, 1.5))
    vb, fb = box((0.0, 0.0, 1.0), (6.0, 4.0, 6.0))
    out.append(("sphere in a room, 640x480", torch.cat([v, vb]), torch.cat([f, fb + len(v)]), big, (480, 640), {}))
    return out


def test_rasterizer_bit_identical_to_eager(compiler):
    from trumans_vision.renderers import rasterize

    for name, v, f, K, size, kw in _scenes():
        eager = rasterize(v, f, K, size, **kw)
        comp = rasterize(v, f, K, size, compiled=True, **kw)
        assert eager.mask.any() or name == "sphere culled", name
        assert _same(eager, comp), name


def test_batched_views_and_out_buffers(compiler):
    from trumans_vision.renderers import Fragments, rasterize

    v, f = uv_sphere(12, 0.5, (0.0, 0.0, 2.0))
    vb = torch.stack([v, v + torch.tensor([0.3, 0.1, 0.5]), v * 0.7 + torch.tensor([0.0, 0.0, 1.0])])
    Kb = torch.stack([K64, K64 * torch.tensor([[1.2], [1.2], [1.0]]), K64]).double()   # float64 K as eager
    comp = rasterize(vb, f, Kb, (48, 64), compiled=True)
    out = Fragments(torch.zeros(3, 48, 64), torch.zeros(3, 48, 64, dtype=torch.int64), torch.zeros(3, 48, 64, 3))
    assert rasterize(vb, f, Kb, (48, 64), out=out, compiled=True) is out
    for i in range(3):
        eager = rasterize(vb[i], f, Kb[i], (48, 64))
        assert _same(eager, Fragments(comp.depth[i], comp.face_id[i], comp.bary[i]))
        assert _same(eager, Fragments(out.depth[i], out.face_id[i], out.bary[i]))


def _job_views(trumans_synth, body, scale=0.5, views="follow,ego,orbit:2", frames=3):
    """(name, v_cam, faces, K, size, instance ids, face colours) of job frames of segment 0."""
    from trumans_vision.cameras import cameras_for_views
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.scene import load_segment_scene

    rel = TrumansRelease(trumans_synth.root)
    seg = rel.segments[0]
    fr = np.linspace(seg.start, seg.stop - 1, frames).round().astype(np.int64)
    cams = cameras_for_views(rel, seg, views, body_model=body)
    sc = load_segment_scene(rel, seg, fr, body.faces.numpy(), contact=False)
    with torch.no_grad():
        verts = body({k: torch.from_numpy(x) for k, x in rel.body_params(fr).items()}).vertices.numpy()
    out = []
    for k in range(len(fr)):
        geo = sc.geometry(k, verts[k])
        for name, c in cams.items():
            T = torch.from_numpy(np.asarray(c.world_to_cam)[fr[k] - seg.start].astype(np.float32))
            K = torch.from_numpy(np.asarray(c.K, np.float32)) * torch.tensor([[scale], [scale], [1.0]])
            size = tuple(int(round(x * scale)) for x in c.image_size)
            v = torch.from_numpy(geo.vertices.astype(np.float32)) @ T[:3, :3].T + T[:3, 3]
            out.append((name, v, torch.from_numpy(geo.faces), K, size, torch.from_numpy(geo.face_instance),
                        torch.from_numpy(geo.face_colors), T[:3, :3], sc, k))
    return out


def test_job_views_bit_identical_and_no_recompile(compiler, trumans_synth, body):
    from torch._dynamo.utils import counters

    from trumans_vision.renderers import rasterize

    views = _job_views(trumans_synth, body)
    rasterize(views[0][1], views[0][2], views[0][3], views[0][4], compiled=True)     # compiled by now
    graphs = counters["stats"]["unique_graphs"]
    for name, v, f, K, size, *_ in views:
        assert _same(rasterize(v, f, K, size), rasterize(v, f, K, size, compiled=True)), name
    # every view of a frame in one batched call
    n = len({x[0] for x in views})
    batch = views[:n]
    comp = rasterize(torch.stack([x[1] for x in batch]), batch[0][2], torch.stack([x[3] for x in batch]),
                     batch[0][4], compiled=True)
    for i, x in enumerate(batch):
        eager = rasterize(x[1], x[2], x[3], x[4])
        assert torch.equal(eager.face_id, comp.face_id[i]) and torch.equal(eager.bary, comp.bary[i])
    # other triangle counts, other views and other batch sizes reuse the compiled kernels
    assert counters["stats"]["unique_graphs"] == graphs


def test_shading_kernels_equal_eager_within_one_step(compiler, trumans_synth, body):
    from trumans_vision.renderers import rasterize
    from trumans_vision.renderers._shading_compiled import flat_view
    from trumans_vision.renderers.shading import normal_map, pixel_normals, segmentation_image, shade_lambert

    for name, v, f, K, size, inst, cols, *_ in _job_views(trumans_synth, body, frames=2):
        fr = rasterize(v, f, K, size)
        n = pixel_normals(fr, v, f)
        rgb = shade_lambert(fr, v, f, face_colors=cols, normals=n).permute(1, 2, 0)
        seg = segmentation_image(inst, fr)
        nmap = normal_map(fr, v, f, normals=n).permute(1, 2, 0)
        c_rgb, c_seg, c_n = flat_view(fr, v, f, cols, inst)
        assert (rgb.int() - c_rgb.int()).abs().max() <= 1, name
        assert torch.equal(seg, c_seg), name
        assert (nmap - c_n).abs().max() <= 1e-5, name


@pytest.mark.parametrize("lighting", ["room", "headlight"])
def test_textured_kernel_equals_eager_within_one_step(compiler, trumans_synth, body, tmp_path, lighting):
    from trumans_vision.renderers import rasterize
    from trumans_vision.renderers.appearance import AppearanceOptions, SegmentAppearance
    from trumans_vision.synthetic.textures import write_synth_textures

    write_synth_textures(trumans_synth.root, tmp_path / "tex")
    views = [x for x in _job_views(trumans_synth, body, views="ego,orbit:2", frames=2)]
    sc = views[0][8]
    app = SegmentAppearance.build(AppearanceOptions(tmp_path / "tex", body="palette", lighting=lighting), sc, body)
    textured = 0
    for name, v, f, K, size, _, _, R, sc, k in views:
        fr = rasterize(v, f, K, size)
        look = app.frame(sc, k)
        eager = look.shade(fr, v, f, K, R)
        comp = look.shade(fr, v, f, K, R, compiled=True)
        assert comp.shape == eager.shape and comp.dtype == torch.uint8
        assert (eager.int() - comp.int()).abs().max() <= 1, name
        textured += int((eager != 0).any(0).sum())
    assert textured > 1000


# ------------------------------------------------------------------------------------------- the job
RUN = {"views": "follow,ego,orbit:1", "modalities": ("rgb", "depth", "seg", "normal"), "every": 20, "scale": 0.25,
       "progress": False}


@pytest.fixture(scope="module")
def jobs(compiler, trumans_synth, tmp_path_factory, body):
    from trumans_vision.renderers.job import render_release

    root = tmp_path_factory.mktemp("compiled_job")
    seg = [s["name"] for s in trumans_synth.segments[:2]]
    render_release(trumans_synth.root, root / "eager", segments=seg, body_model=body, **RUN)
    render_release(trumans_synth.root, root / "compiled", segments=seg, body_model=body, compile=True, **RUN)
    return root / "eager", root / "compiled"


def test_compiled_job_equals_eager_within_tolerances(jobs):
    import cv2

    from trumans_vision.io import read_exr

    eager, comp = jobs
    files = sorted(str(p.relative_to(eager)) for p in eager.rglob("*") if p.is_file() and p.name != ".manifest.lock")
    assert files == sorted(str(p.relative_to(comp)) for p in comp.rglob("*")
                           if p.is_file() and p.name != ".manifest.lock")
    kinds = {"depth": 0, "seg": 0, "rgb": 0, "normal": 0, "arrays": 0}
    for rel in files:
        a, b = eager / rel, comp / rel
        kind = Path(rel).parent.name
        kinds[kind] = kinds.get(kind, 0) + 1
        if kind == "rgb":
            x, y = cv2.imread(str(a)).astype(int), cv2.imread(str(b)).astype(int)
            assert np.abs(x - y).max() <= 2, rel
        elif kind == "normal":
            assert np.abs(read_exr(a).astype(np.float64) - read_exr(b)).max() <= 2.0 ** -10, rel
        elif kind == "depth":
            assert np.array_equal(read_exr(a), read_exr(b)), rel
        elif rel.endswith("manifest.json"):
            continue                                                     # the output folder's path differs
        else:
            assert a.read_bytes() == b.read_bytes(), rel                 # seg PNG, contact / body / cameras
    assert all(kinds[k] > 0 for k in ("depth", "seg", "rgb", "normal", "arrays")), kinds


# ------------------------------------------------------------------------------------------ fallback
def test_without_a_compiler_the_job_runs_eager_with_one_warning(trumans_synth, tmp_path, body):
    """A C++ compiler that does not exist: ``render --compile`` warns once and writes the eager bytes."""
    from trumans_vision.renderers.job import render_release

    seg = trumans_synth.segments[0]["name"]
    kw = {"views": "follow,ego", "modalities": ("rgb", "depth", "seg"), "every": 20, "scale": 0.25}
    render_release(trumans_synth.root, tmp_path / "eager", segments=[seg], body_model=body, progress=False, **kw)
    env = dict(os.environ, CXX=str(tmp_path / "no-such-c++"), TORCHINDUCTOR_CACHE_DIR=str(tmp_path / "inductor"),
               PYTHONWARNINGS="ignore")
    cmd = [sys.executable, "-m", "trumans_vision", "render", str(trumans_synth.root), str(tmp_path / "fallback"),
           "--views", kw["views"], "--modalities", ",".join(kw["modalities"]), "--every", "20", "--scale", "0.25",
           "--segments", seg, "--quiet", "--threads", "1", "--compile"]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    notices = [ln for ln in res.stderr.splitlines() if "torch.compile is not available" in ln]
    assert len(notices) == 1 and "rendering with the eager path" in notices[0], res.stderr[-2000:]
    a, b = tmp_path / "eager" / seg, tmp_path / "fallback" / seg
    files = sorted(str(p.relative_to(a)) for p in a.rglob("*") if p.is_file() and p.suffix != ".exr")
    assert files and files == sorted(str(p.relative_to(b)) for p in b.rglob("*") if p.is_file() and p.suffix != ".exr")
    assert all((a / f).read_bytes() == (b / f).read_bytes() for f in files)
    from trumans_vision.io import read_exr

    exr = sorted(a.rglob("*.exr"))
    assert exr and all(np.array_equal(read_exr(p), read_exr(b / p.relative_to(a))) for p in exr)

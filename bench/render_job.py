"""Regeneration-job benchmark: the whole job against its two kernels and against the peer floor, old vs new.

1. Job vs kernels vs peers (issue 12), on ONE segment of the synthetic release (``trumans-vision synth``)
   at 648x484, views follow + ego, modalities rgb + depth + seg, contact on:
   * job ms/frame: ``render_release`` wall time / frames (per-segment setup, video decode, posing,
     rasterization, shading, contact, encoding and fsync included; process start, imports and the body
     model's construction excluded by a one-frame warm-up run on another segment), each run in a fresh
     subprocess; with ``--baseline
     REV`` the same job with the code of git revision REV (a temporary worktree + venv), runs interleaved
     old, new, old, new; frames/s before and after;
   * on the same frames, in this process: our rasterizer ms per view (:func:`rasterize` of the frame's
     soup), our contact ms per frame (the job's signed distances), the peer floor = moderngl/EGL
     rasterization (depth + face id + barycentrics read back) x views + Open3D
     ``RaycastingScene.compute_signed_distance`` of the body vertices against the same triangles
     (scene prebuilt per segment), medians over the frames, calls interleaved;
   * ratios job / (views x raster + contact) (target <= 1.5) and job / peer floor (target <= 2.5).
2. ``--contact-only``: signed distances ours vs Open3D on the synthetic scene and a denser one.
3. ``--loader``: ``TrumansFrames`` throughput vs plain OpenCV / OpenImageIO reads of the same files.
4. ``--texturing``: texturing cost per view (``bench/texture_cost.py``): ego + 2 orbit views through
   ``frames.SegmentRenderer.render``, textured scene + body palette + room light vs flat Lambert, as a ratio.
5. ``--compile``: the same job with ``compile=True`` (torch.compile kernels, renderers/compiling.py) in its own
   subprocesses, interleaved with the eager runs; its warm-up run includes loading the compiled kernels
   (seconds per process with inductor's on-disk cache), reported separately as "warm-up", so ms/frame is
   the steady state; ``--cold-compile`` adds one compiled run with an empty cache (the full compile time).
   The kernel timings add our rasterizer compiled per view and with both views in one batched call.

    python bench/render_job.py [--frames 30] [--every 1] [--threads 2] [--baseline REV] [--device cpu] [--compile]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

_JOB = """
import json, shutil, sys, time, warnings
warnings.simplefilter("ignore")
import torch
torch.set_num_threads({threads})
try:
    from trumans_vision.renderers.job import render_release
except ImportError:
    from trumans_vision.renderers.regenerate import render_release
from trumans_vision.body import BodyModel
body = BodyModel("smplx", gender="male")
kw = dict(views="follow,ego", modalities=("rgb", "depth", "seg"), contact=True, progress=False, body_model=body)
if {device!r} != "cpu":
    kw["device"] = {device!r}
if {writers!r} is not None:
    kw["writers"] = {writers!r}
if {compile!r}:
    kw["compile"] = True
# warm-up (imports, first-call caches, compiled kernels): one frame of another segment, not timed
t = time.perf_counter()
render_release({release!r}, {out!r} + "_warm", segments=[{warm!r}], every=10 ** 6, **kw)
warm = time.perf_counter() - t
shutil.rmtree({out!r} + "_warm")
s = render_release({release!r}, {out!r}, segments=[{segment!r}], every={every}, **kw)
print(json.dumps({{"frames": s.frames, "seconds": s.seconds, "warmup": warm}}))
"""


def run_job(python: str, release: Path, out: Path, segment: str, every: int, threads: int, device: str,
            writers: int | None = None, compile: bool = False, env: dict | None = None) -> tuple[float, float]:
    """ms per frame of one job run in a fresh subprocess of ``python``, and the seconds of its warm-up run."""
    import json
    import shutil
    import subprocess

    shutil.rmtree(out, ignore_errors=True)
    from trumans_vision.release import TrumansRelease

    warm = next(s.name for s in TrumansRelease(release).segments if s.name != segment)
    code = _JOB.format(threads=threads, every=every, segment=segment, device=device, release=str(release),
                       out=str(out), writers=writers, warm=warm, compile=compile)
    res = subprocess.run([python, "-c", code], capture_output=True, text=True, env=env)
    if res.returncode:
        raise RuntimeError(f"job run with {python} failed: {res.stderr.strip().splitlines()[-1:]}")
    r = json.loads(res.stdout.strip().splitlines()[-1])
    return r["seconds"] * 1000.0 / r["frames"], r["warmup"]


def baseline_python(rev: str, where: Path) -> str:
    """A python whose ``trumans_vision`` is git revision ``rev`` of this checkout: a detached worktree in
    ``where`` with a light venv (this interpreter's packages + that worktree installed editable)."""
    import subprocess
    import sys

    repo = Path(__file__).resolve().parents[1]
    subprocess.run(["git", "-C", str(repo), "worktree", "add", "-q", "--detach", str(where), rev], check=True)
    subprocess.run([sys.executable, "-m", "venv", str(where / ".venv")], check=True)
    py = str(where / ".venv" / "bin" / "python")
    site = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "zz_base.pth").write_text(str(Path(torch.__file__).resolve().parents[1]) + "\n")  # the packages
    subprocess.run([py, "-m", "pip", "install", "-q", "--no-deps", "-e", str(where)],
                   check=True, capture_output=True)
    return py


def bench_kernels(release: Path, segment: str, every: int, repeats: int, compiled: bool = False) -> dict:
    """Median ms of our rasterizer per view, our contact per frame, moderngl per view and Open3D signed
    distances per frame, over the job's frames of ``segment`` (calls interleaved); with ``compiled`` also our
    compiled rasterizer per view (``raster_compiled``) and per view of one batched call of both views
    (``raster_batched``)."""
    import warnings

    from trumans_vision.body import BodyModel
    from trumans_vision.cameras import cameras_for_views
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers import rasterize
    from trumans_vision.renderers.scene import load_segment_scene

    warnings.simplefilter("ignore")
    rel = TrumansRelease(release)
    seg = next(s for s in rel.segments if s.name == segment)
    frames = np.arange(seg.start, seg.stop, every, dtype=np.int64)
    bm = BodyModel("smplx", gender="male")
    cams = cameras_for_views(rel, seg, "follow,ego", body_model=bm)
    sc = load_segment_scene(rel, seg, frames, bm.faces.numpy(), contact=True)
    with torch.no_grad():
        verts = bm({k: torch.from_numpy(v) for k, v in rel.body_params(frames).items()}).vertices.numpy()
    local = frames - seg.start
    peer = o3d = None
    if compiled:                # before the EGL context (triton's LLVM after Mesa's llvmpipe LLVM segfaults)
        from trumans_vision.renderers import compiling

        compiling.available()
    try:
        import importlib.util

        spec = importlib.util.spec_from_file_location("bench_raster", Path(__file__).with_name("raster.py"))
        br = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(br)
        peer = br.Peer()
    except Exception as e:  # noqa: BLE001 - the peer is optional
        print(f"moderngl/EGL peer skipped: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")
    try:
        import open3d as o3d
    except ImportError:
        print("Open3D peer skipped: pip install open3d-cpu")
    t = {"raster": [], "contact": [], "moderngl": [], "open3d": []}
    if compiled:
        t.update({"raster_compiled": [], "raster_batched": []})
    for _ in range(repeats):
        for k in range(len(frames)):
            geo = sc.geometry(k, verts[k])
            faces = torch.from_numpy(geo.faces)
            v_world = torch.from_numpy(geo.vertices.astype(np.float32))
            both = []
            for name in ("follow", "ego"):
                c = cams[name]
                T = torch.from_numpy(np.asarray(c.world_to_cam)[local[k]].astype(np.float32))
                K = torch.from_numpy(np.asarray(c.K, np.float32))
                a = time.perf_counter()
                v_cam = v_world @ T[:3, :3].T + T[:3, 3]
                rasterize(v_cam, faces, K, image_size=tuple(c.image_size))
                t["raster"].append(time.perf_counter() - a)
                if compiled:
                    a = time.perf_counter()
                    v_cam = v_world @ T[:3, :3].T + T[:3, 3]
                    rasterize(v_cam, faces, K, image_size=tuple(c.image_size), compiled=True)
                    t["raster_compiled"].append(time.perf_counter() - a)
                    both.append((T, K, tuple(c.image_size)))
                if peer is not None:
                    t["moderngl"].append(_peer_view(peer, br, geo.vertices.astype(np.float32), geo.faces,
                                                    np.asarray(c.K), T, tuple(c.image_size)))
            if compiled and len({x[2] for x in both}) == 1:
                a = time.perf_counter()
                vb = torch.stack([v_world @ T[:3, :3].T + T[:3, 3] for T, _, _ in both])
                rasterize(vb, faces, torch.stack([K for _, K, _ in both]), image_size=both[0][2], compiled=True)
                t["raster_batched"].append((time.perf_counter() - a) / len(both))
            a = time.perf_counter()
            sc.signed_distances(k, verts[k], clamp=0.1)
            t["contact"].append(time.perf_counter() - a)
            if o3d is not None:
                scene = _o3d_scene(o3d, sc, k)
                q = o3d.core.Tensor(verts[k].astype(np.float32))
                a = time.perf_counter()
                scene.compute_signed_distance(q)
                t["open3d"].append(time.perf_counter() - a)
    return {k: statistics.median(v) * 1000.0 for k, v in t.items() if v}


_O3D_CACHE: dict = {}


def _o3d_scene(o3d, sc, k):
    """Open3D raycasting scene of frame ``k``'s scene + present objects (built once per set of poses)."""
    key = tuple(tuple(np.round(o.poses[k].ravel(), 9)) if o.present[k] else None for o in sc.objects)
    if key not in _O3D_CACHE:
        vv, ff, n = [sc.scene_vertices], [sc.scene_faces], len(sc.scene_vertices)
        for o in sc.objects:
            if o.present[k]:
                T = o.poses[k]
                vv.append(o.vertices @ T[:3, :3].T + T[:3, 3])
                ff.append(o.faces + n)
                n += len(o.vertices)
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(np.concatenate(vv).astype(np.float32)),
                            o3d.core.Tensor(np.concatenate(ff).astype(np.uint32)))
        _O3D_CACHE.clear()
        _O3D_CACHE[key] = scene
    return _O3D_CACHE[key]


def _peer_view(peer, br, v_world, faces, K, w2c, size) -> float:
    """Seconds of one moderngl view: upload the frame's vertices, draw, read depth/bary + face id back."""
    ctx, (height, width) = peer.ctx, size
    key = (faces.shape, faces[:3].tobytes(), size)
    if getattr(peer, "_job_key", None) != key:
        vbo = ctx.buffer(reserve=v_world.nbytes)
        ibo = ctx.buffer(faces.astype(np.int32).tobytes())
        vao = ctx.vertex_array(peer.prog, [(vbo, "3f", "in_pos")], index_buffer=ibo, index_element_size=4)
        tex_bz = ctx.texture((width, height), 4, dtype="f4")
        tex_face = ctx.texture((width, height), 1, dtype="f4")
        depth_rb = ctx.depth_renderbuffer((width, height))
        fbo = ctx.framebuffer(color_attachments=[tex_bz, tex_face], depth_attachment=depth_rb)
        peer._job = (vbo, vao, fbo, np.empty((height, width, 4), np.float32), np.empty((height, width), np.float32))
        peer._job_key = key
        ctx.enable(ctx.DEPTH_TEST)
    vbo, vao, fbo, bz, face = peer._job
    peer.prog["proj"].write(np.ascontiguousarray(br._gl_projection(K, height, width).T).tobytes())
    a = time.perf_counter()
    peer.prog["w2c"].write(np.ascontiguousarray(w2c.numpy().T, np.float32).tobytes())
    vbo.write(v_world.tobytes())
    fbo.use()
    fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
    vao.render()
    fbo.read_into(bz, components=4, attachment=0, dtype="f4")
    fbo.read_into(face, components=1, attachment=1, dtype="f4")
    return time.perf_counter() - a


def bench_contact(release: Path, repeats: int) -> None:
    from trumans_vision.body import BodyModel
    from trumans_vision.contact.sdf import MeshPiece, signed_distances, sphere_mesh
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.scene import load_segment_scene

    rel = TrumansRelease(release)
    seg = rel.segments[0]
    frame = seg.start + seg.num_frames * 3 // 4  # late in the segment: seated / touching
    bm = BodyModel("smplx", gender="male")
    params = rel.body_params([frame])
    with torch.no_grad():
        verts = bm({k: torch.from_numpy(v) for k, v in params.items()}).vertices[0].numpy().astype(np.float64)
    sc = load_segment_scene(rel, seg, np.array([frame]), bm.faces.numpy(), contact=True)
    geo_v, geo_f = [sc.scene_vertices.astype(np.float64)], [sc.scene_faces]
    n = len(sc.scene_vertices)
    pieces, poses = list(sc.pieces), [None] * len(sc.pieces)
    for o in sc.objects:
        if o.present[0]:
            T = o.poses[0]
            geo_v.append(o.vertices @ T[:3, :3].T + T[:3, 3])
            geo_f.append(o.faces + n)
            n += len(o.vertices)
            pieces.append(o.piece)
            poses.append(T)
    pelvis = verts.mean(0)
    sv, sf = sphere_mesh(center=(pelvis[0], 0.35, pelvis[2] + 0.5), radius=0.3, subdivisions=5)
    cases = [("synthetic scene", geo_v, geo_f, pieces, poses),
             ("dense (+20480-triangle sphere)", geo_v + [sv], geo_f + [sf + n], pieces + [MeshPiece.build(sv, sf)],
              poses + [None])]
    try:
        import open3d as o3d
    except ImportError:
        o3d = None
        print("contact vs Open3D: open3d not installed (pip install open3d); Open3D timings skipped")
    for name, vv, ff, pcs, pss in cases:
        ntri = sum(len(f) for f in ff)
        fns = {"ours": (lambda pcs=pcs, pss=pss: signed_distances(verts, pcs, pss))}
        if o3d is not None:
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(o3d.core.Tensor(np.concatenate(vv).astype(np.float32)),
                                o3d.core.Tensor(np.concatenate(ff).astype(np.uint32)))  # faces already offset
            q = o3d.core.Tensor(verts.astype(np.float32))
            fns["Open3D"] = (lambda s=scene, q=q: s.compute_signed_distance(q))
        wall, cpu = _interleaved(fns, repeats)
        line = (f"contact [{name}]: {len(verts)} vertices vs {ntri} triangles in {len(pcs)} pieces: "
                f"ours {wall['ours']:.1f} ms wall / {cpu['ours']:.1f} ms CPU")
        if o3d is not None:
            theirs = fns["Open3D"]().numpy()
            err = np.abs(np.minimum(np.abs(theirs), 0.1) - np.abs(fns["ours"]())).max()
            line += (f"; Open3D {wall['Open3D']:.1f} ms wall / {cpu['Open3D']:.1f} ms CPU (ours/Open3D wall "
                     f"{wall['ours'] / wall['Open3D']:.2f}); max |unsigned| difference (clamped 0.1 m) "
                     f"{err * 1000:.3f} mm")
        print(line)


def _interleaved(fns: dict, repeats: int) -> tuple[dict, dict]:
    """Median wall and process-CPU milliseconds of each function, calls interleaved so that a busy
    machine slows all of them alike."""
    for f in fns.values():
        f()
    wall = {k: [] for k in fns}
    cpu = {k: [] for k in fns}
    for _ in range(repeats):
        for k, f in fns.items():
            t, c = time.perf_counter(), time.process_time()
            f()
            wall[k].append((time.perf_counter() - t) * 1000)
            cpu[k].append((time.process_time() - c) * 1000)
    return ({k: statistics.median(v) for k, v in wall.items()}, {k: statistics.median(v) for k, v in cpu.items()})


class _PlainReads(torch.utils.data.Dataset):
    """The same files as TrumansFrames, read with plain OpenCV / OpenImageIO calls."""

    def __init__(self, paths):
        self.paths = paths

    def __len__(self):
        return len(self.paths)

    def __getitem__(self, i):
        import cv2
        import OpenImageIO as oiio

        rgb_p, depth_p, seg_p = self.paths[i]
        rgb = cv2.cvtColor(cv2.imread(rgb_p, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        inp = oiio.ImageInput.open(depth_p)
        depth = inp.read_image(oiio.FLOAT)
        inp.close()
        seg = cv2.imread(seg_p, cv2.IMREAD_UNCHANGED)
        return torch.from_numpy(rgb), torch.from_numpy(np.asarray(depth)), torch.from_numpy(seg.astype(np.int32))


def _loader_rate(ds, passes: int) -> float:
    dl = torch.utils.data.DataLoader(ds, batch_size=4, num_workers=2, persistent_workers=True)
    for _ in dl:  # warm-up pass (worker start, page cache)
        pass
    t = time.perf_counter()
    n = 0
    for _ in range(passes):
        for b in dl:
            n += len(b[0]) if isinstance(b, (list, tuple)) else len(b["image"])
    return n / (time.perf_counter() - t)


def bench_loader(out: Path, passes: int) -> None:
    from trumans_vision.loaders.trumans_frames import TrumansFrames

    ds = TrumansFrames(out, views=("follow", "ego"), modalities=("rgb", "depth", "seg"))
    paths = []
    for seg, view, t in ds._index:
        fid = int(ds._cams[(seg, view)]["frame_ids"][t])
        paths.append(tuple(str(ds.path(seg, view, m, fid)) for m in ("rgb", "depth", "seg")))
    ours = _loader_rate(ds, passes)
    plain = _loader_rate(_PlainReads(paths), passes)
    h, w = ds[0]["image"].shape[-2:]
    print(f"loader (2 workers, {len(ds)} samples, rgb+depth+seg at {w}x{h}): TrumansFrames {ours:.1f} samples/s, "
          f"plain OpenCV/OpenImageIO reads {plain:.1f} samples/s, ratio {ours / plain:.2f} (target >= 0.85)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30, help="frames per synthetic segment")
    ap.add_argument("--every", type=int, default=1, help="render every K-th frame")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (default 1: on a shared 2-core machine 2 threads ran 4x slower)")
    ap.add_argument("--writers", type=int, default=None, help="the new job's writer threads (default: its own)")
    ap.add_argument("--device", default="cpu", help="the new job's device (the baseline runs on the CPU)")
    ap.add_argument("--baseline", default=None, help="git revision of the old code to time in the same run")
    ap.add_argument("--job-runs", type=int, default=2, help="job runs per code version (interleaved)")
    ap.add_argument("--repeats", type=int, default=2, help="passes over the frames for the kernel timings")
    ap.add_argument("--contact-only", action="store_true", help="only the contact comparison")
    ap.add_argument("--loader", action="store_true", help="also the loader throughput")
    ap.add_argument("--texturing", action="store_true", help="also the texturing cost per view")
    ap.add_argument("--passes", type=int, default=3, help="loader passes over the rendered set")
    ap.add_argument("--release", default=None, help="use this release instead of synthesising one")
    ap.add_argument("--out", default=None, help="output folder (default: a temporary folder)")
    ap.add_argument("--scene-textures", default=None,
                    help="textured twins for the texturing cost (default: generated for the synthetic release)")
    ap.add_argument("--compile", action="store_true", help="also the job and kernels with compile=True")
    ap.add_argument("--cold-compile", action="store_true",
                    help="with --compile: one more compiled run with an empty inductor cache (full compile time)")
    args = ap.parse_args()
    import sys

    torch.set_num_threads(args.threads)
    tmp = tempfile.TemporaryDirectory(prefix="bench_render_")
    base = Path(args.out) if args.out else Path(tmp.name)
    if args.release:
        release = Path(args.release)
    else:
        from trumans_vision.synthetic import synth_release

        t = time.perf_counter()
        release = base / "release"
        synth_release(release, frames=args.frames)
        print(f"synthetic release: {args.frames} frames per segment in {time.perf_counter() - t:.1f} s")
    if args.contact_only:
        bench_contact(release, 10)
        return
    from trumans_vision.release import TrumansRelease

    segment = TrumansRelease(release).segments[0].name
    pythons = {"new": sys.executable}
    cold = None
    try:
        if args.baseline:
            pythons = {"old": baseline_python(args.baseline, base / "baseline"), "new": sys.executable}
        variants = [(k, py, False) for k, py in pythons.items()]
        if args.compile:
            variants.append(("compiled", sys.executable, True))
        job = {k: [] for k, _, _ in variants}
        warm = {k: [] for k, _, _ in variants}
        if args.compile and args.cold_compile:
            import os

            env = dict(os.environ, TORCHINDUCTOR_CACHE_DIR=str(base / "inductor_cold"))
            cold = run_job(sys.executable, release, base / "job_cold", segment, args.every, args.threads, args.device,
                           args.writers, compile=True, env=env)
        for r in range(args.job_runs):
            for k, py, comp in variants:
                ms_frame, warm_s = run_job(py, release, base / f"job_{k}_{r}", segment, args.every, args.threads,
                                           args.device if k != "old" else "cpu", args.writers if k != "old" else None,
                                           compile=comp)
                job[k].append(ms_frame)
                warm[k].append(warm_s)
    finally:
        if args.baseline:
            import subprocess

            subprocess.run(["git", "-C", str(Path(__file__).resolve().parents[1]), "worktree", "remove", "--force",
                            str(base / "baseline")], capture_output=True)
    ms = {k: statistics.median(v) for k, v in job.items()}
    n = len(range(0, TrumansRelease(release).segments[0].num_frames, args.every))
    kern = bench_kernels(release, segment, args.every, args.repeats, compiled=args.compile)
    views = 2
    import os

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"segment {segment}: {n} frames, 648x484, views follow+ego, rgb+depth+seg+contact, threads={args.threads}, "
          f"load average {load:.1f} on {os.cpu_count()} CPUs")
    for k in job:
        print(f"job [{k}{' ' + args.baseline if k == 'old' else ''}]: {ms[k]:.0f} ms/frame = {1000 / ms[k]:.2f} "
              f"frames/s (runs: {', '.join(f'{x:.0f}' for x in job[k])} ms/frame; warm-up run "
              f"{statistics.median(warm[k]):.1f} s)")
    if cold is not None:
        print(f"compile time (empty inductor cache): warm-up run {cold[1]:.1f} s against "
              f"{statistics.median(warm['new']):.1f} s eager; then {cold[0]:.0f} ms/frame")
    if args.compile:
        print(f"compiled kernels from the on-disk cache: warm-up run {statistics.median(warm['compiled']):.1f} s "
              f"against {statistics.median(warm['new']):.1f} s eager")
    print(f"our rasterizer {kern['raster']:.1f} ms/view, our contact {kern['contact']:.1f} ms/frame")
    if args.compile:
        print(f"our rasterizer compiled {kern['raster_compiled']:.1f} ms/view, both views in one batched call "
              f"{kern['raster_batched']:.1f} ms/view (eager/compiled x{kern['raster'] / kern['raster_compiled']:.2f}, "
              f"batched x{kern['raster'] / kern['raster_batched']:.2f})")
    kernels = views * kern["raster"] + kern["contact"]
    print(f"job [new] / (2 x raster + contact) = {ms['new']:.0f} / {kernels:.0f} = {ms['new'] / kernels:.2f} "
          f"(target <= 1.5)" + (f"; old: {ms['old'] / kernels:.2f}" if "old" in ms else ""))
    if args.compile:
        kc = views * kern["raster_batched"] + kern["contact"]
        print(f"job [compiled] / (2 x compiled batched raster + contact) = {ms['compiled']:.0f} / {kc:.0f} = "
              f"{ms['compiled'] / kc:.2f}")
    if "moderngl" in kern and "open3d" in kern:
        floor = views * kern["moderngl"] + kern["open3d"]
        print(f"peer floor: moderngl {kern['moderngl']:.1f} ms/view x {views} + Open3D signed distance "
              f"{kern['open3d']:.1f} ms = {floor:.1f} ms/frame")
        print(f"job [new] / peer floor = {ms['new'] / floor:.2f} (target <= 2.5)"
              + (f"; old: {ms['old'] / floor:.2f}" if "old" in ms else "")
              + (f"; compiled: {ms['compiled'] / floor:.2f}" if "compiled" in ms else ""))
        if args.compile:
            print(f"rasterizer / moderngl per view: eager {kern['raster'] / kern['moderngl']:.2f}, compiled "
                  f"{kern['raster_compiled'] / kern['moderngl']:.2f}, compiled batched "
                  f"{kern['raster_batched'] / kern['moderngl']:.2f}")
    if "old" in ms:
        print(f"frames/s old -> new: {1000 / ms['old']:.2f} -> {1000 / ms['new']:.2f} "
              f"(x{ms['old'] / ms['new']:.2f})")
    if "compiled" in ms:
        print(f"frames/s eager -> compiled: {1000 / ms['new']:.2f} -> {1000 / ms['compiled']:.2f} "
              f"(x{ms['new'] / ms['compiled']:.2f})")
    if args.loader:
        from trumans_vision.renderers.job import render_release

        out_rgb = base / "rendered_rgb"
        render_release(release, out_rgb, views="follow,ego", modalities=("rgb", "depth", "seg"), contact=True,
                       every=4, progress=False)
        bench_loader(out_rgb, args.passes)
    if args.texturing:
        from texture_cost import bench_texturing  # bench/texture_cost.py (this folder)

        from trumans_vision.synthetic.textures import write_synth_textures

        if args.scene_textures or not args.release:
            tex = Path(args.scene_textures) if args.scene_textures else base / "textures"
            if not args.scene_textures:
                write_synth_textures(release, tex)
            bench_texturing(release, tex, frames=4, repeats=2, compiled=args.compile)


if __name__ == "__main__":
    main()

"""Regeneration-job benchmark: frames/s of the full job, the contact step vs Open3D, loader throughput.

1. Full job on the synthetic release (``trumans-vision synth``): views follow + ego, modalities
   depth + seg, contact on; frames per second over all rendered frames (rasterization, file writes,
   body posing and contact included).
2. Contact step: signed distances of the 10475 posed SMPL-X vertices of one frame against the same
   meshes, ours (:func:`trumans_vision.contact.sdf.signed_distances`, pieces prebuilt as in the job)
   vs Open3D ``RaycastingScene.compute_signed_distance`` (scene prebuilt too), median ms; on the synthetic
   scene and on a denser one (the scene plus a 20480-triangle sphere under the body, about 20k triangles,
   the size quoted in issue 4). Open3D is optional (``pip install open3d``): skipped with a message when
   missing. Open3D signs by ray parity, so inside an inward-facing room shell its sign differs on purpose;
   the agreement line compares unsigned distances.
3. Loader throughput: ``TrumansFrames`` (rgb + depth + seg, follow + ego) through a DataLoader with 2
   workers vs a DataLoader with 2 workers doing only the plain OpenCV / OpenImageIO reads of the same files.
4. Texturing cost per view (``bench/texture_cost.py``): ego + 2 orbit views through the job's
   ``render_views``, textured scene + body palette + room light vs flat Lambert, as a ratio.

    python bench/render_job.py [--frames 48] [--every 4] [--threads 2] [--release DIR] [--out DIR]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch


def bench_job(release: Path, out: Path, every: int) -> tuple[float, int]:
    from trumans_vision.renderers.job import render_release

    s = render_release(release, out, views="follow,ego", modalities=("depth", "seg"), contact=True,
                       every=every, progress=False)
    return s.frames / s.seconds, s.frames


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
    ap.add_argument("--frames", type=int, default=48, help="frames per synthetic segment")
    ap.add_argument("--every", type=int, default=4, help="render every K-th frame")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=10, help="timed repeats of the contact step")
    ap.add_argument("--passes", type=int, default=3, help="loader passes over the rendered set")
    ap.add_argument("--contact-only", action="store_true", help="only the contact comparison (needs --release)")
    ap.add_argument("--release", default=None, help="use this release instead of synthesising one")
    ap.add_argument("--out", default=None, help="output folder (default: a temporary folder)")
    ap.add_argument("--scene-textures", default=None,
                    help="textured twins for the texturing cost (default: generated for the synthetic release)")
    args = ap.parse_args()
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
        bench_contact(release, args.repeats)
        return
    out = base / "rendered"
    fps, n = bench_job(release, out, args.every)
    print(f"full job (follow + ego, depth + seg + contact, 648x484, every {args.every}): {n} frames, "
          f"{fps:.2f} frames/s (threads={args.threads})")
    bench_contact(release, args.repeats)
    from trumans_vision.renderers.job import render_release

    out_rgb = base / "rendered_rgb"
    render_release(release, out_rgb, views="follow,ego", modalities=("rgb", "depth", "seg"), contact=True,
                   every=args.every, progress=False)
    bench_loader(out_rgb, args.passes)
    from texture_cost import bench_texturing  # bench/texture_cost.py (this folder)

    from trumans_vision.synthetic.textures import write_synth_textures

    if args.scene_textures or not args.release:
        tex = Path(args.scene_textures) if args.scene_textures else base / "textures"
        if not args.scene_textures:
            write_synth_textures(release, tex)
        bench_texturing(release, tex, frames=4, repeats=2)


if __name__ == "__main__":
    main()

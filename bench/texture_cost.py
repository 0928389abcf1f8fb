"""Cost of appearance per rendered view: textured scene + body palette + room light vs flat Lambert.

Times the job's own per-frame call (``renderers.frames.SegmentRenderer.render``: rasterize every view, shade,
write the files) on frames of one segment, for the ego and two orbit views, with and without a
:class:`~trumans_vision.renderers.appearance.FrameAppearance`; A/B calls interleaved frame by frame so
a busy machine slows both alike; medians of milliseconds per view and their ratio (target <= 1.3).
Two lines: modalities rgb + depth + seg (what the job writes by default) and rgb alone (the shading
share grows when nothing else is written).

With ``--compile`` the same for the compiled path (``SegmentRenderer(compiled=True)``: the batched compiled
rasterizer and one shading kernel per view), flat and textured both compiled, in the same run after the
eager lines (the kernels are compiled, or loaded from inductor's cache, before the timed repeats).

    python bench/texture_cost.py [--release DIR --scene-textures DIR] [--frames 6] [--repeats 3] [--scale 1]
                                 [--compile]
    (also run by bench/render_job.py)
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch


def bench_texturing(release: Path, textures: Path, *, frames: int = 6, repeats: int = 3, scale: float = 1.0,
                    device: str = "cpu", compiled: bool = False) -> dict[str, float]:
    from trumans_vision.body import BodyModel
    from trumans_vision.cameras import cameras_for_views, parse_views
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.appearance import AppearanceOptions, SegmentAppearance
    from trumans_vision.renderers.frames import SegmentRenderer
    from trumans_vision.renderers.scene import load_segment_scene

    rel = TrumansRelease(release)
    seg = rel.segments[0]
    bm = BodyModel("smplx", gender="male")
    fr = np.linspace(seg.start, seg.stop - 1, frames).round().astype(np.int64)
    specs = parse_views("ego,orbit:2")
    cams = cameras_for_views(rel, seg, specs, body_model=bm)
    views = {}
    for name in (n for v in specs for n in v.names):
        c = cams[name]
        K = np.asarray(c.K, np.float64).copy()
        K[:2] *= scale
        size = (int(round(c.image_size[0] * scale)), int(round(c.image_size[1] * scale)))
        views[name] = type(c)(c.name, K, np.asarray(c.world_to_cam)[fr - seg.start], fr, size)
    sc = load_segment_scene(rel, seg, fr, bm.faces.numpy(), contact=False)
    app = SegmentAppearance.build(AppearanceOptions(textures, body="palette", lighting="room"), sc, bm)
    params = rel.body_params(fr)
    with torch.no_grad():
        verts = bm({k: torch.from_numpy(v) for k, v in params.items()}).vertices.numpy()
    tmp = Path(tempfile.mkdtemp(prefix="bench_texture_"))
    out: dict[str, float] = {}
    try:
        for comp, mods in [(False, ("rgb", "depth", "seg")), (False, ("rgb",))] + \
                [(True, ("rgb", "depth", "seg")), (True, ("rgb",))] * bool(compiled):
            ms = {"flat": [], "textured": []}
            for r in range(repeats + 1):
                jobs = {label: SegmentRenderer(sc, views, mods, tmp / f"{label}_{r}", compiled=comp) for label in ms}
                for k in range(len(fr)):
                    body = torch.from_numpy(verts[k])
                    for label, look in (("flat", None), ("textured", app.frame(sc, k))):
                        t = time.perf_counter()
                        jobs[label].render(k, int(k), body, None, look)
                        if r:                                   # repeat 0 warms caches up
                            ms[label].append((time.perf_counter() - t) * 1000 / len(views))
                for label in ms:
                    shutil.rmtree(tmp / f"{label}_{r}")
            key = "+".join(mods) + (" compiled" if comp else "")
            out[key] = statistics.median(ms["textured"]) / statistics.median(ms["flat"])
            h, w = next(iter(views.values())).image_size
            print(f"texturing cost per view [{key}, {w}x{h}, ego + orbit x2, {len(fr)} frames x {repeats}]: "
                  f"flat {statistics.median(ms['flat']):.1f} ms, textured + palette + room light "
                  f"{statistics.median(ms['textured']):.1f} ms, ratio {out[key]:.2f} (target <= 1.3)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--release", default=None, help="release folder (default: synthesise one)")
    ap.add_argument("--scene-textures", default=None, help="textured twins (default: generated for the synthetic)")
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--compile", action="store_true", help="also the compiled path (flat and textured compiled)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    tmp = tempfile.TemporaryDirectory(prefix="bench_texture_rel_")
    release = Path(args.release) if args.release else Path(tmp.name) / "release"
    textures = Path(args.scene_textures) if args.scene_textures else Path(tmp.name) / "textures"
    if not args.release:
        from trumans_vision.synthetic import synth_release

        synth_release(release, frames=48, video=False)
    if not args.scene_textures:
        from trumans_vision.synthetic.textures import write_synth_textures

        write_synth_textures(release, textures)
    bench_texturing(release, textures, frames=args.frames, repeats=args.repeats, scale=args.scale,
                    compiled=args.compile)


if __name__ == "__main__":
    main()

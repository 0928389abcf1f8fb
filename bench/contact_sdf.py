"""Contact signed distances: this checkout against a baseline git revision, in one process, calls interleaved.

Cases: on the synthetic release (``trumans-vision synth``, or ``--release``), the 10475 vertices of the
SMPL-X mannequin at a late frame (seated / touching) of each of the first ``--segments`` segments
against that frame's contact pieces (scene components + present posed objects), and one dense case (the
first frame's pieces + a 20480-triangle sphere near the pelvis). The baseline's contact package
(``trumans_vision/contact/*.py`` and ``trumans_vision/_checks.py`` at ``--baseline``, read with ``git
show``) is imported under another package name; both versions build their pieces from the same meshes
and get the same points. Prints, per case and path (numpy on the CPU, torch on ``--device``), the median
wall and process-CPU ms over ``--repeats`` calls (old and new of a path interleaved, order alternating),
the ratios new / old, and whether the float32 and the stored float16 signed distances are byte-identical.

    python bench/contact_sdf.py [--baseline t21-errors] [--repeats 10] [--segments 3] [--device cpu]
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]


def load_baseline(rev: str, where: Path):
    """The contact package of git revision ``rev`` as the package ``baseline_tv`` (sdf, torch_sdf)."""
    names = subprocess.run(["git", "-C", str(REPO), "ls-tree", "-r", "--name-only", rev, "trumans_vision/contact"],
                           check=True, capture_output=True, text=True).stdout.split()
    root = where / "baseline_tv"
    (root / "contact").mkdir(parents=True)
    (root / "__init__.py").write_text("")
    for name in names + ["trumans_vision/_checks.py"]:
        if name.endswith(".py"):
            text = subprocess.run(["git", "-C", str(REPO), "show", f"{rev}:{name}"], check=True, capture_output=True,
                                  text=True).stdout
            (root / name.removeprefix("trumans_vision/")).write_text(text)
    sys.path.insert(0, str(where))
    return importlib.import_module("baseline_tv.contact.sdf"), importlib.import_module("baseline_tv.contact.torch_sdf")


def make_cases(release: Path, segments: int) -> list:
    """[(name, vertices (V, 3) float64, [(piece vertices, faces)], poses)] of the release's frames."""
    from trumans_vision.body import BodyModel
    from trumans_vision.contact.sdf import sphere_mesh
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.scene import load_segment_scene

    rel = TrumansRelease(release)
    bm = BodyModel("smplx", gender="male")
    cases = []
    for seg in rel.segments[:segments]:
        frame = seg.start + seg.num_frames * 3 // 4
        params = rel.body_params([frame])
        with torch.no_grad():
            verts = bm({k: torch.from_numpy(v) for k, v in params.items()}).vertices[0].numpy().astype(np.float64)
        sc = load_segment_scene(rel, seg, np.array([frame]), bm.faces.numpy(), contact=True)
        meshes, poses = [(p.vertices, p.faces) for p in sc.pieces], [None] * len(sc.pieces)
        for o in sc.objects:
            if o.present[0]:
                meshes.append((o.piece.vertices, o.piece.faces))
                poses.append(o.poses[0])
        cases.append((seg.name, verts, meshes, poses))
    name, verts, meshes, poses = cases[0]
    pelvis = verts.mean(0)
    sphere = sphere_mesh(center=(pelvis[0], 0.35, pelvis[2] + 0.5), radius=0.3, subdivisions=5)
    cases.append((f"{name} + dense sphere", verts, meshes + [sphere], poses + [None]))
    return cases


def median_ms(fns: dict, repeats: int) -> tuple[dict, dict]:
    """Median wall and process-CPU ms of each function; calls interleaved, the order reversed every other
    pass, so a busy machine slows all of them alike."""
    wall = {k: [] for k in fns}
    cpu = {k: [] for k in fns}
    for r in range(repeats):
        for k in (list(fns) if r % 2 == 0 else list(fns)[::-1]):
            t, c = time.perf_counter(), time.process_time()
            fns[k]()
            wall[k].append((time.perf_counter() - t) * 1000)
            cpu[k].append((time.process_time() - c) * 1000)
    return ({k: statistics.median(v) for k, v in wall.items()}, {k: statistics.median(v) for k, v in cpu.items()})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="t21-errors", help="git revision of the old code")
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--segments", type=int, default=3)
    ap.add_argument("--device", default="cpu", help="device of the torch path")
    ap.add_argument("--release", default=None, help="use this release instead of synthesising one")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    torch.set_num_threads(1)
    from trumans_vision.contact import sdf as new_sdf
    from trumans_vision.contact import torch_sdf as new_torch

    with tempfile.TemporaryDirectory() as tmp:
        old_sdf, old_torch = load_baseline(args.baseline, Path(tmp))
        release = Path(args.release) if args.release else Path(tmp) / "release"
        if not args.release:
            from trumans_vision.synthetic import synth_release

            synth_release(release, frames=30)
        print(f"baseline {args.baseline}; numpy path on the CPU, torch path on {args.device}; "
              f"median of {args.repeats} interleaved calls, 1 torch thread")
        for case in make_cases(release, args.segments):
            bench_case(case, (old_sdf, old_torch), (new_sdf, new_torch), args.device, args.repeats)


def bench_case(case, old, new, device: str, repeats: int) -> None:
    """Time and compare the old and new code on one case; prints three lines."""
    name, verts, meshes, poses = case
    pts = torch.as_tensor(verts, device=device)
    fns = {}
    for label, (sdf, tsdf) in (("old", old), ("new", new)):
        pieces = [sdf.MeshPiece.build(v, f) for v, f in meshes]
        tpieces = [tsdf.device_piece(p, device) for p in pieces]
        fns[f"{label} numpy"] = lambda sdf=sdf, pieces=pieces: sdf.signed_distances(verts, pieces, poses)
        fns[f"{label} torch"] = (lambda tsdf=tsdf, tpieces=tpieces:
                                 tsdf.signed_distances_torch(pts, tpieces, poses).cpu().numpy())
    out = {k: f() for k, f in fns.items()}
    wall, cpu = {}, {}
    for path in ("numpy", "torch"):  # old and new of one path interleaved, the paths one after the other
        w, c = median_ms({k: f for k, f in fns.items() if k.endswith(path)}, repeats)
        wall.update(w)
        cpu.update(c)
    print(f"[{name}] {len(verts)} vertices vs {sum(len(f) for _, f in meshes)} triangles in {len(meshes)} pieces")
    for k in ("numpy", "torch"):
        a, b = out[f"old {k}"], out[f"new {k}"]
        o, n = f"old {k}", f"new {k}"
        print(f"  {k:5s}: old {wall[o]:7.1f} ms wall / {cpu[o]:7.1f} ms CPU, new {wall[n]:7.1f} / {cpu[n]:7.1f}, "
              f"new/old wall {wall[n] / wall[o]:.2f} CPU {cpu[n] / cpu[o]:.2f}; float32 identical "
              f"{a.tobytes() == b.tobytes()}, float16 identical "
              f"{a.astype(np.float16).tobytes() == b.astype(np.float16).tobytes()}, "
              f"max |new - old| {float(np.abs(a - b).max()):.1e} m")

if __name__ == "__main__":
    main()

"""SMPL fit benchmark (issue 22): what the fit gets right, what it costs per frame, what it adds to the job.

1. Vertex errors on the test-only SMPL whose shape space differs from the SMPL-X mannequin's
   (tests/fixtures/models.write_other_smpl): SMPL fitted to posed SMPL-X frames (the synthetic release's
   walk / sit / touch motion, every frame, and random joint angles) against today's copy
   (``convert_body``: pose copied, betas copied between the two shape spaces), both measured against
   the SMPL-X vertices carried over by the correspondence; mean and max mm.
2. Fit cost per frame in this process: :class:`~trumans_vision.body.fit.SmplFitter` on chunks of 16
   frames (median ms / frame), next to two baselines measured on the same frames in the same run:
   posing SMPL-X and the job's SMPL-X signed distances (contact); plus the one-off registration of the
   two templates (cold, seconds; cached on disk afterwards).
3. The render job's added cost: ``render_release`` of one segment with ``smpl_fit`` off and on, each in a
   fresh subprocess after a warm-up frame, runs interleaved off, on, off, on, ...; ms / frame of CPU time
   (user + sys of the process) and of wall time, and the added fraction (on - off) / off. On a shared
   machine these end-to-end numbers move by +-30 % from run to run, so each fit-on run also times its
   own fit (the bench wraps ``SegmentSmplFit.add``: fit + SMPL contact) against the rest of the same run:
   that ratio is the added cost. Config: ``--views`` / ``--scale`` (default: the job's default views
   follow,ego,orbit:4 at full size, rgb + depth + seg + contact).

    python bench/smpl_fit.py [--frames 12] [--repeats 4] [--views follow,ego,orbit:4] [--scale 1.0]
                             [--threads 1] [--skip-job] [--device cpu]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

_JOB = """
import json, shutil, time, warnings
warnings.simplefilter("ignore")
import torch
torch.set_num_threads({threads})
from trumans_vision.renderers.job import render_release
kw = dict(views={views!r}, modalities=("rgb", "depth", "seg"), contact=True, scale={scale}, progress=False,
          smpl_fit={fit}, device={device!r})
render_release({release!r}, {out!r} + "_warm", segments=[{warm!r}], every=10 ** 6, **kw)  # warm-up, untimed
shutil.rmtree({out!r} + "_warm")
from trumans_vision.renderers import smpl_fit as sf  # the bench times the fit's share of the run (no hook in the job)
spent = [0.0]
_add = sf.SegmentSmplFit.add
def add(self, *a, **k):
    t0 = time.perf_counter()
    try:
        return _add(self, *a, **k)
    finally:
        spent[0] += time.perf_counter() - t0
sf.SegmentSmplFit.add = add
import resource
r0 = resource.getrusage(resource.RUSAGE_SELF)
s = render_release({release!r}, {out!r}, segments=[{segment!r}], every={every}, **kw)
r1 = resource.getrusage(resource.RUSAGE_SELF)
cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
print(json.dumps({{"frames": s.frames, "seconds": s.seconds, "cpu": cpu, "fit_seconds": spent[0]}}))
"""


def fit_quality(release_root: Path, models: Path) -> dict:
    """Fit vs copy vertex errors (mm) on the test-only SMPL, over the release's frames and random poses."""
    import torch

    from trumans_vision.body import BodyModel, convert_body
    from trumans_vision.body.fit import SmplFitter
    from trumans_vision.release import TrumansRelease
    from trumans_vision.synthetic.motion import ANGLES, body_pose_from_angles

    bx, bs = BodyModel("smplx", "male", model_path=models), BodyModel("smpl", "male", model_path=models)
    fitter = SmplFitter(bx, bs, model_path=models)
    rel = TrumansRelease(release_root)
    sets = []
    for seg in rel.segments:
        p = rel.body_params(np.arange(seg.start, seg.stop))
        sets.append({k: torch.from_numpy(v) for k, v in p.items()})
    rng = np.random.default_rng(3)
    n = 32
    pose = np.stack([body_pose_from_angles({k: rng.uniform(-0.9, 0.9) for k in ANGLES}) for _ in range(n)])
    f32 = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
    sets.append({"global_orient": f32(rng.normal(0, 0.4, (n, 3))), "body_pose": f32(pose),
                 "transl": f32(rng.normal(0, 1.5, (n, 3))), "betas": torch.zeros(n, 10)})
    fit, copy = [], []
    for params in sets:
        fitter.reset()
        for a in range(0, len(params["global_orient"]), 16):
            chunk = {k: v[a:a + 16] for k, v in params.items()}
            with torch.no_grad():
                vx = bx(chunk).vertices
                target = fitter.transfer.vertices(vx)
            out = fitter(chunk, vx)
            fit.append((out.vertices - target).norm(dim=-1) * 1000)
            cs = [convert_body({k: v[i].numpy() for k, v in chunk.items()}, "smplx", "smpl", gender="male",
                               model_path=str(models)) for i in range(len(vx))]
            with torch.no_grad():
                vc = bs({k: f32(np.stack([c[k] for c in cs])) for k in cs[0]}).vertices
            copy.append((vc - target).norm(dim=-1) * 1000)
    fit, copy = torch.cat(fit), torch.cat(copy)
    return {"frames": len(fit), "fit_mean": float(fit.mean()), "fit_max": float(fit.max()),
            "fit_frame_mean_max": float(fit.mean(1).max()), "copy_mean": float(copy.mean()),
            "copy_max": float(copy.max()), "correspondence": fitter.transfer.origin}


def fit_cost(release_root: Path, models: Path, repeats: int) -> dict:
    """Median ms / frame of the fit, SMPL-X posing and SMPL-X contact on the same frames (chunks of 16)."""
    import torch

    from trumans_vision.body import BodyModel
    from trumans_vision.body.fit import SmplFitter
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.scene import load_segment_scene

    bx, bs = BodyModel("smplx", "male", model_path=models), BodyModel("smpl", "male", model_path=models)
    fitter = SmplFitter(bx, bs, model_path=models)             # the correspondence is cached by fit_quality
    rel = TrumansRelease(release_root)
    seg = rel.segments[0]
    frames = np.arange(seg.start, seg.stop)[:32]
    p = rel.body_params(frames)
    sc = load_segment_scene(rel, seg, frames, bx.faces.numpy(), contact=True)
    t = {"pose": [], "fit": [], "contact_smplx": [], "contact_smpl": []}
    for _ in range(repeats):
        fitter.reset()
        for a in range(0, len(frames), 16):
            chunk = {k: torch.from_numpy(v[a:a + 16]) for k, v in p.items()}
            s = time.perf_counter()
            with torch.no_grad():
                vx = bx(chunk).vertices
            t["pose"].append((time.perf_counter() - s) / len(vx))
            s = time.perf_counter()
            out = fitter(chunk, vx)
            t["fit"].append((time.perf_counter() - s) / len(vx))
            s = time.perf_counter()
            for j in range(len(vx)):
                sc.signed_distances(a + j, vx[j].numpy(), clamp=0.1)
            t["contact_smplx"].append((time.perf_counter() - s) / len(vx))
            s = time.perf_counter()
            for j in range(len(vx)):
                sc.signed_distances(a + j, out.vertices[j].numpy(), clamp=0.1)
            t["contact_smpl"].append((time.perf_counter() - s) / len(vx))
    return {k: statistics.median(v) * 1000 for k, v in t.items()}


def registration_cold(models: Path) -> float:
    """Seconds to register the two templates and compute the correspondence without the disk cache."""
    code = ("import time, warnings; warnings.simplefilter('ignore'); import torch; torch.set_num_threads(1)\n"
            "from trumans_vision.body import BodyModel\nfrom trumans_vision.body import fit as F\n"
            f"bx, bs = BodyModel('smplx', 'male', model_path={str(models)!r}), BodyModel('smpl', 'male', "
            f"model_path={str(models)!r})\n"
            "import pathlib, tempfile; fresh = pathlib.Path(tempfile.mkdtemp()) / 'registered.npz'\n"
            "F._registration_cache = lambda a, b: fresh\n"
            "t0 = time.perf_counter(); F.smplx_to_smpl(bx, bs); print(time.perf_counter() - t0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    if r.returncode:
        raise RuntimeError(r.stderr.strip().splitlines()[-1:])
    return float(r.stdout.strip().splitlines()[-1])


def job_cost(release_root: Path, out: Path, frames: int, repeats: int, views: str, scale: float, threads: int,
             device: str) -> dict:
    from trumans_vision.release import TrumansRelease

    rel = TrumansRelease(release_root)
    seg, warm = rel.segments[0], rel.segments[1]
    every = max(1, (seg.stop - seg.start) // frames)
    times = {False: [], True: []}
    cpu = {False: [], True: []}
    share = []
    for r in range(repeats):
        for fit in (False, True):
            o = out / f"job_{fit}_{r}"
            code = _JOB.format(threads=threads, views=views, scale=scale, fit=fit, device=device,
                               release=str(release_root), out=str(o), warm=warm.name, segment=seg.name, every=every)
            res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
            if res.returncode:
                raise RuntimeError(f"job run failed: {res.stderr.strip().splitlines()[-1:]}")
            d = json.loads(res.stdout.strip().splitlines()[-1])
            times[fit].append(d["seconds"] * 1000 / d["frames"])
            cpu[fit].append(d["cpu"] * 1000 / d["frames"])
            if fit:
                share.append(d["fit_seconds"] / (d["seconds"] - d["fit_seconds"]))
            n = d["frames"]
    off, on = statistics.median(times[False]), statistics.median(times[True])
    c_off, c_on = statistics.median(cpu[False]), statistics.median(cpu[True])
    return {"frames": n, "off_ms": off, "on_ms": on, "added": (on - off) / off, "runs_off": times[False],
            "runs_on": times[True], "cpu_off_ms": c_off, "cpu_on_ms": c_on, "cpu_added": (c_on - c_off) / c_off,
            "cpu_runs_off": cpu[False], "cpu_runs_on": cpu[True], "share": statistics.median(share), "shares": share}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=12, help="frames of the timed job segment (default 12)")
    ap.add_argument("--repeats", type=int, default=4, help="interleaved job runs per setting (default 4)")
    ap.add_argument("--views", default="follow,ego,orbit:4")
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--skip-job", action="store_true", help="only parts 1 and 2")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    import os

    import torch

    sys.path.insert(0, str(REPO))
    from tests.fixtures.models import write_other_smpl
    from trumans_vision.synthetic import synth_release

    torch.set_num_threads(args.threads)
    tmp = Path(tempfile.mkdtemp(prefix="smpl_fit_bench_"))
    load0 = os.getloadavg()[0]
    rel = synth_release(tmp / "Data_release", frames=40, seed=0).root
    models = write_other_smpl(tmp / "models")
    t0 = time.perf_counter()
    q = fit_quality(rel, models)
    print(f"1. vertex errors vs the corresponded SMPL-X ({q['frames']} posed frames, test-only SMPL, "
          f"correspondence: {q['correspondence']}):")
    print(f"   fit  mean {q['fit_mean']:.2f} mm, max {q['fit_max']:.2f} mm "
          f"(worst frame mean {q['fit_frame_mean_max']:.2f})")
    print(f"   copy mean {q['copy_mean']:.2f} mm, max {q['copy_max']:.2f} mm  (first run incl. registration: "
          f"{time.perf_counter() - t0:.1f} s)")
    c = fit_cost(rel, models, repeats=3)
    print(f"2. per frame on {args.device if args.device == 'cpu' else 'cpu'} ({args.threads} thread(s)): fit "
          f"{c['fit']:.1f} ms, SMPL-X posing {c['pose']:.1f} ms, SMPL-X contact {c['contact_smplx']:.1f} ms, "
          f"SMPL contact {c['contact_smpl']:.1f} ms; fit / SMPL-X contact = {c['fit'] / c['contact_smplx']:.2f}, "
          f"(fit + SMPL contact) / SMPL-X contact = {(c['fit'] + c['contact_smpl']) / c['contact_smplx']:.2f}")
    print(f"   registration of the two templates, cold: {registration_cold(models):.1f} s (once per pair of model "
          "files; cached on disk)")
    if not args.skip_job:
        j = job_cost(rel, tmp, args.frames, args.repeats, args.views, args.scale, args.threads, args.device)
        print(f"3. job ({args.views}, scale {args.scale}, rgb+depth+seg+contact, {j['frames']} frames, device "
              f"{args.device}), medians of {len(j['runs_off'])} interleaved runs each:")
        fmt = lambda xs: ", ".join(f"{x:.0f}" for x in xs)  # noqa: E731
        print(f"   CPU time (user + sys of the process): fit off {j['cpu_off_ms']:.0f} ms/frame, on "
              f"{j['cpu_on_ms']:.0f} ms/frame, added {100 * j['cpu_added']:.1f} % (runs off "
              f"{fmt(j['cpu_runs_off'])}; on {fmt(j['cpu_runs_on'])})")
        print(f"   wall time: fit off {j['off_ms']:.0f} ms/frame, on {j['on_ms']:.0f} ms/frame, added "
              f"{100 * j['added']:.1f} % (runs off {fmt(j['runs_off'])}; on {fmt(j['runs_on'])}; a shared machine)")
        print(f"   in the fit-on runs, time in the fit + SMPL contact / the rest of the run: {100 * j['share']:.1f} % "
              f"(median; runs {', '.join(f'{100 * x:.1f}' for x in j['shares'])} %): the added cost")
        part2 = (c["fit"] + c["contact_smpl"]) / j["off_ms"]
        print(f"   from part 2: (fit + SMPL contact) / job off = {100 * part2:.1f} %")
    print(f"load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end; {os.cpu_count()} CPUs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

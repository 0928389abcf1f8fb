"""What verifying every image read costs: the verified readers against the unverified reads they replace.

For a 648x484 rgb JPEG, a 16-bit segmentation PNG and a float32 depth EXR of the rendered layout (written
here, textured so the codecs do real work), three ways to read each, interleaved over ``--rounds``
rounds of ``--reps`` reads (median per read):

- ``plain``: the readers as they were before verification (``cv2.imread`` + BGR->RGB + the (3, H, W)
  tensor, ``cv2.imread`` unchanged, OpenImageIO ``read_image``);
- ``verified``: ``trumans_vision.io.read_rgb`` / ``read_png16`` / ``read_exr`` (bytes read once, the
  structure check, the decode with libjpeg's stderr captured);
- ``check only``: ``trumans_vision.io.integrity.image_problem`` on bytes already in memory (what
  ``pack`` adds per member).

Prints each as microseconds and as a ratio to ``plain`` of the same run::

    python bench/image_verify.py --rounds 7 --reps 30
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np


def _files(d: Path) -> dict[str, Path]:
    from trumans_vision.io import write_exr, write_png16

    rng = np.random.default_rng(0)
    h, w = 484, 648
    img = cv2.GaussianBlur((rng.random((h, w, 3)) * 255).astype(np.uint8), (7, 7), 2.0)
    cv2.imwrite(str(d / "rgb.jpg"), img)
    yy, xx = np.mgrid[0:h, 0:w]
    seg = ((xx // 40 + yy // 30) % 7).astype(np.uint16)
    write_png16(d / "seg.png", seg)
    depth = (2.0 + np.sin(xx / 30.0) * 0.3 + rng.normal(0, 0.01, (h, w))).astype(np.float32)
    depth[seg == 0] = 0.0
    write_exr(d / "depth.exr", depth)
    return {"jpg": d / "rgb.jpg", "png": d / "seg.png", "exr": d / "depth.exr"}


def _readers(files):
    import OpenImageIO as oiio
    import torch

    from trumans_vision.io import read_exr, read_png16, read_rgb
    from trumans_vision.io.integrity import image_problem

    def plain_exr(p):
        inp = oiio.ImageInput.open(str(p))
        out = inp.read_image(oiio.FLOAT)
        inp.close()
        return out

    data = {k: p.read_bytes() for k, p in files.items()}
    return {
        "jpg": {"plain": lambda: torch.from_numpy(cv2.cvtColor(cv2.imread(str(files["jpg"]), cv2.IMREAD_COLOR),
                                                               cv2.COLOR_BGR2RGB)).permute(2, 0, 1).contiguous(),
                "verified": lambda: read_rgb(files["jpg"]), "check only": lambda: image_problem(data["jpg"])},
        "png": {"plain": lambda: cv2.imread(str(files["png"]), cv2.IMREAD_UNCHANGED),
                "verified": lambda: read_png16(files["png"]), "check only": lambda: image_problem(data["png"])},
        "exr": {"plain": lambda: plain_exr(files["exr"]), "verified": lambda: read_exr(files["exr"]),
                "check only": lambda: image_problem(data["exr"])},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--reps", type=int, default=30)
    args = ap.parse_args()
    import torch

    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        files = _files(Path(tmp))
        readers = _readers(files)
        times = {(k, m): [] for k, ms in readers.items() for m in ms}
        for _ in range(args.rounds):
            for k, ms in readers.items():
                for m, fn in ms.items():
                    fn()  # warm
                    t = time.perf_counter()
                    for _ in range(args.reps):
                        fn()
                    times[(k, m)].append((time.perf_counter() - t) / args.reps)
        sizes = {k: p.stat().st_size for k, p in files.items()}
    print(f"median of {args.rounds} interleaved rounds of {args.reps} reads (us per read; ratio to plain):")
    for k in readers:
        base = statistics.median(times[(k, "plain")])
        cells = [f"{m} {statistics.median(times[(k, m)]) * 1e6:9.1f} us ({statistics.median(times[(k, m)]) / base:.3f})"
                 for m in readers[k]]
        print(f"  {k} ({sizes[k] / 1e3:.0f} kB): " + "  ".join(cells))


if __name__ == "__main__":
    main()

"""Digests of a regeneration job's outputs on the synthetic release, to prove later commits byte-identical.

``job_digests.json`` beside this file was written by ``python tests/renderers/golden/job_digests.py`` with
main at cc9a096 (before the issue-12 work); ``tests/renderers/test_job_identity.py`` re-renders the
same runs with the current code and compares. Digest = sha256 of the file's bytes, except EXR (decoded
pixels: OpenImageIO stamps a DateTime into every header) and manifest.json (without the absolute
``source_release`` path). Deliberate changes since then are listed in ``CHANGES`` of the test.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

# (name, render_release keyword arguments); segments: "first2" = the first two, "first" = the first one
RUNS = {
    "quarter": {"views": "follow,ego", "modalities": ("rgb", "depth", "seg", "normal"), "every": 20,
                "scale": 0.25, "segments": "first2"},
    "full": {"views": "follow,ego,orbit:1", "modalities": ("rgb", "depth", "seg", "normal"), "every": 40,
             "scale": 1.0, "segments": "first"},
}


def digest(p: Path) -> str:
    if p.suffix == ".exr":
        from trumans_vision.io import read_exr

        return hashlib.sha256(read_exr(p).tobytes()).hexdigest()
    if p.name == "manifest.json":
        man = json.loads(p.read_text())
        man.pop("source_release", None)
        return hashlib.sha256(json.dumps(man, sort_keys=True).encode()).hexdigest()
    return hashlib.sha256(p.read_bytes()).hexdigest()


def tree(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): digest(p)
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".manifest.lock"}


def run_kwargs(name: str, segment_names: list[str]) -> dict:
    kw = dict(RUNS[name])
    kw["segments"] = segment_names[:2] if kw["segments"] == "first2" else segment_names[:1]
    return kw


def render_all(release: Path, out: Path, body_model, **extra) -> dict[str, dict[str, str]]:
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.job import render_release

    names = [s.name for s in TrumansRelease(release).segments]
    res = {}
    for name in RUNS:
        render_release(release, out / name, body_model=body_model, progress=False, **run_kwargs(name, names),
                       **extra)
        res[name] = tree(out / name)
    return res


def main() -> None:
    import tempfile
    import warnings

    import torch

    from trumans_vision.body import BodyModel
    from trumans_vision.synthetic import synth_release

    warnings.simplefilter("ignore")
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        rel = synth_release(Path(tmp) / "Data_release", frames=40, seed=0).root
        res = render_all(rel, Path(tmp) / "out", BodyModel("smplx", gender="male"))
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_name("job_digests.json")
    target.write_text(json.dumps(res, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()

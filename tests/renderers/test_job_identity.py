"""The regeneration job's outputs are byte-identical to those of the code before the issue-12 work on the
synthetic release, except for the deliberate changes listed in CHANGES.

``golden/job_digests.json``: digests written by ``tests/renderers/golden/job_digests.py`` with main at
cc9a096 (issue-10 layout, issue-11 format v2, issue-13/15 manifest keys, none of the issue-12 work; earlier
bases e8f4b05, c24409c and 7088156 gave the same frame files; only the per-segment arrays' format, the
manifest keys and the float64 rounding of some camera poses moved). Re-generate it there when main
changes the outputs. ``golden/job_digests_changed.json``:
the new digests of the files a deliberate change touched, nothing else."""

from __future__ import annotations

import fnmatch
import json
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

GOLDEN = Path(__file__).parent / "golden"
# Deliberate changes: file pattern -> why (their digests are in job_digests_changed.json)
CHANGES = {
    "*/normal/*.exr": "normals turned towards the camera by the sign of n . view ray instead of n_z (wrong at "
                      "grazing angles near the edge of a wide view); shaded RGB is unchanged (two-sided |n . l|)",
}


@pytest.fixture(scope="module")
def body():
    from trumans_vision.body import BodyModel

    return BodyModel("smplx", gender="male")


def test_outputs_identical_to_the_golden_commit(trumans_synth, tmp_path, body):
    sys.path.insert(0, str(GOLDEN))
    try:
        from job_digests import render_all
    finally:
        sys.path.remove(str(GOLDEN))
    base = json.loads((GOLDEN / "job_digests.json").read_text())
    changed = json.loads((GOLDEN / "job_digests_changed.json").read_text())
    got = render_all(trumans_synth.root, tmp_path, body)
    for run in base:
        assert sorted(got[run]) == sorted(base[run]), run
        deliberate = [k for k in base[run] if any(fnmatch.fnmatch(k, pat) for pat in CHANGES)]
        assert set(changed[run]) <= set(deliberate), run          # only files of a listed change differ
        for k in base[run]:
            want = changed[run][k] if k in changed[run] else base[run][k]
            assert got[run][k] == want, f"{run}: {k} differs from the golden digest"
        assert any(changed[run][k] != base[run][k] for k in changed[run])       # the change is real

"""The regeneration job's outputs are byte-identical to those of commit e8f4b05 (before the issue-12 speed-ups)
on the synthetic release, except for the deliberate changes listed in CHANGES (golden digests written by
``tests/renderers/golden/job_digests.py`` at that commit)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

GOLDEN = Path(__file__).parent / "golden"
# Deliberate changes since e8f4b05, whose digests were re-generated (every other file still has the digest
# written at e8f4b05; see the git history of job_digests.json):
CHANGES = {
    "<view>/normal/*.exr": "normals turned towards the camera by the sign of n . view ray instead of n_z "
                           "(wrong at grazing angles near the edge of a wide view); shaded RGB is unchanged "
                           "(two-sided |n . l|)",
}


@pytest.fixture(scope="module")
def body():
    from trumans_vision.body import BodyModel

    return BodyModel("smplx", gender="male")


def test_outputs_identical_to_the_golden_commit(trumans_synth, tmp_path, body):
    import sys

    sys.path.insert(0, str(GOLDEN))
    try:
        from job_digests import render_all
    finally:
        sys.path.remove(str(GOLDEN))
    want = json.loads((GOLDEN / "job_digests.json").read_text())
    got = render_all(trumans_synth.root, tmp_path, body)
    for run in want:
        assert sorted(got[run]) == sorted(want[run]), run
        diff = [k for k in want[run] if got[run][k] != want[run][k]]
        assert not diff, f"{run}: {len(diff)} files differ from the golden commit, e.g. {diff[:4]}"

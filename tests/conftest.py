"""Session fixtures shared across test folders: one synthetic TRUMANS release per test session."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def trumans_synth(tmp_path_factory):
    """A :class:`trumans_vision.synthetic.SynthRelease` (40 frames per segment, seed 0, with videos).

    Treat the folder as read-only; tests that damage files copy it first.
    """
    from trumans_vision.synthetic import synth_release

    return synth_release(tmp_path_factory.mktemp("trumans") / "Data_release", frames=40, seed=0)


@pytest.fixture(scope="session")
def other_smpl_models(tmp_path_factory):
    """A body-model folder: the SMPL-X mannequins and a test-only SMPL with another shape space
    (tests/fixtures/models.write_other_smpl). Read-only."""
    from tests.fixtures.models import write_other_smpl

    return write_other_smpl(tmp_path_factory.mktemp("other_smpl"))


@pytest.fixture(scope="session")
def smpl_fit_render(trumans_synth, other_smpl_models, tmp_path_factory):
    """The two original segments of ``trumans_synth`` rendered with the SMPL fit on ``other_smpl_models``:
    follow view, rgb + depth + seg, contact, every 8th frame, scale 0.25. Read-only."""
    import torch

    from trumans_vision.renderers.job import render_release

    out = tmp_path_factory.mktemp("smpl_fit") / "rendered"
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        render_release(trumans_synth.root, out, **SMPL_FIT_RENDER, model_path=other_smpl_models, smpl_fit=True,
                       segments=[s["name"] for s in trumans_synth.segments[:2]])
    finally:
        torch.set_num_threads(n)
    return out


SMPL_FIT_RENDER = dict(views="follow", modalities=("rgb", "depth", "seg"), every=8, scale=0.25, progress=False)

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

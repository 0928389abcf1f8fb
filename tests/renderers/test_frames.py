"""renderers.frames.SegmentRenderer: the device code path (torch contact) on the CPU equals the numpy path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.mark.parametrize("device", ["cpu", pytest.param("cuda", marks=[pytest.mark.cuda, pytest.mark.skipif(
    not torch.cuda.is_available(), reason="needs a CUDA device")])])
def test_torch_contact_path_equals_numpy_path(trumans_synth, device):
    from trumans_vision.body import BodyModel
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers.frames import SegmentRenderer
    from trumans_vision.renderers.scene import load_segment_scene

    rel = TrumansRelease(trumans_synth.root)
    seg = rel.segments[0]
    frames = np.arange(seg.start, seg.stop, 13, dtype=np.int64)
    bm = BodyModel("smplx", gender="male")
    sc = load_segment_scene(rel, seg, frames, bm.faces.numpy(), contact=True)
    with torch.no_grad():
        verts = bm({k: torch.from_numpy(v) for k, v in rel.body_params(frames).items()}).vertices
    ref = SegmentRenderer(sc, {}, (), "unused")
    dev = SegmentRenderer(sc, {}, (), "unused", device=device, torch_contact=True)
    assert dev.torch_contact and not ref.torch_contact
    touching = 0
    for k in range(len(frames)):
        a = ref.signed_distances(k, verts[k], clamp=0.1)
        b = dev.signed_distances(k, verts[k].to(device), clamp=0.1)
        np.testing.assert_allclose(b, a, atol=1e-6)
        touching += int((a < 0.02).sum())
    assert touching > 100                     # the frames have contact to compare

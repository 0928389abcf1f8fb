"""One DataLoader (2 workers) batches 3DPW, RICH and rendered TRUMANS samples together."""

import pytest
import torch
from torch.utils.data import ConcatDataset, DataLoader

from tests.fixtures.peers import write_pw3d, write_rich
from trumans_vision.sample import validate_sample

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def rendered(trumans_synth, tmp_path_factory):
    from trumans_vision.renderers.job import render_release

    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("rendered") / "out"
    seg = trumans_synth.segments[0]["name"]
    render_release(trumans_synth.root, out, views="follow", modalities=("rgb", "depth", "seg"), segments=[seg],
                   every=20, scale=0.25, progress=False)
    return out


def _unbatch(x, j):
    if isinstance(x, dict):
        return {k: _unbatch(v, j) for k, v in x.items()}
    return x[j]


def test_dataloader_with_two_workers_mixes_datasets(rendered, tmp_path):
    from trumans_vision.loaders.pw3d import PW3D
    from trumans_vision.loaders.rich import RICH
    from trumans_vision.loaders.transforms import CropAroundBox
    from trumans_vision.loaders.trumans_frames import TrumansFrames

    write_pw3d(tmp_path / "3dpw", "test", sequences=("s0",), n_frames=2)
    write_rich(tmp_path / "rich", "train")
    crop = CropAroundBox((64, 64), scale=1.2)
    parts = [PW3D(tmp_path / "3dpw", "test", body_model="smplx", transform=crop),
             TrumansFrames(rendered, views=("follow",), transform=crop),
             RICH(tmp_path / "rich", "train", cameras=[0], transform=crop)]
    sizes = [len(p) for p in parts]
    assert min(sizes) >= 2, sizes
    ds = ConcatDataset(parts)
    starts = [0, sizes[0], sizes[0] + sizes[1]]
    batches = [[starts[0] + i, starts[1] + i, starts[2] + i] for i in range(2)]  # one of each per batch
    loader = DataLoader(ds, batch_sampler=batches, num_workers=2)
    seen = []
    for batch in loader:
        assert batch["image"].shape == (3, 3, 64, 64) and batch["image"].dtype == torch.uint8
        assert batch["contact"].shape == (3, 10475) and batch["body"]["body_pose"].shape == (3, 63)
        assert batch["body"]["body_model"] == ["smplx"] * 3
        assert batch["meta"]["dataset"][0] == "3dpw" and batch["meta"]["dataset"][2] == "rich"
        # flags say which labels are real: 3DPW has keypoints but no contact/depth; TRUMANS has
        # depth/segmentation/contact and keypoints projected from its posed joints; RICH has contact but no keypoints
        assert batch["has_keypoints2d"].tolist() == [True, True, False]
        assert batch["has_depth"].tolist() == [False, True, False]
        assert batch["has_segmentation"].tolist() == [False, True, False]
        assert batch["has_contact"].tolist() == [False, True, True]
        assert batch["has_body"].all()
        assert batch["depth"][0].eq(0).all() and batch["depth"][1].gt(0).any()
        for j in range(3):
            one = _unbatch(batch, j)
            one["meta"]["frame"] = int(one["meta"]["frame"])
            validate_sample(one)
        seen += batch["meta"]["dataset"]
    assert sorted(set(seen)) == sorted({"3dpw", "rich", seen[1]}) and len(seen) == 6

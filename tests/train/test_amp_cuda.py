"""AMP on CUDA (bfloat16 autocast; float16 with a checkpointed gradient scaler). Skipped without CUDA."""

import pytest
import torch

from tests.train.test_loop import mesh_recipe, recorded
from tests.train.user_model_source import write_user_module
from trumans_vision.train.loop import load_checkpoint, train

pytestmark = [pytest.mark.cuda, pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")]


@pytest.mark.parametrize("dtype", ["bfloat16", "float16"])
def test_amp_trains_and_resumes_on_cuda(tmp_path, monkeypatch, dtype):
    folder = tmp_path / "user"
    folder.mkdir()
    write_user_module(folder)
    monkeypatch.syspath_prepend(str(folder))
    r = mesh_recipe(8, amp=True, amp_dtype=dtype, grad_clip=1.0, lr=3e-3,
                    schedule={"name": "cosine", "warmup_steps": 2})
    r["model"] = {"name": "my_estimators:make", "args": {"width": 8}}
    s = train(r, tmp_path / "run", datasets=recorded(r, tmp_path, []), stop_at=4, progress=False, device="cuda")
    assert s["step"] == 4 and torch.isfinite(torch.tensor(s["loss"]))
    ck = load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    if dtype == "float16":
        assert ck["scaler"]["scale"] > 0  # the scaler's state travels with the checkpoint
    else:
        assert not ck["scaler"]  # bfloat16 needs no scaler
    s = train(r, tmp_path / "run", datasets=recorded(r, tmp_path, []), resume=True, progress=False, device="cuda")
    assert s["step"] == 8
    w = load_checkpoint(tmp_path / "run" / "checkpoint.pt")["model"]
    assert all(torch.isfinite(v).all() for v in w.values()) and w["head.weight"].abs().max() > 0

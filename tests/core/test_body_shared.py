"""trumans_vision.body.shared: one read-only body model per process and key, and the rest pelvis of
numpy or batched torch betas, checked against the model files' own arrays (not through BodyModel)."""

from __future__ import annotations

import copy
import pickle
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch

from tests.fixtures.models import write_other_smplx
from trumans_vision._checks import UsageError
from trumans_vision.body import BodyModel, mannequin_dir, rest_pelvis, shared_body_model
from trumans_vision.body.model import ENV_VAR
from trumans_vision.io import safe_load_pickle


def _file_arrays(path) -> dict:
    if str(path).endswith(".npz"):
        with np.load(path) as z:
            return {k: z[k] for k in ("v_template", "shapedirs", "J_regressor")}
    return safe_load_pickle(path)


def _pelvis_from_file(path, betas) -> np.ndarray:
    """J0 = J_regressor[0] @ (v_template + shapedirs[..., :10] @ betas), float64, straight from the file."""
    a = _file_arrays(path)
    v = np.asarray(a["v_template"], np.float64) + np.asarray(a["shapedirs"], np.float64)[..., :10] @ betas
    return np.asarray(a["J_regressor"], np.float64)[0] @ v


def test_one_model_per_key():
    a = shared_body_model("smplx", "male")
    assert shared_body_model("smplx", "male", None, "cpu") is a
    assert shared_body_model("smplx", "male", device=torch.device("cpu"), flat_hand_mean=True) is a
    others = [shared_body_model("smplx", "female"), shared_body_model("smpl", "male"),
              shared_body_model("smplx", "male", flat_hand_mean=False)]
    assert all(o is not a for o in others) and len({id(o) for o in others}) == 3
    assert others[2].flat_hand_mean is False and a.flat_hand_mean is True
    # SMPL has no hand setting: both spellings are one model
    assert shared_body_model("smpl", "male", flat_hand_mean=False) is others[1]
    with pytest.raises(UsageError, match="model_type"):
        shared_body_model("smplh")


def test_model_path_and_environment_variable_are_part_of_the_key(tmp_path, monkeypatch):
    other = write_other_smplx(tmp_path)
    default = shared_body_model("smplx", "male")
    explicit = shared_body_model("smplx", "male", other)
    assert explicit is not default and explicit is shared_body_model("smplx", "male", str(other))
    assert explicit.model_file == other / "smplx" / "SMPLX_MALE.npz" and not explicit.is_mannequin
    monkeypatch.setenv(ENV_VAR, str(other))
    from_env = shared_body_model("smplx", "male")
    assert from_env is not default and from_env.model_file == explicit.model_file
    np.testing.assert_allclose(rest_pelvis("smplx", "male"),
                               _pelvis_from_file(explicit.model_file, np.zeros(10)), atol=1e-6)
    monkeypatch.delenv(ENV_VAR)
    assert shared_body_model("smplx", "male") is default


def test_shared_models_are_read_only_and_copies_are_not():
    bm = shared_body_model("smpl", "neutral")
    for change in (lambda m: m.to("cpu"), lambda m: m.double(), lambda m: m.cpu(), lambda m: m.requires_grad_()):
        with pytest.raises(UsageError, match="shared by the whole process"):
            change(bm)
    bm.requires_grad_(False)  # a no-op request is allowed
    assert bm.smplx.v_template.dtype == torch.float32 and not any(p.requires_grad for p in bm.parameters())
    mine = copy.deepcopy(bm).double().requires_grad_()
    assert mine.smplx.v_template.dtype == torch.float64 and bm.smplx.v_template.dtype == torch.float32
    assert BodyModel("smpl").double().smplx.v_template.dtype == torch.float64  # models of one's own move
    assert shared_body_model("smpl", "neutral") is bm


@pytest.mark.parametrize("model_type", ["smplx", "smpl"])
def test_rest_pelvis_numpy_and_torch_against_the_files(model_type):
    rng = np.random.default_rng(3)
    betas = rng.normal(0, 1.0, (4, 10))
    genders = ["male", "female", "male", "neutral"]
    ext = "npz" if model_type == "smplx" else "pkl"
    files = {g: mannequin_dir() / model_type / f"{model_type.upper()}_{g.upper()}.{ext}" for g in set(genders)}
    want = np.stack([_pelvis_from_file(files[g], b) for g, b in zip(genders, betas)])
    one = np.stack([rest_pelvis(model_type, g, b) for g, b in zip(genders, betas)])
    assert one.dtype == np.float64 and one.shape == (4, 3)
    np.testing.assert_allclose(one, want, atol=2e-6)
    assert np.abs(want[0] - want[1]).max() > 1e-3  # genders really differ: a mixed batch must split them
    for dtype in (torch.float32, torch.float64):
        got = rest_pelvis(model_type, genders, torch.as_tensor(betas, dtype=dtype))
        assert got.dtype == dtype and got.shape == (4, 3)
        np.testing.assert_allclose(got.double().numpy(), want, atol=2e-6)
    same = rest_pelvis(model_type, "female", torch.as_tensor(betas[:2], dtype=torch.float32))
    np.testing.assert_allclose(same.numpy(), [rest_pelvis(model_type, "female", b) for b in betas[:2]], atol=1e-6)
    np.testing.assert_allclose(rest_pelvis(model_type), _pelvis_from_file(
        mannequin_dir() / model_type / f"{model_type.upper()}_NEUTRAL.{ext}", np.zeros(10)), atol=1e-6)


def test_rest_pelvis_errors_name_the_argument():
    with pytest.raises(UsageError, match="gender: expected one per betas row"):
        rest_pelvis("smpl", ["male"], torch.zeros(2, 10))
    with pytest.raises(UsageError, match=r"betas: expected shape \(B, n\)"):
        rest_pelvis("smpl", "male", torch.zeros(10))
    with pytest.raises(UsageError, match="gender: expected a str for numpy betas"):
        rest_pelvis("smpl", ["male"], np.zeros(10))
    with pytest.raises(UsageError, match="model_type"):
        rest_pelvis("smplh")


def test_peer_datasets_build_no_model_in_init(tmp_path):
    """DataLoader workers get the dataset pickled: its ``__init__`` must not build (or hold) a body model.
    The first construction builds the annotation index (issue 19: bodies posed once, in batches, into the
    cache folder); from then on ``__init__`` reads it and touches no model."""
    from trumans_vision.body import shared as shared_mod
    from trumans_vision.loaders import DAMON, PW3D, RICH
    from trumans_vision.synthetic import write_damon, write_pw3d, write_rich

    write_pw3d(tmp_path / "pw3d", "test")
    write_rich(tmp_path / "rich", "train")
    write_damon(tmp_path / "damon", file="hot_dca_test.npz")
    for make in (lambda: PW3D(tmp_path / "pw3d", "test"), lambda: RICH(tmp_path / "rich", "train"),
                 lambda: DAMON(tmp_path / "damon", "test")):
        make()  # the annotation index, built once
        before = shared_mod._build.cache_info()
        ds = make()
        after = shared_mod._build.cache_info()
        assert (after.hits, after.misses) == (before.hits, before.misses), type(ds).__name__
        assert b"BodyModel" not in pickle.dumps(ds)
        assert len(ds) > 0 and ds[0]["image"].ndim == 3  # and a sample then builds what it needs


def test_importing_the_package_builds_no_model():
    code = textwrap.dedent("""
        import trumans_vision.body, trumans_vision.loaders, trumans_vision.cameras, trumans_vision.synthetic
        from trumans_vision.body import shared
        print(shared._build.cache_info().currsize, shared._rest_pelvis_one.cache_info().currsize)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["0", "0"]

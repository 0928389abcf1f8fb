"""File IO: bit-exact EXR/PNG16 round trips, RLE, restricted unpickling, atomic writes, OBJ."""

import os
import pickle
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch

from trumans_vision._checks import DataError
from trumans_vision.io import (
    UnsafePickleError,
    atomic_write,
    atomic_write_text,
    decode_rle,
    encode_rle,
    read_exr,
    read_obj,
    read_png16,
    rle_iou,
    safe_load_npy,
    safe_load_npz,
    safe_load_pickle,
    write_exr,
    write_obj,
    write_png16,
)


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
@pytest.mark.parametrize("half", [False, True])
def test_exr_round_trip_is_bit_exact(tmp_path, channels, half):
    rng = np.random.default_rng(channels)
    a = (rng.standard_normal((9, 13, channels)) * 100).astype(np.float16 if half else np.float32)
    a[0, 0, 0] = 0.0
    a[1, 1, 0] = -0.0
    path = write_exr(tmp_path / "x.exr", a, half=half)
    b = read_exr(path)
    assert b.dtype == np.float32 and b.shape == (9, 13, channels)
    expect = a.astype(np.float32)
    assert np.array_equal(b.view(np.uint32), expect.view(np.uint32))  # bit-exact, -0.0 included


def test_exr_is_compressed_and_2d_input(tmp_path):
    a = np.zeros((64, 64), np.float32)
    path = write_exr(tmp_path / "z.exr", a)
    assert os.path.getsize(path) < 64 * 64 * 4 / 4  # zip compression
    assert read_exr(path).shape == (64, 64, 1)


def test_exr_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.exr"):
        read_exr(tmp_path / "nope.exr")
    bad = tmp_path / "bad.exr"
    bad.write_bytes(b"not an exr")
    with pytest.raises(DataError, match="bad.exr"):
        read_exr(bad)
    with pytest.raises(ValueError, match="C in 1..4"):
        write_exr(tmp_path / "c5.exr", np.zeros((2, 2, 5)))


def test_png16_round_trip(tmp_path):
    a = np.random.default_rng(0).integers(0, 65536, (17, 23)).astype(np.uint16)
    a[0, 0], a[-1, -1] = 0, 65535
    b = read_png16(write_png16(tmp_path / "s.png", a))
    assert b.dtype == np.uint16 and np.array_equal(a, b)
    with pytest.raises(ValueError, match="65535"):
        write_png16(tmp_path / "o.png", np.full((2, 2), 70000))


def test_rle_round_trip_and_iou_matches_numpy():
    rng = np.random.default_rng(1)
    m1 = rng.random((31, 47)) > 0.6
    m2 = rng.random((31, 47)) > 0.3
    r1, r2 = encode_rle(m1), encode_rle(m2)
    assert isinstance(r1["counts"], str) and r1["size"] == [31, 47]
    assert np.array_equal(decode_rle(r1), m1)
    expect = (m1 & m2).sum() / (m1 | m2).sum()
    assert rle_iou(r1, r2) == pytest.approx(expect, abs=1e-9)


class _Evil:
    def __init__(self, target):
        self.target = target

    def __reduce__(self):
        return (open, (self.target, "w"))


def test_malicious_pickle_is_refused_and_creates_nothing(tmp_path):
    target = tmp_path / "pwned.txt"
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps({"poses": np.zeros(3), "x": _Evil(str(target))}, protocol=2))
    with pytest.raises(UnsafePickleError, match=r"evil.pkl: refused to load global (builtins|io)\.open"):
        safe_load_pickle(path)
    assert not target.exists()


def test_os_system_pickle_is_refused(tmp_path):
    target = tmp_path / "made-by-system"
    payload = b"cposix\nsystem\n(V" + f"touch {target}".encode() + b"\ntR."
    path = tmp_path / "sys.pkl"
    path.write_bytes(payload)
    with pytest.raises(UnsafePickleError, match="posix.system"):
        safe_load_pickle(path)
    assert not target.exists()


def test_numpy_and_containers_load(tmp_path):
    obj = {"a": np.arange(6, dtype=np.float32).reshape(2, 3), "s": "x", "b": b"y", "l": [1, 2.5, (3,)],
           "scalar": np.float64(2.0), "dt": np.dtype("int16"), "strs": np.array(["a", "bc"])}
    for proto in (2, 4, 5):
        path = tmp_path / f"ok{proto}.pkl"
        path.write_bytes(pickle.dumps(obj, protocol=proto))
        out = safe_load_pickle(path)
        assert np.array_equal(out["a"], obj["a"]) and out["a"].dtype == np.float32
        assert out["l"] == [1, 2.5, (3,)] and out["scalar"] == 2.0 and out["dt"] == np.dtype("int16")
        assert list(out["strs"]) == ["a", "bc"]


def test_python2_style_latin1_pickle(tmp_path):
    # A protocol-2 pickle written by Python 2 stores numpy buffers as str (latin1); emulate it with a
    # subprocess-free hand-built stream: numpy in py3 with protocol 2 writes codecs.encode(..., 'latin1').
    arr = np.linspace(0, 1, 5, dtype=np.float64)
    path = tmp_path / "py2.pkl"
    path.write_bytes(pickle.dumps({"trans": [arr]}, protocol=2))
    out = safe_load_pickle(path, encoding="latin1")
    assert np.array_equal(out["trans"][0], arr)


def test_truncated_pickle_names_file(tmp_path):
    path = tmp_path / "cut.pkl"
    path.write_bytes(pickle.dumps({"a": np.zeros(100)})[:40])
    with pytest.raises(DataError, match="cut.pkl"):
        safe_load_pickle(path)


def test_object_npy_and_npz(tmp_path):
    np.save(tmp_path / "d.npy", {"chair": {"location": np.zeros((4, 3))}}, allow_pickle=True)
    d = safe_load_npy(tmp_path / "d.npy").item()
    assert d["chair"]["location"].shape == (4, 3)
    np.savez(tmp_path / "z.npz", imgname=np.array(["a.jpg", "b.jpg"], dtype=object),
             pose=np.ones((2, 72), np.float32))
    z = safe_load_npz(tmp_path / "z.npz")
    assert list(z["imgname"]) == ["a.jpg", "b.jpg"] and z["pose"].sum() == 144
    evil = np.empty(1, dtype=object)
    evil[0] = _Evil(str(tmp_path / "npy-pwned"))
    np.save(tmp_path / "e.npy", evil, allow_pickle=True)
    with pytest.raises(UnsafePickleError, match="e.npy"):
        safe_load_npy(tmp_path / "e.npy")
    assert not (tmp_path / "npy-pwned").exists()


def test_atomic_write_failure_keeps_previous_file(tmp_path):
    path = tmp_path / "data.txt"
    atomic_write_text(path, "old")
    with pytest.raises(RuntimeError):
        with atomic_write(path) as tmp:
            tmp.write_text("half-written")
            raise RuntimeError("boom")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["data.txt"]  # no temporary left behind


def test_atomic_write_survives_a_killed_process(tmp_path):
    path = tmp_path / "data.bin"
    atomic_write_text(path, "previous")
    code = textwrap.dedent(f"""
        import os
        from trumans_vision.io import atomic_write
        with atomic_write({str(path)!r}) as tmp:
            tmp.write_bytes(b"partial")
            os._exit(9)  # killed mid-write: no cleanup, no rename
    """)
    rc = subprocess.run([sys.executable, "-c", code]).returncode
    assert rc == 9
    assert path.read_text() == "previous"


def test_obj_round_trip_with_colours_and_quads(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    c = np.array([[0, 1, 0]] * 4, np.float32)
    m = read_obj(write_obj(tmp_path / "m.obj", v, f, c))
    assert np.allclose(m.vertices, v) and np.array_equal(m.faces, f) and np.allclose(m.colors, c)
    quad = tmp_path / "q.obj"
    quad.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nf 1/1/1 2/1/1 3/1/1 -1/1/1\n")
    assert read_obj(quad).faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    bad = tmp_path / "b.obj"
    bad.write_text("v 0 0 0\nf 1 2 3\n")
    with pytest.raises(DataError, match="b.obj: face index out of range"):
        read_obj(bad)


def test_exr_bytes_are_deterministic(tmp_path):
    a = np.arange(12, dtype=np.float32).reshape(3, 4)
    assert write_exr(tmp_path / "a.exr", a).read_bytes() == write_exr(tmp_path / "b.exr", a).read_bytes()


def test_atomic_write_gives_normal_permissions(tmp_path):
    from trumans_vision.io.atomic import _UMASK

    path = atomic_write_text(tmp_path / "shared.txt", "x")
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    assert path.stat().st_mode & 0o777 == plain.stat().st_mode & 0o777 == 0o666 & ~_UMASK  # not mkstemp's 0600
    os.chmod(path, 0o640)
    atomic_write_text(path, "y")
    assert path.stat().st_mode & 0o777 == 0o640  # replacing keeps the file's mode


def test_read_rgb_is_rgb_and_errors_name_the_file(tmp_path):
    import cv2

    from trumans_vision.io import read_mask, read_rgb

    bgr = np.zeros((4, 5, 3), np.uint8)
    bgr[..., 0] = 200  # blue in OpenCV's order
    cv2.imwrite(str(tmp_path / "b.png"), bgr)
    img = read_rgb(tmp_path / "b.png")
    assert img.dtype == torch.uint8 and tuple(img.shape) == (3, 4, 5)
    assert img.permute(1, 2, 0).is_contiguous()  # a CHW view of OpenCV's HWC array: no copy per sample
    assert img[2].min() == 200 and img[0].max() == 0  # blue lands in channel 2 of RGB, not channel 0
    assert read_mask(tmp_path / "b.png").shape == (4, 5)
    with pytest.raises(FileNotFoundError, match="nope.jpg: image not found"):
        read_rgb(tmp_path / "nope.jpg")
    (tmp_path / "bad.jpg").write_bytes(b"not a jpeg")
    with pytest.raises(DataError, match="bad.jpg: not a readable image"):
        read_rgb(tmp_path / "bad.jpg")

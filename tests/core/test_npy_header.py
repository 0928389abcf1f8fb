"""trumans_vision.io.npy_header against numpy's own writer and readers, on files numpy writes in format
versions 1.0, 2.0 and 3.0, and the modules that read headers through it."""

from __future__ import annotations

import io
import warnings

import numpy as np
import pytest

from trumans_vision._checks import DataError
from trumans_vision.io import is_npy, read_npy_header, read_npy_header_file, safe_load_npy, safe_load_npz
from trumans_vision.io.segment_arrays import NpyRows

VERSIONS = [(1, 0), (2, 0), (3, 0)]
ARRAYS = {
    "f32_c": np.arange(12, dtype=np.float32).reshape(3, 4),
    "f64_fortran": np.asfortranarray(np.arange(24, dtype=np.float64).reshape(4, 6) * 0.5),
    "i4_big_endian": np.arange(5, dtype=">i4"),
    "scalar": np.array(7.25, dtype=np.float64),
    "empty": np.zeros((0, 3), dtype=np.int16),
    "unicode": np.array(["ab", "cde"], dtype="<U3"),
    "structured": np.array([(1.5, 2), (3.5, 4)], dtype=[("x", "<f4"), ("n", "<i8")]),
}


def _write(path, a, version):
    with warnings.catch_warnings():  # numpy warns that 3.0 needs numpy >= 1.17
        warnings.simplefilter("ignore", UserWarning)
        with open(path, "wb") as f:
            np.lib.format.write_array(f, a, version=version, allow_pickle=False)
    return path


def _numpy_reference(path):
    """(version, shape, fortran, dtype, data offset) as numpy's public API reads them."""
    with open(path, "rb") as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
        else:  # numpy has no public 3.0 header reader: the memmap's offset/shape/dtype are the reference
            shape = fortran = dtype = None
    m = np.load(path, mmap_mode="r")
    return version, shape, fortran, dtype, m.offset, m


def _v1(header: bytes) -> bytes:
    """A format-1.0 file holding ``header`` (padded with spaces and a newline as numpy pads)."""
    body = header.ljust(64 - 10 - 1) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(body).to_bytes(2, "little") + body


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", list(ARRAYS))
def test_header_matches_numpy(tmp_path, version, name):
    a = ARRAYS[name]
    p = _write(tmp_path / f"{name}.npy", a, version)
    h = read_npy_header_file(p)
    ref_version, shape, fortran, dtype, offset, m = _numpy_reference(p)
    assert h.version == ref_version == version
    if shape is not None:
        assert (h.shape, h.fortran_order, h.dtype) == (tuple(shape), fortran, dtype)
    assert h.shape == m.shape == a.shape and h.dtype == m.dtype == a.dtype
    assert h.fortran_order == (name == "f64_fortran")  # numpy writes F order only for F-contiguous, not C
    assert h.data_offset == offset and h.data_offset + h.data_bytes == p.stat().st_size
    with open(p, "rb") as f:  # the stream form stops at the first data byte
        assert read_npy_header(f, str(p)) == h and f.tell() == offset
    out = safe_load_npy(p)
    np.testing.assert_array_equal(out, np.load(p))
    assert out.dtype == a.dtype


def test_unicode_field_names_force_version_3_and_keep_their_names(tmp_path):
    """numpy picks 3.0 by itself for a field name outside latin-1; reading that header as 2.0 (what the
    release, info and segment-array readers did) gives mojibake names, not an error."""
    a = np.array([(1.0, 2), (3.0, 4), (5.0, 6)], dtype=[("α", "<f4"), ("名", "<i2")])
    p = tmp_path / "u.npy"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        np.save(p, a)
    assert p.read_bytes()[6:8] == b"\x03\x00"
    h = read_npy_header_file(p)
    assert h.version == (3, 0) and h.dtype.names == ("α", "名") and h.shape == (3,)
    assert h.data_offset == np.load(p, mmap_mode="r").offset
    rows = NpyRows(p)
    assert rows.dtype.names == ("α", "名")
    np.testing.assert_array_equal(rows.rows(1, 3), a[1:3])
    from trumans_vision.release.files import load_npy

    m = load_npy(p, mmap=True)
    assert m.dtype.names == ("α", "名") and float(m["α"][2]) == 5.0


def test_python2_long_shapes_read_like_numpy(tmp_path):
    p = tmp_path / "py2.npy"
    p.write_bytes(_v1(b"{'descr': '<i2', 'fortran_order': False, 'shape': (2L, 3L), }")
                  + np.arange(6, dtype="<i2").tobytes())
    with warnings.catch_warnings(), open(p, "rb") as f:
        warnings.simplefilter("ignore")
        np.lib.format.read_magic(f)
        ref = np.lib.format.read_array_header_1_0(f)
    h = read_npy_header_file(p)
    assert (h.shape, h.fortran_order, h.dtype) == ref == ((2, 3), False, np.dtype("<i2"))
    np.testing.assert_array_equal(safe_load_npy(p), np.arange(6).reshape(2, 3))


def _one_line_naming(excinfo, name):
    msg = str(excinfo.value)
    assert "\n" not in msg and name in msg, msg
    return msg


@pytest.mark.parametrize("version", VERSIONS)
def test_truncated_header_is_a_one_line_data_error_naming_the_file(tmp_path, version):
    full = _write(tmp_path / "full.npy", ARRAYS["f32_c"], version).read_bytes()
    offset = read_npy_header_file(tmp_path / "full.npy").data_offset
    for cut in (3, 7, 9, offset // 2, offset - 1):
        p = tmp_path / f"cut{cut}.npy"
        p.write_bytes(full[:cut])
        for read in (read_npy_header_file, safe_load_npy, lambda q: NpyRows(q).shape):
            with pytest.raises(DataError) as e:
                read(p)
            assert "truncated .npy header" in _one_line_naming(e, f"cut{cut}.npy")


def test_bad_headers_name_the_file(tmp_path):
    cases = {
        "zip.npy": (b"PK\x03\x04" + b"\0" * 60, "not a .npy file"),
        "v4.npy": (b"\x93NUMPY\x04\x00" + b"\0" * 60, "unsupported .npy format version 4.0"),
        "code.npy": (_v1(b"__import__('os').system('x')"), "not a Python literal"),
        "keys.npy": (_v1(b"{'descr': '<f4', 'shape': ()}"), "exactly descr, fortran_order, shape"),
        "shape.npy": (_v1(b"{'descr': '<f4', 'fortran_order': False, 'shape': (-1,)}"), "non-negative"),
        "order.npy": (_v1(b"{'descr': '<f4', 'fortran_order': 0, 'shape': ()}"), "not a bool"),
        "descr.npy": (_v1(b"{'descr': 'nonsense', 'fortran_order': False, 'shape': ()}"), "is not a dtype"),
        "huge.npy": (b"\x93NUMPY\x02\x00" + (1 << 20).to_bytes(4, "little") + b"{" * 64, "not read"),
    }
    for name, (raw, expect) in cases.items():
        (tmp_path / name).write_bytes(raw)
        with pytest.raises(DataError) as e:
            read_npy_header_file(tmp_path / name)
        assert expect in _one_line_naming(e, name)
    with pytest.raises(FileNotFoundError, match="gone.npy"):
        read_npy_header_file(tmp_path / "gone.npy")


def test_is_npy_and_npz_members_use_the_same_reader(tmp_path):
    assert is_npy(b"\x93NUMPY\x01\x00...") and not is_npy(b"\x80\x02}q") and not is_npy(b"")
    p = tmp_path / "z.npz"
    np.savez(p, a=ARRAYS["f64_fortran"], s=ARRAYS["structured"])
    z = safe_load_npz(p)
    np.testing.assert_array_equal(z["a"], ARRAYS["f64_fortran"])
    np.testing.assert_array_equal(z["s"], ARRAYS["structured"])
    with pytest.raises(DataError, match="member.npy: not a .npy file"):
        read_npy_header(io.BytesIO(b"\x80\x02}q\x00."), "member.npy")

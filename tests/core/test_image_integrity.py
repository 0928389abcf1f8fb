"""Every image read is verified: truncated / corrupt JPEG, PNG and EXR files are a DataError naming the
file with the reason, complete files (trailing bytes included) read exactly as OpenCV / OpenImageIO read
them. The references are the decoders themselves: cv2.imread for pixels, OpenImageIO failing on the
same truncated EXR, libjpeg's own damage warning."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from trumans_vision._checks import DataError
from trumans_vision.io import read_exr, read_png16, read_rgb, write_exr
from trumans_vision.io.decode import decode_exr, decode_png16, decode_rgb
from trumans_vision.io.integrity import exr_problem, image_problem, jpeg_problem


def _textured(h=120, w=160, seed=0):
    rng = np.random.default_rng(seed)
    img = (rng.random((h, w, 3)) * 255).astype(np.uint8)
    return cv2.GaussianBlur(img, (5, 5), 1.5)


@pytest.fixture
def jpeg(tmp_path):
    p = tmp_path / "frame.jpg"
    cv2.imwrite(str(p), _textured())
    return p


def test_truncated_jpeg_is_an_error_naming_the_file_not_a_grey_image(jpeg, tmp_path, capfd):
    data = jpeg.read_bytes()
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(data[: len(data) // 3])
    with pytest.raises(DataError, match=r"cut\.jpg: truncated JPEG: no end-of-image marker") as e:
        read_rgb(cut)
    assert "\n" not in str(e.value)
    assert capfd.readouterr().err == ""  # libjpeg's "Premature end of JPEG file" never reaches stderr
    # the reference reader decodes the same file into an image with grey rows: nothing else would notice
    grey = cv2.imread(str(cut))
    assert grey is not None and (grey[-10:] == 128).mean() > 0.9
    capfd.readouterr()


def test_complete_files_read_as_opencv_reads_them_trailing_bytes_allowed(jpeg, tmp_path):
    ref = cv2.cvtColor(cv2.imread(str(jpeg)), cv2.COLOR_BGR2RGB)
    assert np.array_equal(read_rgb(jpeg).permute(1, 2, 0).numpy(), ref)
    padded = tmp_path / "padded.jpg"  # some cameras append bytes after the end marker
    padded.write_bytes(jpeg.read_bytes() + b"\x00" * 700 + b"trailer")
    assert np.array_equal(read_rgb(padded).permute(1, 2, 0).numpy(), ref)
    seg = (np.arange(60 * 80).reshape(60, 80) * 13 % 65535).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "seg.png"), seg)
    (tmp_path / "seg_padded.png").write_bytes((tmp_path / "seg.png").read_bytes() + b"\x00" * 64)
    for name in ("seg.png", "seg_padded.png"):
        assert np.array_equal(read_png16(tmp_path / name), cv2.imread(str(tmp_path / "seg.png"), cv2.IMREAD_UNCHANGED))


def test_end_marker_inside_the_header_does_not_hide_a_truncation(jpeg):
    """An APP segment (EXIF thumbnail, ICC profile) may hold the bytes FF D9; only a marker after the
    start of scan counts, so a file cut inside its image data is still caught."""
    data = jpeg.read_bytes()
    payload = b"Exif\x00\x00" + b"\xff\xd8thumb\xff\xd9" * 4
    app1 = b"\xff\xe1" + (len(payload) + 2).to_bytes(2, "big") + payload
    with_app = data[:2] + app1 + data[2:]
    assert jpeg_problem(with_app) is None
    cut = with_app[: len(with_app) // 2]
    assert b"\xff\xd9" in cut  # a search of the whole file would call this complete
    assert jpeg_problem(cut).startswith("truncated JPEG")
    with pytest.raises(DataError, match="truncated JPEG"):
        decode_rgb(cut, "member.jpg")


def test_corrupt_jpeg_data_is_caught_from_the_decoder(jpeg):
    """Damage inside the scan keeps the end marker; libjpeg warns (on the C stderr) and decodes anyway:
    its warning becomes the error."""
    data = bytearray(jpeg.read_bytes())
    sos = data.find(b"\xff\xda")
    for i in range(sos + 400, sos + 800, 7):
        data[i] ^= 0x5A
    assert image_problem(bytes(data)) is None  # structurally complete
    with pytest.raises(DataError, match=r"flipped\.jpg: corrupt JPEG \(Corrupt JPEG data"):
        decode_rgb(bytes(data), "flipped.jpg")


def test_truncated_png_names_the_missing_iend(tmp_path):
    seg = (np.arange(60 * 80).reshape(60, 80) * 7 % 65535).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "seg.png"), seg)
    data = (tmp_path / "seg.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(DataError, match=r"cut\.png: truncated PNG: no IEND chunk"):
        read_png16(tmp_path / "cut.png")
    with pytest.raises(DataError, match=r"m\.png: truncated PNG"):
        decode_png16(data[:-12], "m.png")
    assert cv2.imread(str(tmp_path / "cut.png"), cv2.IMREAD_UNCHANGED) is None  # the decoder agrees


def test_truncated_exr_gives_the_decoders_reason_not_empty_brackets(tmp_path):
    depth = np.random.default_rng(1).random((40, 50)).astype(np.float32)
    p = write_exr(tmp_path / "d.exr", depth)
    data = p.read_bytes()
    (tmp_path / "cut.exr").write_bytes(data[: int(len(data) * 0.6)])
    with pytest.raises(DataError, match=r"cut\.exr: truncated or corrupt EXR \(.+\)") as e:
        read_exr(tmp_path / "cut.exr")
    assert "()" not in str(e.value)
    with pytest.raises(DataError, match=r"m\.exr: truncated EXR: scanline chunk \d+ of 3 lies past the end"):
        decode_exr(data[: int(len(data) * 0.6)], "m.exr")
    assert np.array_equal(decode_exr(data, "m.exr")[:, :, 0], depth)


@pytest.mark.parametrize("compression, lines", [("none", 1), ("rle", 1), ("zips", 1), ("zip", 16), ("piz", 32),
                                                ("pxr24", 16), ("b44", 32), ("dwaa", 32)])
def test_exr_chunk_table_check_agrees_with_openimageio(tmp_path, compression, lines):
    """Written by OpenImageIO with each compression (chunks of 1 to 32 scanlines): complete files pass,
    every cut that OpenImageIO fails to read is caught by the structural check."""
    import OpenImageIO as oiio

    h, w = 70, 30
    img = np.random.default_rng(2).random((h, w, 3)).astype(np.float32)
    spec = oiio.ImageSpec(w, h, 3, oiio.HALF)
    spec.attribute("compression", compression)
    out = oiio.ImageOutput.create(str(tmp_path / "a.exr"))
    assert out.open(str(tmp_path / "a.exr"), spec) and out.write_image(img)
    out.close()
    data = (tmp_path / "a.exr").read_bytes()
    assert exr_problem(data) is None
    for frac in (0.05, 0.3, 0.7, 0.99):
        cut = data[: int(len(data) * frac)]
        (tmp_path / "cut.exr").write_bytes(cut)
        inp = oiio.ImageInput.open(str(tmp_path / "cut.exr"))
        read = inp.read_image(oiio.FLOAT) if inp is not None else oiio.geterror()  # retrieve the error
        if inp is not None:
            inp.geterror()
            inp.close()
        read = None if isinstance(read, str) else read
        assert read is None  # the decoder's verdict: damaged
        reason = exr_problem(cut)
        assert reason is not None and reason.startswith("truncated EXR"), (frac, reason)
        if "scanline chunk" in reason:
            assert f"of {-(-h // lines)} " in reason


def test_a_benign_decoder_warning_passes_through_to_stderr(jpeg, capfd):
    """libjpeg warns on an unknown JFIF revision but the data is fine: the image decodes and the warning
    reaches stderr as before (only damage warnings become errors)."""
    data = bytearray(jpeg.read_bytes())
    i = data.find(b"JFIF\x00")
    data[i + 5] = 2  # JFIF 2.01
    capfd.readouterr()
    img = decode_rgb(bytes(data), "v.jpg")
    assert capfd.readouterr().err == "Warning: unknown JFIF revision number 2.01\n"
    ref = cv2.cvtColor(cv2.imdecode(np.frombuffer(bytes(data), np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert np.array_equal(img.permute(1, 2, 0).numpy(), ref)

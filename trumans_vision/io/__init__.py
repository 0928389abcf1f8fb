"""File IO: EXR, 16-bit PNG, COCO RLE, OBJ meshes, restricted pickles, ``.npy`` headers, atomic writes and
video decoding (:mod:`trumans_vision.io.video`, imported on use: it needs OpenCV)."""

from .atomic import atomic_write, atomic_write_bytes, atomic_write_text
from .images import read_exr, read_mask, read_png16, read_rgb, write_exr, write_png16
from .npy_header import NpyHeader, is_npy, read_npy_header, read_npy_header_file
from .obj import Mesh, read_mesh, read_obj, write_obj
from .rle import decode_rle, encode_rle, rle_iou
from .safe_pickle import UnsafePickleError, safe_load_npy, safe_load_npz, safe_load_pickle, safe_loads

__all__ = [
    "atomic_write", "atomic_write_bytes", "atomic_write_text",
    "read_exr", "write_exr", "read_png16", "write_png16", "read_rgb", "read_mask",
    "encode_rle", "decode_rle", "rle_iou",
    "Mesh", "read_obj", "read_mesh", "write_obj",
    "safe_load_pickle", "safe_loads", "safe_load_npy", "safe_load_npz", "UnsafePickleError",
    "NpyHeader", "read_npy_header", "read_npy_header_file", "is_npy",
]

"""Mannequins: deterministic stand-ins for the licensed SMPL-X and SMPL files, in their official layouts.

``generate(model_type, gender)`` builds the arrays; :func:`write_mannequins` writes the six files as
``smplx.create`` expects them (``<dir>/smplx/SMPLX_{NEUTRAL,MALE,FEMALE}.npz`` and
``<dir>/smpl/SMPL_{NEUTRAL,MALE,FEMALE}.pkl``, a plain pickle of numpy arrays since smplx reads SMPL
only from ``.pkl``); :func:`mannequin_dir` returns a cached copy (generated on first use).

Geometry: SMPL T-pose convention (metres, y up, facing +z, the body's left at +x, pelvis joint at
the origin, soles at y = -0.93, 1.70 m tall). The body is one closed genus-0 surface, meshed from an
implicit body (:mod:`._sdf`) with finer hands, exactly mirror-symmetric. Counts:

* SMPL: 6890 vertices, 13776 faces (F = 2V - 4: one closed genus-0 surface), 24 joints.
* SMPL-X: 10475 vertices, 20908 faces, 55 joints: the body (9368 vertices, 18732 faces) plus two
  closed eyeballs (546 vertices, 1088 faces each); F = 2V - 42 leaves no closed surface using all
  vertices, so the last 15 vertices (10460-10474) are referenced by no face and sit inside the head,
  skinned to the head joint.

Both share the skeleton (joints 0-21), the shape space (analytic fields, :mod:`._shape`) and the rest
surface (SMPL-X is finer), so copying the 22 shared joints' pose between them gives nearly the same
body. Vertices at the indices of ``smplx.vertex_ids`` (nose, eyes, ears, toes, heels, fingertips) sit
at those body places. Pose blend shapes (posedirs) are zero; shapedirs hold 10 shape components (and
10 expression components for SMPL-X).

The steps: :mod:`._surface` meshes the implicit body, :mod:`._geometry` orders the vertices and adds
eyes, landmarks and shape fields, :mod:`._rig` the skinning, joint regressor and hand bases; this
module assembles the files and keeps the cache, whose folder name hashes every source listed in
:data:`GENERATOR_SOURCES`.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import os
import pickle
import shutil
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

from . import _rig, _shape
from . import skeleton as sk
from ._geometry import geometry

__all__ = ["generate", "write_mannequins", "mannequin_dir", "MANNEQUIN_VERSION", "COUNTS", "GENDERS",
           "model_filename", "cache_root"]

MANNEQUIN_VERSION = 1
GENDERS = ("neutral", "male", "female")
COUNTS = {"smplx": (10475, 20908, 55), "smpl": (6890, 13776, 24)}
_ROOT_PARENT = 2 ** 32 - 1
# every module whose code shapes the files: their sources key the cache folder (generator_digest)
GENERATOR_SOURCES = ("mannequin.py", "_geometry.py", "_surface.py", "_rig.py", "_sdf.py", "_mesh.py", "_shape.py",
                     "skeleton.py")
_log = logging.getLogger(__name__)


def model_filename(model_type: str, gender: str) -> str:
    """``SMPLX_NEUTRAL.npz`` / ``SMPL_MALE.pkl`` ... (the names ``smplx.create`` looks for)."""
    return f"SMPLX_{gender.upper()}.npz" if model_type == "smplx" else f"SMPL_{gender.upper()}.pkl"


def generate(model_type: str = "smplx", gender: str = "neutral") -> dict[str, np.ndarray]:
    """Arrays of one mannequin file in the official layout (float32 / int64), keys as smplx reads them."""
    from .._checks import check_choice

    check_choice("model_type", model_type, ("smplx", "smpl"))
    check_choice("gender", gender, GENDERS)
    geo = geometry(model_type)
    nv, _, nj = COUNTS[model_type]
    verts = geo["verts"] + geo["shapedirs"] @ _shape.GENDER_BETAS[gender]
    shapedirs = geo["shapedirs"]
    if model_type == "smplx":
        shapedirs = np.concatenate([shapedirs, geo["exprdirs"]], axis=2)
    reg = geo["J_regressor"]
    par = sk.parents(model_type)
    kin = np.stack([np.where(par < 0, _ROOT_PARENT, par), np.arange(nj)]).astype(np.int64)
    npose = (nj - 1) * 9
    out = {
        "v_template": verts.astype(np.float32),
        "f": geo["faces"].astype(np.int32 if model_type == "smplx" else np.uint32),
        "shapedirs": shapedirs.astype(np.float32),
        "posedirs": np.zeros((nv, 3, npose), dtype=np.float32),
        "J_regressor": reg.astype(np.float32),
        "kintree_table": kin,
        "weights": geo["weights"].astype(np.float32),
    }
    if model_type == "smplx":
        bl, br, ml, mr = _rig.hand_pca()
        out.update(hands_componentsl=bl.astype(np.float32), hands_componentsr=br.astype(np.float32),
                   hands_meanl=ml.astype(np.float32), hands_meanr=mr.astype(np.float32),
                   lmk_faces_idx=geo["lmk_faces_idx"], lmk_bary_coords=geo["lmk_bary_coords"],
                   dynamic_lmk_faces_idx=geo["dynamic_lmk_faces_idx"],
                   dynamic_lmk_bary_coords=geo["dynamic_lmk_bary_coords"])
    else:
        out.update(J=(reg @ verts).astype(np.float32), vert_sym_idxs=geo["mirror"].astype(np.int64),
                   bs_style="lbs", bs_type="lrotmin")
    out["mannequin_version"] = np.array(MANNEQUIN_VERSION, dtype=np.int64)
    out["flip_map"] = geo["mirror"].astype(np.int64)
    return out


# ---------------------------------------------------------------- files and cache
def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """A compressed .npz with fixed zip timestamps, so the bytes are the same on every run."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for k, v in arrays.items():
            info = zipfile.ZipInfo(k + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            b = io.BytesIO()
            np.lib.format.write_array(b, np.asarray(v), allow_pickle=False)
            zf.writestr(info, b.getvalue(), compresslevel=6)
    return buf.getvalue()


def _pkl_bytes(arrays: dict) -> bytes:
    return pickle.dumps(dict(arrays), protocol=2)


def write_mannequins(out_dir: str | Path, *, use_cache: bool = True) -> dict[str, Path]:
    """Write the six mannequin files under ``out_dir`` in the layout ``smplx.create(out_dir, ...)`` reads.

    Returns ``{"smplx/neutral": Path(".../smplx/SMPLX_NEUTRAL.npz"), ..., "smpl/female": ...}``.
    Every file is written to a temporary name and renamed; the bytes are identical on every run, so
    with ``use_cache`` the files are copied from a complete cache of this generator version when
    there is one (see :func:`mannequin_dir`) instead of being generated again.
    """
    from ..io import atomic_write_bytes

    out_dir = Path(out_dir)
    cached = _cache_folder()
    from_cache = use_cache and _complete(cached) and cached.resolve() != out_dir.resolve()
    paths = {}
    for model_type in ("smplx", "smpl"):
        for gender in GENDERS:
            rel = Path(model_type) / model_filename(model_type, gender)
            if from_cache:
                data = (cached / rel).read_bytes()
            else:
                arrays = generate(model_type, gender)
                data = _npz_bytes(arrays) if model_type == "smplx" else _pkl_bytes(arrays)
            atomic_write_bytes(out_dir / rel, data)
            paths[f"{model_type}/{gender}"] = out_dir / rel
    return paths


def generator_digest() -> str:
    """Short hash of the generator's source files: a cache made by other code is never reused."""
    h = hashlib.sha256(str(MANNEQUIN_VERSION).encode())
    here = Path(__file__).resolve().parent
    for name in GENERATOR_SOURCES:
        h.update((here / name).read_bytes())
    return h.hexdigest()[:10]


def _cache_folder() -> Path:
    return cache_root() / f"mannequins-v{MANNEQUIN_VERSION}-{generator_digest()}"


def cache_root() -> Path:
    """$TRUMANS_VISION_CACHE, else $XDG_CACHE_HOME/trumans_vision, else ~/.cache/trumans_vision."""
    if os.environ.get("TRUMANS_VISION_CACHE"):
        return Path(os.environ["TRUMANS_VISION_CACHE"]).expanduser()
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]).expanduser() / "trumans_vision"
    return Path.home() / ".cache" / "trumans_vision"


def _complete(d: Path) -> bool:
    return all((d / m / model_filename(m, g)).is_file() for m in ("smplx", "smpl") for g in GENDERS)


def mannequin_dir() -> Path:
    """The cached mannequin folder (``<cache>/mannequins-v<N>-<source hash>``), generated on first use.

    Usable as ``smplx.create(mannequin_dir(), model_type="smplx", ...)``. Generation writes into a
    temporary folder that is renamed into place under a file lock, so concurrent first uses (data
    loader workers, parallel test runs) generate once and never see a partial folder.
    """
    final = _cache_folder()
    if _complete(final):
        return final
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        if not os.access(final.parent, os.W_OK):
            raise PermissionError(f"{final.parent} is not writable")
    except OSError as e:  # read-only home: fall back to a per-user temporary folder
        fallback = Path(tempfile.gettempdir()) / f"trumans_vision-{os.getuid() if hasattr(os, 'getuid') else 0}"
        _log.warning("cannot use the cache folder (%s); using %s", e, fallback)
        final = fallback / final.name
        if _complete(final):
            return final
        final.parent.mkdir(parents=True, exist_ok=True)
    with _lock(final.parent / ".mannequins.lock"):  # one process generates, the others wait for it
        if _complete(final):
            return final
        _log.info("generating the mannequin body models in %s (once, about ten seconds)", final)
        tmp = Path(tempfile.mkdtemp(prefix=".mannequins-", dir=final.parent))
        try:
            t0 = time.perf_counter()
            write_mannequins(tmp, use_cache=False)
            (tmp / "README.txt").write_text(
                "trumans-vision mannequin body models (generated, NOT the licensed SMPL/SMPL-X models).\n"
                f"version {MANNEQUIN_VERSION}, generated in {time.perf_counter() - t0:.1f} s\n")
            if final.exists():  # an incomplete leftover
                shutil.rmtree(final, ignore_errors=True)
            os.rename(tmp, final)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    return final


@contextlib.contextmanager
def _lock(path: Path):
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: rely on the atomic rename alone
        yield
        return
    with open(path, "a+") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def file_digest(path: str | Path) -> str:
    """sha256 of a file (used to check that generation is byte-for-byte deterministic)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()

"""What one regeneration job is asked to do: :class:`RenderSettings`, checked once, where it is made.

:func:`~trumans_vision.renderers.job.render_release` takes a ``RenderSettings`` (``settings=``) or its fields
as keywords and builds one; the CLI (``trumans-vision render``) builds one from its arguments. Every field is
checked here, in ``__post_init__``, with one-line :class:`~trumans_vision._checks.UsageError` messages naming
the field; a wrong type is a ``TypeError``. The object is frozen: change a field with
``dataclasses.replace(settings, every=2)``, which checks again.

Fields that change the outputs are recorded in the manifest header
(:func:`~trumans_vision.renderers.manifest.job_header`) and compared when a run resumes; the others
(``progress``, ``device``, ``compile``, ``writers``, ``body_chunk``, ``segments``, ``shard``) say how and which
part of the job runs. A new setting is a new field with a default (and, if it changes the files, a header entry written
only when it differs from the default, so outputs made before it still resume): no signature changes.

Example::

    from trumans_vision.renderers import RenderSettings, render_release

    s = RenderSettings(views="follow,orbit:2", modalities="rgb,depth", every=4, scale=0.5)
    render_release("Data_release", "rendered", settings=s)
    render_release("Data_release", "rendered", views="follow,orbit:2", modalities=("rgb", "depth"),
                   every=4, scale=0.5)                                           # the same run
"""

from __future__ import annotations

import functools
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch

from trumans_vision._checks import UsageError, check_choice
from trumans_vision.contact.sdf import DEFAULT_CLAMP, DEFAULT_THRESHOLD

from .outputs import MODALITIES

__all__ = ["RenderSettings"]


def _real(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name}: expected a number, got {type(value).__name__}")
    return float(value)


def _count(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name}: expected an integer, got {type(value).__name__}")
    return int(value)


@dataclass(frozen=True)
class RenderSettings:
    """Every setting of one regeneration job (what :func:`render_release` takes besides the two folders).

    Attributes:
        views: comma list of ``follow``, ``ego``, ``orbit:N``, ``file:PATH``.
        modalities: subset of :data:`.outputs.MODALITIES`, a sequence or a comma string (duplicates dropped, order kept;
            stored as a tuple).
        contact: also write the contact arrays (labels = signed distance < ``threshold``; distances
            clamped to [-clamp, clamp] m, float16).
        threshold: contact threshold on the signed distance, metres, inside (-clamp, clamp).
        clamp: stored signed distances clamp, metres, > 0.
        every: render every K-th frame of each segment (local index 0, K, 2K, ...), K >= 1.
        segments: segment names to render (default all, in release order); a string is one name.
        shard: (i, N) or ``"i/N"``: render shard i of N of the selection, dealt by frame counts (default None:
            RANK/WORLD_SIZE, else Slurm's SLURM_PROCID/SLURM_NTASKS and array task ids, read when the job
            runs; see :mod:`.work_split`).
        rotation: chair-matrix reading passed to TrumansRelease (``official`` or ``column``).
        scale: image scale for every view in (0, 4] (K scaled, image size rounded; the follow video frame is
            resized with area averaging), e.g. 0.25 for quick previews and tests.
        body_model: a ``trumans_vision.body.BodyModel`` (default MALE SMPL-X, as the official code,
            from ``model_path`` and with ``flat_hand_mean``); it poses the body, gives the follow and
            ego cameras their rest joints, and is recorded in the manifest.
        model_path: SMPL-X model file or folder for the default body model (else
            ``$TRUMANS_VISION_BODY_MODELS``, else the mannequins).
        flat_hand_mean: read the released hand poses relative to the flat hand (True, the official
            Blender add-on and the data; see docs/DESIGN.md) or to the model's mean hand (False).
        appearance: a :class:`~trumans_vision.renderers.appearance.AppearanceOptions` (textured scenes,
            body palette / texture, room light) for the RGB of the non-follow views; None or the defaults
            render flat Lambert colours. Recorded in the manifest (header and per segment).
        progress: show a tqdm bar.
        device: where body posing, rasterization, shading and contact run (``"cpu"``, ``"cuda"``, ...);
            stored as a ``torch.device``.
        compile: rasterize and shade through ``torch.compile`` kernels (CPU inductor, CUDA when ``device`` is
            one): the same depth, face ids and segmentation, RGB and normals within 1/255 and float32
            rounding, contact untouched; compiled once per process and cached on disk
            (:mod:`.compiling`); without a working compiler the eager path runs (one logged warning). Not
            recorded in the manifest (like ``device``).
        writers: writer threads for encoding + fsync (0: write inline).
        body_chunk: frames posed per body-model call, >= 1 (also the chunk the SMPL fit works on).
        smpl_fit: also fit SMPL (pose, betas, transl) to every rendered frame's SMPL-X mesh
            (:mod:`trumans_vision.body.fit`) and, with ``contact``, compute SMPL contact from the fitted mesh
            (same rule and threshold); stored as ``smpl.*`` rows of the segment arrays. Needs the SMPL file
            of the same gender beside the SMPL-X one (``<dir>/smpl/`` next to ``<dir>/smplx/``); recorded in
            the manifest (``smpl_fit``: SMPL model, correspondence, fit settings).
        intrinsics: the follow (video) view's intrinsics: an intrinsics file (``trumans-vision calibrate``'s
            JSON, ``{"K": 3x3}``, fx/fy/cx/cy or a bare 3x3 list; :mod:`trumans_vision.intrinsics`) or a 3x3
            K; stored as the path string or a tuple of rows. None (default): the 76-degree guess. Recorded
            in the manifest (``follow_intrinsics``: the K and where it came from) only when given.
    """

    views: str = "follow,ego,orbit:4"
    modalities: Sequence[str] | str = ("rgb", "depth", "seg")
    contact: bool = True
    threshold: float = DEFAULT_THRESHOLD
    clamp: float = DEFAULT_CLAMP
    every: int = 1
    segments: Sequence[str] | str | None = None
    shard: tuple[int, int] | str | None = None
    rotation: str = "official"
    scale: float = 1.0
    body_model: object | None = None
    model_path: str | Path | None = None
    flat_hand_mean: bool = True
    appearance: object | None = None
    progress: bool = True
    device: str | torch.device = "cpu"
    compile: bool = False
    writers: int = 2
    body_chunk: int = 16
    smpl_fit: bool = False
    intrinsics: str | Path | Sequence | None = None

    def __post_init__(self):
        from trumans_vision.release.conventions import ROTATION_CONVENTIONS

        def put(name, value):  # frozen: the checks store the normalised value once
            object.__setattr__(self, name, value)

        mods = self.modalities
        if isinstance(mods, str):
            mods = [m.strip() for m in mods.split(",") if m.strip()]
        put("modalities", tuple(dict.fromkeys(mods)))
        for m in self.modalities:
            check_choice("modalities", m, MODALITIES)
        put("contact", bool(self.contact))
        if not self.modalities and not self.contact:
            raise UsageError("modalities: nothing to render (no modality and no contact)")
        every, clamp, threshold, scale = self.every, self.clamp, self.threshold, self.scale  # as given: messages
        if _count("every", every) < 1:
            raise UsageError(f"every: expected a positive frame step, got {every}")
        c = _real("clamp", clamp)
        if not 0 < c:
            raise UsageError(f"clamp: expected a positive distance in metres, got {clamp}")
        if not -c < _real("threshold", threshold) < c:
            raise UsageError(f"threshold: expected a value inside (-{clamp}, {clamp}) m (the stored clamp), "
                             f"got {threshold}")
        if not 0 < _real("scale", scale) <= 4:
            raise UsageError(f"scale: expected a factor in (0, 4], got {scale}")
        put("every", int(every))
        put("clamp", c)
        put("threshold", float(threshold))
        put("scale", float(scale))
        put("views", str(self.views))
        _ = self.view_specs  # parse (and check) the views once; cached
        put("shard", _shard(self.shard))
        if self.segments is not None:
            put("segments", (self.segments,) if isinstance(self.segments, str) else tuple(self.segments))
        check_choice("rotation", self.rotation, ROTATION_CONVENTIONS)
        put("flat_hand_mean", bool(self.flat_hand_mean))
        put("progress", bool(self.progress))
        put("device", _device(self.device))
        if not isinstance(self.compile, bool):
            raise TypeError(f"compile: expected True or False, got {type(self.compile).__name__}")
        if _count("writers", self.writers) < 0:
            raise UsageError(f"writers: expected a count >= 0, got {self.writers}")
        if _count("body_chunk", self.body_chunk) < 1:
            raise UsageError(f"body_chunk: expected a positive frame count, got {self.body_chunk}")
        put("smpl_fit", bool(self.smpl_fit))
        put("writers", int(self.writers))
        put("body_chunk", int(self.body_chunk))
        if self.intrinsics is not None:
            if isinstance(self.intrinsics, (str, Path)):
                put("intrinsics", str(self.intrinsics))
            else:
                try:
                    put("intrinsics", tuple(tuple(float(x) for x in row) for row in self.intrinsics))
                except (TypeError, ValueError):
                    raise UsageError(f"intrinsics: expected a file or a 3x3 K, got {self.intrinsics!r}") from None
            _ = self.follow_intrinsics  # read (and check) the file once; cached
        if self.appearance is not None:
            from .appearance import AppearanceOptions

            if not isinstance(self.appearance, AppearanceOptions):
                raise TypeError(f"appearance: expected AppearanceOptions or None, got {type(self.appearance).__name__}")

    # ------------------------------------------------------------------------------------- derived
    @functools.cached_property
    def view_specs(self) -> tuple:
        """The parsed ``views``: ``trumans_vision.cameras.ViewSpec`` per comma item."""
        from trumans_vision.cameras import parse_views

        return tuple(parse_views(self.views))

    @functools.cached_property
    def follow_intrinsics(self) -> tuple | None:
        """(K (3, 3) float64, source record) of the follow view from :attr:`intrinsics`, or None (the
        76-degree guess). The record: ``{"kind": "calibrate" | "file", "file", "sha256", ...}`` for a file
        (:func:`trumans_vision.intrinsics.read_intrinsics`), ``{"kind": "given"}`` for a K."""
        if self.intrinsics is None:
            return None
        from trumans_vision._checks import DataError
        from trumans_vision.cameras import DEFAULT_IMAGE_SIZE
        from trumans_vision.intrinsics import check_K, read_intrinsics

        if isinstance(self.intrinsics, str):
            return read_intrinsics(self.intrinsics, image_size=DEFAULT_IMAGE_SIZE)
        try:
            return check_K(self.intrinsics, "intrinsics", DEFAULT_IMAGE_SIZE), {"kind": "given"}
        except DataError as e:
            raise UsageError(str(e)) from None

    @property
    def view_names(self) -> list[str]:
        """Output view names in order (``follow``, ``ego``, ``orbit_0``, ..., ``file_<stem>``)."""
        return [n for v in self.view_specs for n in v.names]

    @property
    def active_appearance(self):
        """``appearance`` when it changes the RGB, else None (None and the defaults render alike)."""
        a = self.appearance
        return None if a is None or a.is_default else a

    def select(self, segments: Sequence) -> list:
        """The release's ``segments`` (objects with ``.name``) this job renders, in release order: all, or
        those named by :attr:`segments` (an unknown name is a UsageError listing a few known ones)."""
        if not self.segments:
            return list(segments)
        known = {s.name: s for s in segments}
        for name in self.segments:
            if name not in known:
                raise UsageError(f"segments: unknown segment {name!r}; the release has {len(known)} "
                                 f"(e.g. {', '.join(list(known)[:3])})")
        wanted = set(self.segments)
        return [s for s in segments if s.name in wanted]

    def resolved_shard(self) -> tuple[int, int]:
        """:attr:`shard`, else the shard of this process from torchrun's or Slurm's variables."""
        from .work_split import shard_from_env

        return shard_from_env() if self.shard is None else self.shard


def _shard(shard) -> tuple[int, int] | None:
    if shard is None:
        return None
    if isinstance(shard, str):
        from .work_split import parse_shard

        return parse_shard(shard)
    try:
        i, n = (_count("shard", x) for x in shard)
    except (TypeError, ValueError):
        raise UsageError(f"shard: expected (i, N) or 'i/N' (e.g. 0/2), got {shard!r}") from None
    if not (n >= 1 and 0 <= i < n):
        raise UsageError(f"shard: expected 0 <= i < N, got {shard!r}")
    return i, n


def _device(device) -> torch.device:
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise UsageError(f"device: expected a torch device such as cpu, cuda or cuda:1, got {device!r}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise UsageError(f"device: {dev} asked but torch sees no CUDA device")
    return dev

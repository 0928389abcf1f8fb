"""What the checker produces: :class:`FrameResult` per checked frame and the :class:`Report` over them
(shared by :mod:`.run`, which fills them, and :mod:`.report`, which writes them out)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from . import scores as S

__all__ = ["FrameResult", "Report", "frame_dict"]


@dataclass
class FrameResult:
    """Scores, raw measurements, notes and pictures of one checked frame."""

    key: str
    dataset: str
    sequence: str
    frame: int
    view: str
    scores: dict = field(default_factory=dict)  # name -> float in [0, 1] or None (not measurable)
    raw: dict = field(default_factory=dict)  # name -> raw measurement (see SCORES[name].raw_unit)
    notes: list = field(default_factory=list)
    pictures: dict = field(default_factory=dict)  # picture name -> path relative to the report folder
    instances: list = field(default_factory=list)  # [{"id", "name", "class", "colour"}]

    @property
    def flagged(self) -> list[str]:
        """Names of the scores below their threshold."""
        return [k for k, v in self.scores.items() if v is not None and v < S.SCORES[k].threshold]

    @property
    def margin(self) -> float:
        """min over measured scores of (score - threshold): negative when flagged; frames sort by it."""
        m = [v - S.SCORES[k].threshold for k, v in self.scores.items() if v is not None]
        return min(m) if m else math.inf

    @property
    def title(self) -> str:
        v = f" / {self.view}" if self.view else ""
        return f"{self.dataset} {self.sequence} #{self.frame}{v}"


@dataclass
class Report:
    """The checker's result: every frame's scores, worst first, and where the report was written."""

    out_dir: Path
    frames: list[FrameResult]
    index_html: Path | None = None
    scores_json: Path | None = None

    def worst(self, score: str | None = None, n: int | None = None) -> list[FrameResult]:
        """Frames sorted worst first, by one score (frames without it last) or by the overall margin."""
        if score is None:
            out = sorted(self.frames, key=lambda f: f.margin)
        else:
            def key(f):
                v = f.scores.get(score)
                return (v is None, v if v is not None else 0.0)
            out = sorted(self.frames, key=key)
        return out[:n] if n is not None else out

    def rank(self, key: str, score: str) -> int:
        """0-based rank of frame ``key`` among the frames sorted worst first by ``score``."""
        return [f.key for f in self.worst(score)].index(key)

    def below(self, value: float) -> list[tuple[str, str, float]]:
        """(frame key, score name, value) for every score of every frame below ``value``."""
        return [(f.key, k, v) for f in self.frames for k, v in f.scores.items() if v is not None and v < value]

    def flagged(self) -> list[FrameResult]:
        return [f for f in self.worst() if f.flagged]


def frame_dict(r: FrameResult) -> dict:
    d = asdict(r)
    d["flagged"] = r.flagged
    d["margin"] = None if math.isinf(r.margin) else r.margin
    return d

"""The visual label checker: overlays, consistency scores, flagged frames and an HTML report.

``run_check(samples, out_dir)`` scores any iterable of schema samples (:mod:`trumans_vision.sample`),
draws each frame's labels over its image and writes ``out_dir/index.html`` (worst frames first) and
``out_dir/scores.json``. The scores, what each measures and its threshold are in :data:`SCORES`.
"""

from .run import FrameResult, Report, check_sample, run_check
from .scores import SCORES, ScoreSpec

__all__ = ["run_check", "check_sample", "Report", "FrameResult", "SCORES", "ScoreSpec"]

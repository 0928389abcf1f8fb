"""Training: exact-ratio mixing, reference estimators, recipes, train and eval loops.

Import as ``trumans_vision.train``. Only the sampler is imported eagerly; the rest lives in submodules
(``trumans_vision.train.models``, ``.recipe``, ``.loop``, ``.eval``) and pulls torch in when used.
"""

from trumans_vision.train.mixing import RatioBatchSampler, exact_counts, parse_ratios

__all__ = ["RatioBatchSampler", "exact_counts", "parse_ratios"]

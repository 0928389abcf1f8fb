"""One ``__repr__`` shape for every dataset (torchvision's)::

    Dataset PW3D
        Number of datapoints: 9
        Root location: /data/3DPW
        Split: test
        body_model: smpl
"""

from __future__ import annotations

__all__ = ["dataset_repr"]


def dataset_repr(ds, **options) -> str:
    """``Dataset <Name>`` then the number of samples, root, split and the key ``options``, one per line."""
    lines = [f"Dataset {type(ds).__name__}", f"    Number of datapoints: {len(ds)}", f"    Root location: {ds.root}",
             f"    Split: {ds.split}"]
    lines += [f"    {k}: {v}" for k, v in options.items()]
    return "\n".join(lines)

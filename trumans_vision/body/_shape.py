"""Analytic shape and expression displacement fields of the mannequins.

Each field is a function of the rest position (and the smooth implicit-surface normal), so SMPL and
SMPL-X mannequins share one shape space: the same betas move the same body places the same way.
All fields are mirror-symmetric: d(-x, y, z) = (-dx, dy, dz).
"""

from __future__ import annotations

import numpy as np

from . import skeleton as sk

__all__ = ["shape_fields", "expression_fields", "GENDER_BETAS", "NUM_SHAPE", "NUM_EXPRESSION"]

NUM_SHAPE = 10
NUM_EXPRESSION = 10

# gender templates = neutral template + shape fields with these coefficients
GENDER_BETAS = {
    "neutral": np.zeros(NUM_SHAPE),
    "male": np.array([0.8, 0.1, 0.0, 0.0, 0.8, -0.3, 0.0, 0.3, 0.0, -0.2]),
    "female": np.array([-0.8, 0.0, 0.0, 0.0, -0.7, 1.0, 0.0, -0.3, -0.1, 0.8]),
}


def _ss(e0, e1, v):
    t = np.clip((v - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _band(v, a, b, c, d):
    """Smooth trapezoid: 0 below a, 1 on [b, c], 0 above d."""
    return _ss(a, b, v) * (1.0 - _ss(c, d, v))


def shape_fields(x: np.ndarray, normals: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Shape components (N, 3, 10) float64 metres per unit beta at rest points ``x`` (N, 3).

    0 height (+6.8 cm), 1 girth (+15 % of the local radius), 2 torso length, 3 leg length,
    4 shoulder width, 5 hip width, 6 belly, 7 arm length, 8 head size, 9 chest depth.
    """
    X, Y, Z = x[:, 0], x[:, 1], x[:, 2]
    ax, sx = np.abs(X), np.sign(X)
    nz = np.maximum(normals[:, 2], 0.0)
    zero = np.zeros_like(X)
    d = np.zeros((len(x), 3, NUM_SHAPE))
    d[:, :, 0] = 0.04 * np.stack([0.25 * X, Y, 0.25 * Z], 1)
    head_c = np.array([0.0, 0.66, 0.015])
    rh = np.linalg.norm(x - head_c, axis=1)
    d[:, :, 1] = (0.15 * radius * (1.0 - 0.6 * (1.0 - _ss(0.11, 0.17, rh))))[:, None] * normals
    d[:, :, 2] = np.stack([zero, 0.04 * _ss(-0.05, 0.50, Y), zero], 1)
    leg = _ss(-0.05, sk.FLOOR_Y, Y)  # 0 at the hips, 1 at the soles
    d[:, :, 3] = np.stack([zero, -0.05 * leg, zero], 1)
    d[:, :, 4] = np.stack([0.03 * sx * _ss(0.02, 0.20, ax) * _ss(0.25, 0.40, Y), zero, zero], 1)
    d[:, :, 5] = np.stack([0.025 * sx * _ss(0.0, 0.12, ax) * _band(Y, -0.45, -0.25, 0.05, 0.25), zero, zero], 1)
    d[:, :, 6] = np.stack([zero, zero, 0.035 * nz ** 2 * _band(Y, -0.10, 0.02, 0.18, 0.30)
                           * (1.0 - _ss(0.08, 0.17, ax))], 1)
    d[:, :, 7] = np.stack([0.03 * sx * _ss(0.20, 0.70, ax) * _ss(0.30, 0.36, Y), zero, zero], 1)
    d[:, :, 8] = 0.1 * (x - head_c) * (1.0 - _ss(0.11, 0.17, rh))[:, None]
    d[:, :, 9] = np.stack([zero, zero, 0.025 * nz * _band(Y, 0.18, 0.26, 0.36, 0.44)
                           * (1.0 - _ss(0.12, 0.20, ax))], 1)
    return d


def _gauss(x, c, s):
    c = np.asarray(c, dtype=np.float64)
    cm = c * np.array([-1.0, 1.0, 1.0])
    g = np.exp(-((x - c) ** 2).sum(1) / (2 * s * s))
    if c[0] != 0.0:
        g = g + np.exp(-((x - cm) ** 2).sum(1) / (2 * s * s))
    return g


def expression_fields(x: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Expression components (N, 3, 10) float64: local face displacements (about 1 cm per unit)."""
    X = x[:, 0]
    sx = np.sign(X)
    zero = np.zeros_like(X)
    front = np.maximum(normals[:, 2], 0.0)
    e = np.zeros((len(x), 3, NUM_EXPRESSION))
    g = _gauss(x, (0.0, 0.585, 0.07), 0.025) * front
    e[:, :, 0] = np.stack([zero, -0.010 * g, zero], 1)                      # jaw drop
    g = _gauss(x, (0.025, 0.615, 0.085), 0.012)
    e[:, :, 1] = np.stack([0.004 * sx * g, 0.006 * g, -0.003 * g], 1)     # smile
    g = _gauss(x, (0.03, 0.712, 0.088), 0.015)
    e[:, :, 2] = np.stack([zero, 0.006 * g, zero], 1)                      # brows up
    g = _gauss(x, (0.045, 0.64, 0.075), 0.018)
    e[:, :, 3] = 0.006 * g[:, None] * normals                              # cheeks puff
    g = _gauss(x, (0.0, 0.615, 0.095), 0.012)
    e[:, :, 4] = np.stack([zero, zero, 0.007 * g], 1)                      # pucker
    g = _gauss(x, (0.032, 0.672, 0.092), 0.010)
    e[:, :, 5] = np.stack([zero, 0.003 * g, -0.002 * g], 1)                # squint
    g = _gauss(x, (0.0, 0.665, 0.11), 0.012)
    e[:, :, 6] = np.stack([zero, 0.004 * g, -0.002 * g], 1)                # nose wrinkle
    g = _gauss(x, (0.02, 0.705, 0.093), 0.012)
    e[:, :, 7] = np.stack([-0.003 * sx * g, -0.004 * g, zero], 1)         # frown
    g = _gauss(x, (0.028, 0.612, 0.085), 0.012)
    e[:, :, 8] = np.stack([0.006 * sx * g, zero, zero], 1)                 # mouth wide
    g = _gauss(x, (0.0, 0.600, 0.092), 0.010)
    e[:, :, 9] = np.stack([zero, -0.005 * g, 0.002 * g], 1)                # lower lip down
    return e

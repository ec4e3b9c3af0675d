"""Smooth, orientation-preserving space warps applied to vertex positions.

Each warp is a diffeomorphism for the parameter ranges the generator draws (argued per
function), so no face can collapse to zero area and winding stays outward. All act on the
local frame of a primitive, whose long axis is z.
"""

from __future__ import annotations

import numpy as np


def _z_range(v: np.ndarray) -> tuple[float, float]:
    lo, hi = float(v[:, 2].min()), float(v[:, 2].max())
    return lo, max(hi - lo, 1e-12)


def twist(v: np.ndarray, turns_per_unit: float) -> np.ndarray:
    """Rotate each z-slice about the z axis by ``2*pi*turns_per_unit*z`` (a rotation per slice
    is bijective for any rate)."""
    a = 2.0 * np.pi * turns_per_unit * v[:, 2]
    c, s = np.cos(a), np.sin(a)
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]], -1)


def taper(v: np.ndarray, end_scale: float) -> np.ndarray:
    """Scale x,y linearly from 1 at the bottom to ``end_scale`` (> 0) at the top."""
    if end_scale <= 0:
        raise ValueError(f"taper end_scale must be > 0, got {end_scale!r}")
    lo, length = _z_range(v)
    s = 1.0 + (end_scale - 1.0) * (v[:, 2] - lo) / length
    return np.stack([v[:, 0] * s, v[:, 1] * s, v[:, 2]], -1)


def max_bend_angle(v: np.ndarray, margin: float = 1.5) -> float:
    """Largest bend angle whose radius stays ``margin`` times beyond the shape (no folding)."""
    _, length = _z_range(v)
    reach = max(float(np.abs(v[:, 0]).max()), 1e-6)
    return length / (margin * reach)


def bend(v: np.ndarray, angle: float) -> np.ndarray:
    """Bend the z axis into a circular arc of ``angle`` radians (towards +x) in the x-z plane.

    With radius rho = length/angle, the point (x, z) goes to polar coordinates
    (rho - x, (z - zc)/rho) around the centre of curvature; bijective while rho > max x,
    which ``max_bend_angle`` guarantees.
    """
    if angle < 0:
        raise ValueError(
            f"bend angle must be >= 0 (rotate the shape to bend the other way), got {angle!r}"
        )
    if angle < 1e-9:
        return v.copy()
    lo, length = _z_range(v)
    rho = length / angle
    if np.any(v[:, 0] >= rho):
        raise ValueError("bend angle too large: the shape would fold over itself")
    zc = lo + 0.5 * length
    th = (v[:, 2] - zc) / rho
    r = rho - v[:, 0]
    return np.stack([rho - r * np.cos(th), v[:, 1], zc + r * np.sin(th)], -1)


def smooth_noise(v: np.ndarray, rng: np.random.Generator, strength: float = 0.5) -> np.ndarray:
    """Add a sum of 1-4 random low-frequency sinusoidal displacement fields.

    Each field is ``a * u * sin(w . x + phase)``; amplitudes are chosen so the summed
    Lipschitz constant sum(a*|w|) equals ``strength`` < 1, which keeps ``x + f(x)`` a
    diffeomorphism (positive Jacobian determinant: no flipped or collapsed faces).
    """
    if not 0.0 <= strength < 1.0:
        raise ValueError(f"noise strength must be in [0, 1), got {strength!r}")
    k = int(rng.integers(1, 5))
    w = rng.normal(size=(k, 3))
    w *= (rng.uniform(2.0, 9.0, size=k) / np.linalg.norm(w, axis=1))[:, None]
    u = rng.normal(size=(k, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    share = rng.dirichlet(np.ones(k)) * strength
    amp = share / np.linalg.norm(w, axis=1)
    phase = rng.uniform(0.0, 2.0 * np.pi, size=k)
    disp = np.sin(v @ w.T + phase) * amp  # [V,k]
    return v + disp @ u

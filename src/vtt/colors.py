"""How member forces are drawn: one colour mapping for every picture of a truss.

Grey at zero force, turning red in compression (lambda > 0, the member pushes its
nodes apart) and blue in tension, saturated at ``force_scale`` newtons. The twin's
offscreen renderer and the browser viewer both draw with it, so a member has the
same colour in a video and on the screen.
"""

from __future__ import annotations

import numpy as np

from vtt.errors import DisplayError

#: Member force drawn fully red (compression) or blue (tension) [N]. A tenth of the
#: 250 N compression limit, about the paper's grasp and node-force set points.
FORCE_SCALE = 25.0

#: RGB in [0, 1] of a member at zero force, at +scale (compression) and at -scale (tension).
ZERO_RGB = (0.6, 0.6, 0.6)
COMPRESSION_RGB = (0.9, 0.05, 0.05)
TENSION_RGB = (0.05, 0.2, 0.95)


def check_force_scale(force_scale: float) -> float:
    """``force_scale`` [N] as a float; refuses a scale that is not a positive number."""
    try:
        scale = float(force_scale)
    except (TypeError, ValueError):
        scale = np.nan
    if not (scale > 0 and np.isfinite(scale)):
        raise DisplayError(f"force_scale must be a finite number > 0 N, got {force_scale!r}")
    return scale


def force_colors(forces: np.ndarray, force_scale: float = FORCE_SCALE) -> np.ndarray:
    """RGBA in [0, 1] per member, shape (M, 4): grey at 0, red at +scale, blue at -scale [N].

    The colour moves linearly from grey to the end colour with |force| / scale.
    """
    scale = check_force_scale(force_scale)
    level = np.clip(np.asarray(forces, dtype=float) / scale, -1.0, 1.0)[:, None]
    zero = np.asarray(ZERO_RGB)
    target = np.where(level > 0, np.asarray(COMPRESSION_RGB), np.asarray(TENSION_RGB))
    rgb = zero + np.abs(level) * (target - zero)
    return np.hstack([rgb, np.ones((len(rgb), 1))])

"""The 3D view's default camera: one that frames given points, as MuJoCo's viewer frames
its model's extent (the centre of what is shown, and far enough back to see all of it).

A pinhole camera at ``position`` looking at ``look_at`` with the vertical field of view
``fov`` [rad] and +z up maps a point p to normalised image coordinates

.. math::

    u = \\frac{(p - c) \\cdot r}{\\tan(f/2)\\,(p - c) \\cdot d}, \\qquad
    v = \\frac{(p - c) \\cdot s}{\\tan(f/2)\\,(p - c) \\cdot d}

with d the unit viewing direction, r = d × z / |d × z| and s = r × d; a point is in a
square frame when |u|, |v| < 1.
"""

from __future__ import annotations

import numpy as np

#: Where the camera looks from, relative to what it frames: in front of the table (+x,
#: the side the slave reaches towards) and above it.
DEFAULT_DIRECTION = (1.0, 0.25, 0.75)
#: The framed points stay inside this fraction of a square frame's half-width.
DEFAULT_FILL = 0.85


def image_coordinates(
    position: np.ndarray, look_at: np.ndarray, fov: float, points: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``points`` (n, 3) [m] in the camera's normalised image coordinates (n, 2), and
    their depth along the viewing direction (n,) [m]."""
    position = np.asarray(position, dtype=float)
    forward = np.asarray(look_at, dtype=float) - position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = np.asarray(points, dtype=float) - position
    depth = rel @ forward
    scale = np.tan(fov / 2) * depth
    return np.stack([rel @ right / scale, rel @ up / scale], axis=1), depth


def frame_points(
    points: np.ndarray,
    fov: float,
    direction: tuple[float, float, float] = DEFAULT_DIRECTION,
    fill: float = DEFAULT_FILL,
) -> tuple[np.ndarray, np.ndarray]:
    """``(position, look_at)`` [m] of a camera looking along ``-direction`` at the centre
    of ``points``' bounding box, as close as it can be with every point inside ``fill``
    of a square frame (field of view ``fov`` [rad], vertical)."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ValueError(f"points must have shape (n, 3), got {pts.shape}")
    if not 0.0 < fov < np.pi:
        raise ValueError(f"fov must lie in (0, pi) rad, got {fov}")
    if not 0.0 < fill <= 1.0:
        raise ValueError(f"fill must lie in (0, 1], got {fill}")
    look_at = (pts.min(axis=0) + pts.max(axis=0)) / 2
    away = np.asarray(direction, dtype=float)
    away /= np.linalg.norm(away)
    radius = float(np.linalg.norm(pts - look_at, axis=1).max())
    lo, hi = 0.0, max(radius, 1e-3) / np.sin(fov * fill / 2) + radius  # hi frames a ball
    for _ in range(40):  # bisection on the distance: fits at hi, not (yet) at lo
        mid = (lo + hi) / 2
        xy, depth = image_coordinates(look_at + mid * away, look_at, fov, pts)
        if (depth > 0).all() and np.abs(xy).max() < fill:
            hi = mid
        else:
            lo = mid
    return look_at + hi * away, look_at

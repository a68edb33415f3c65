"""A payload in libfranka's ``setLoad`` convention (flange frame)."""

from __future__ import annotations

import numpy as np

from haptwin.control.payload import Payload

#: The Franka Hand's TCP in the flange frame: 0.1034 m along z, turned −45° about z.
TCP_OFFSET_M = 0.1034
TCP_YAW_RAD = -np.pi / 4


def flange_load(payload: Payload) -> tuple[float, list[float], list[float]]:
    """(mass [kg], centre of mass in the flange frame [m] (3,), inertia [kg·m²] as 9
    column-major numbers) of ``payload``, which is described in the TCP frame."""
    c, s = np.cos(TCP_YAW_RAD), np.sin(TCP_YAW_RAD)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # TCP axes in flange
    com = rotation @ np.asarray(payload.com) + np.array([0.0, 0.0, TCP_OFFSET_M])
    inertia = rotation @ payload.inertia_matrix @ rotation.T
    return float(payload.mass), com.tolist(), inertia.flatten(order="F").tolist()

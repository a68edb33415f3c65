"""Where the Panda description shipped by ``example-robot-data`` lives on disk.

The robot is never hand-copied: pinocchio (``control.model``) and MuJoCo (``sim.scene``)
both read this one URDF.
"""

from __future__ import annotations

import functools
import importlib.metadata
from pathlib import Path

from haptwin.errors import AssetError

_PANDA_URDF = "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"
_PACKAGE_PREFIX = "package://example-robot-data/"

#: Names of the Panda's seven arm joints, in kinematic order.
ARM_JOINTS: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, 8))
#: The two gripper finger joints; haptwin locks them (rigid hand).
FINGER_JOINTS: tuple[str, ...] = ("panda_finger_joint1", "panda_finger_joint2")
#: Frame on the hand between the fingertips (Franka's default end-effector frame).
TCP_FRAME = "panda_hand_tcp"
#: Link whose parent joint is joint 7: the hand and any payload ride on it.
FLANGE_JOINT = "panda_joint7"


@functools.cache
def panda_urdf_path() -> Path:
    """Absolute path of ``panda.urdf`` from the installed ``example-robot-data``."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise AssetError(
            'example-robot-data is not installed; run pip install -e ".[test]"'
        ) from exc
    path = Path(str(dist.locate_file(_PANDA_URDF)))
    if not path.is_file():
        raise AssetError(f"Panda URDF not found at {path}")
    return path


def package_root() -> Path:
    """Folder that ``package://example-robot-data/`` URIs in the URDF refer to."""
    # .../share/example-robot-data/robots/panda_description/urdf/panda.urdf
    return panda_urdf_path().parents[3]


def panda_urdf_text(resolve_packages: bool = True) -> str:
    """The URDF as text, with ``package://`` mesh URIs rewritten to absolute paths."""
    text = panda_urdf_path().read_text()
    if resolve_packages:
        text = text.replace(_PACKAGE_PREFIX, str(package_root()) + "/")
    return text

"""Whether a start-up motion keeps clear: the slave's of the table, the blocks and the
obstacles, the master's of its table, its own base and the person's side.

A start-up motion (the move above the start hole, the align walk toward the master after
a reset) is a joint path known before it starts. It is sampled (``SAMPLE_STEP`` rad of
the fastest joint apart), and at each sample the arm model places a set of points on
the arm (``ARM_POINTS``: the peg tip, the peg's middle, the fingertips, the hand and the
wrist and elbow links, each with the radius of the body around it). Each point, less
its radius, must keep ``clearance`` from:

- the table top (an infinite plane at ``layout.table_height``);
- each hole block (its box, to its top), except inside the hole's own column, where the
  peg belongs, down to the hole's bottom;
- each obstacle (its cylinder, to its top).

The master's moves (to its neutral pose) are checked the same way with the points of
``MASTER_POINTS`` (it holds a handle, not a peg) against ``Keepout.of_master``: the top of
the table it stands on, its own base (a cylinder ``BASE_RADIUS`` wide up to ``BASE_TOP``)
and the lab file's keep-out box on the person's side (``[master] keep_out``).

A joint also must stay ``limit_margin`` inside the robot's limits. The first sample that
fails gives the reason, naming the point, what it would hit and where along the path;
the motion is then refused instead of run. The puck, which the peg moves, is not a fixed
keep-out and is not checked.

The check runs inside the arm's 1 kHz loop, so it proceeds a few samples per tick
(``PathCheck.advance``) and the motion waits for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from haptwin.control.limits import JointLimits
from haptwin.control.model import EE_FRAME, ArmModel
from haptwin.task.layout import TaskLayout

#: Largest joint change [rad] between two samples of a path.
SAMPLE_STEP = 0.01
#: Path samples checked per control tick (each costs a forward-kinematics pass).
CHECKS_PER_TICK = 1
#: Play [m] of the peg in a hole's column (position noise, the hole's clearance).
_COLUMN_SLACK = 1e-3
#: (label, frame, radius [m]) of the points checked, peg tip and fingertips first: the
#: "peg middle" lies halfway between them.
ARM_POINTS: tuple[tuple[str, str, float], ...] = (
    ("peg tip", EE_FRAME, 0.0),
    ("peg middle", "", 0.010),
    ("fingertips", "panda_hand_tcp", 0.02),
    ("hand", "panda_hand", 0.06),
    ("wrist (link 7)", "panda_link7", 0.06),
    ("wrist (link 6)", "panda_link6", 0.06),
    ("forearm (link 5)", "panda_link5", 0.06),
    ("elbow (link 4)", "panda_link4", 0.06),
    ("elbow (link 3)", "panda_link3", 0.06),
)

#: The master's points: it holds a handle in its fingers, and carries no peg.
MASTER_POINTS: tuple[tuple[str, str, float], ...] = (
    ("handle", "panda_hand_tcp", 0.04),
    *ARM_POINTS[3:],
)
#: The master's own base as the checks see it: the cylinder of radius [m] around its
#: vertical axis, up to a height [m], that holds link 0 and the shoulder (joint 2 is at
#: 0.333 m).
BASE_RADIUS, BASE_TOP = 0.12, 0.36


@dataclass(frozen=True)
class Keepout:
    """What an arm's start-up motions must not touch, in its base frame [m].

    Attributes:
        table_z: height of the table top.
        blocks: (name, centre xy, half width, top z, hole half width, hole bottom z).
        obstacles: (what it is, axis xy, radius, top z): upright cylinders ("obstacle
            post_a", the master's own base).
        clearance: distance every point (less its radius) keeps from all of them.
        boxes: (name, lowest corner (3,), highest corner (3,)): boxes to keep out of.
    """

    table_z: float
    blocks: tuple[tuple[str, np.ndarray, float, float, float, float], ...]
    obstacles: tuple[tuple[str, np.ndarray, float, float], ...]
    clearance: float = 0.01
    boxes: tuple[tuple[str, np.ndarray, np.ndarray], ...] = ()

    @classmethod
    def of_master(
        cls,
        table_z: float = 0.0,
        keep_out: tuple[np.ndarray, np.ndarray] | None = None,
        clearance: float = 0.01,
    ) -> Keepout:
        """What the master's start-up moves keep clear of, in its base frame [m]: the top
        of its table at ``table_z``, its own base, and the box ``keep_out`` (lowest and
        highest corners, (3,) each) on the person's side when given."""
        base = (("its own base", np.zeros(2), BASE_RADIUS, BASE_TOP),)
        boxes = ()
        if keep_out is not None:
            lo, hi = (np.asarray(c, dtype=float) for c in keep_out)
            boxes = (("the keep-out box on the person's side", lo, hi),)
        return cls(float(table_z), (), base, clearance, boxes)

    @classmethod
    def of(cls, layout: TaskLayout, clearance: float = 0.01) -> Keepout:
        """The keep-out of ``layout``: its table, its two hole blocks and its obstacles."""
        z0 = layout.table_height
        blocks = tuple(
            (
                name,
                np.asarray(block.xy, dtype=float),
                block.half_width,
                z0 + block.height,
                layout.hole_half_width,
                z0 + block.bottom_z,
            )
            for name, block in (
                ("start hole", layout.start_hole),
                ("finish hole", layout.finish_hole),
            )
        )
        obstacles = tuple(
            (f"obstacle {o.name}", np.asarray(o.xy, dtype=float), o.radius, z0 + o.height)
            for o in layout.obstacles
        )
        return cls(z0, blocks, obstacles, clearance)

    def hit(self, points: np.ndarray, radii: np.ndarray) -> tuple[int, str, float] | None:
        """The first of ``points`` [m], (k, 3), with ``radii`` [m], (k,), that comes too
        near something: (its index, what it would hit, its gap [m]); ``None`` if none."""
        c = self.clearance
        x, y = points[:, 0], points[:, 1]
        bottom = points[:, 2] - radii
        k = len(radii)
        first = (k, "", 0.0)
        in_column = np.zeros(k, dtype=bool)
        checks: list[tuple[np.ndarray, str, np.ndarray]] = []
        for name, xy, half, top, hole, hole_bottom in self.blocks:
            dx, dy = np.abs(x - xy[0]), np.abs(y - xy[1])
            room = hole - radii + _COLUMN_SLACK
            column = (dx < room) & (dy < room) & (radii <= hole)
            in_column |= column
            checks.append(
                (
                    column & (bottom < hole_bottom - _COLUMN_SLACK),
                    f"the bottom of the {name}",
                    bottom - hole_bottom,
                )
            )
            reach = half + radii + c
            box = ~column & (dx < reach) & (dy < reach) & (bottom < top + c)
            checks.append((box, f"the {name} block", np.maximum(dx, dy) - half - radii))
        checks.append(
            (~in_column & (bottom < self.table_z + c), "the table", bottom - self.table_z)
        )
        for name, xy, r, top in self.obstacles:
            gap = np.hypot(x - xy[0], y - xy[1]) - r - radii
            checks.append((~in_column & (gap < c) & (bottom < top + c), name, gap))
        for name, lo, hi in self.boxes:
            outside = np.maximum(lo - points, points - hi).max(axis=1) - radii
            checks.append((outside < c, name, outside))
        for mask, thing, gap in checks:
            if mask.any():
                index = int(np.argmax(mask))
                if index < first[0]:
                    first = (index, thing, float(gap[index]))
        return first if first[0] < k else None


def master_keepout(spec, table_height: float, clearance: float = 0.01) -> Keepout:
    """The master's keep-out from its lab-file entry (``lab_config.ArmSpec``: ``table_z``,
    ``keep_out``); a master without its own ``table_z`` stands at ``table_height`` [m]
    above its table, as the slave does."""
    box = spec.keep_out
    corners = None if box is None else (np.asarray(box.min), np.asarray(box.max))
    table_z = table_height if spec.table_z is None else spec.table_z
    return Keepout.of_master(table_z, corners, clearance)


def joint_line(q_start: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
    """Samples [rad], (n, 7), of the straight joint-space path (a ``JointMove``'s)."""
    q_start, q_goal = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
    n = max(2, int(np.ceil(np.max(np.abs(q_goal - q_start)) / SAMPLE_STEP)) + 1)
    s = np.linspace(0.0, 1.0, n)[:, None]
    return q_start + s * (q_goal - q_start)


def align_walk(q_start: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
    """Samples [rad], (n, 7), of ``AlignReference``'s path: every joint at the same speed
    until it arrives, so the path bends where the shorter joints stop."""
    q_start, q_goal = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
    delta = q_goal - q_start
    longest = float(np.max(np.abs(delta)))
    n = max(2, int(np.ceil(longest / SAMPLE_STEP)) + 1)
    travel = np.linspace(0.0, longest, n)[:, None]
    return q_start + np.sign(delta) * np.minimum(travel, np.abs(delta))


class PathCheck:
    """The check of one sampled joint path, a few samples per call.

    Args:
        model: the slave's model (end effector at the peg tip).
        keepout: what to keep clear of.
        path: joint samples [rad], (n, 7).
        limits: the robot's joint limits, kept ``limit_margin`` [rad] inside.
        what: the motion's name, for the reason.
        points: the points checked on the arm (label, frame, radius [m]):
            ``ARM_POINTS`` (the slave, with its peg) or ``MASTER_POINTS``.
    """

    def __init__(
        self,
        model: ArmModel,
        keepout: Keepout,
        path: np.ndarray,
        limits: JointLimits,
        limit_margin: float,
        what: str,
        points: tuple[tuple[str, str, float], ...] = ARM_POINTS,
    ) -> None:
        self._model = getattr(model, "_model", model)  # the driver's wrapper, or the model
        self._keepout = keepout
        self.path = np.asarray(path, dtype=float)
        self._limits = limits
        self._margin = limit_margin
        self.what = what
        self._next = 0
        #: Why the path is refused; empty while it passes.
        self.reason = ""
        m = self._model.model
        self._points = points
        self._ids = [m.getFrameId(frame or EE_FRAME) for _, frame, _ in points]
        self._radii = np.array([radius for _, _, radius in points])
        #: The peg's middle lies halfway between the peg tip and the fingertips.
        self._middle = points[:3] == ARM_POINTS[:3]

    @property
    def done(self) -> bool:
        """True once every sample was checked or one failed."""
        return bool(self.reason) or self._next >= len(self.path)

    @property
    def passed(self) -> bool:
        """True once every sample was checked and none failed."""
        return self.done and not self.reason

    def advance(self, samples: int) -> bool:
        """Check up to ``samples`` more samples; ``done``."""
        m, d = self._model.model, self._model.data
        n = len(self.path)
        end = min(self._next + samples, n)
        while self._next < end and not self.reason:
            k = self._next
            q = self.path[k]
            where = f"{100.0 * k / max(n - 1, 1):.0f} % along the {self.what}"
            outside = self._limits.outside(q, self._margin)
            if outside:
                self.reason = f"{self.what} refused: {outside} at {where}"
                break
            pin.forwardKinematics(m, d, q)
            pin.updateFramePlacements(m, d)
            points = np.array([d.oMf[i].translation for i in self._ids])
            if self._middle:
                points[1] = 0.5 * (points[0] + points[2])  # the peg's middle
            hit = self._keepout.hit(points, self._radii)
            if hit is not None:
                index, thing, gap = hit
                self.reason = (
                    f"{self.what} refused: the {self._points[index][0]} would come "
                    f"{gap * 1000:.0f} mm from {thing} (clearance "
                    f"{self._keepout.clearance * 1000:.0f} mm) at {where}"
                )
                break
            self._next += 1
        return self.done

    def run(self) -> str:
        """Check the whole path at once (set-up, tests); the reason, empty if it passes."""
        self.advance(len(self.path))
        return self.reason

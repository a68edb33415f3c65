"""The obstacle commands and their effect on a task layout: the one place that edits
obstacles, for the simulated session and for real arms alike (the console's commands,
``control.ipc.commands``, carry these three)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from haptwin.errors import HaptwinError, StateConflict
from haptwin.ranges import require_finite
from haptwin.task.layout import ObstacleConfig, TaskLayout


@dataclass(frozen=True)
class AddObstacle:
    """A new cylindrical obstacle on the table (slave base frame, metres)."""

    name: str
    x: float
    y: float
    radius: float = 0.02
    height: float = 0.06

    def __post_init__(self) -> None:
        require_finite("obstacle", self.x, self.y, self.radius, self.height)


@dataclass(frozen=True)
class MoveObstacle:
    """Move and optionally resize an existing obstacle."""

    name: str
    x: float
    y: float
    radius: float | None = None
    height: float | None = None

    def __post_init__(self) -> None:
        require_finite("obstacle", self.x, self.y)
        for v in (self.radius, self.height):
            if v is not None:
                require_finite("obstacle", v)


@dataclass(frozen=True)
class RemoveObstacle:
    name: str


class ObstacleEditRefused(HaptwinError):
    """An obstacle command that the current layout does not allow (nothing changed)."""


class ObstacleNameTaken(ObstacleEditRefused, StateConflict):
    """An obstacle added under a name the layout has already (nothing changed)."""


def edited_layout(layout: TaskLayout, command: object) -> TaskLayout:
    """``layout`` with an obstacle added, moved (optionally resized) or removed; the new
    layout validates itself (``TaskLayout``: overlaps, reach, count)."""
    obstacles = list(layout.obstacles)
    names = [o.name for o in obstacles]
    if isinstance(command, AddObstacle):
        if command.name in names:
            raise ObstacleNameTaken(f"an obstacle named {command.name!r} exists already")
        obstacles.append(
            ObstacleConfig(command.name, (command.x, command.y), command.radius, command.height)
        )
    elif isinstance(command, MoveObstacle | RemoveObstacle):
        if command.name not in names:
            raise ObstacleEditRefused(f"no obstacle named {command.name!r}; there are {names}")
        i = names.index(command.name)
        if isinstance(command, RemoveObstacle):
            obstacles.pop(i)
        else:
            old = obstacles[i]
            obstacles[i] = ObstacleConfig(
                old.name,
                (command.x, command.y),
                old.radius if command.radius is None else command.radius,
                old.height if command.height is None else command.height,
            )
    else:
        raise ObstacleEditRefused(f"{type(command).__name__} is not an obstacle command")
    return dataclasses.replace(layout, obstacles=tuple(obstacles))

"""An obstacle command applied to a task layout: the one place that edits obstacles, for
the simulated session and for real arms alike."""

from __future__ import annotations

import dataclasses

from haptwin.control.ipc import commands as cmd
from haptwin.errors import HaptwinError
from haptwin.sim.layout import ObstacleConfig, TaskLayout


class ObstacleEditRefused(HaptwinError):
    """An obstacle command that the current layout does not allow (nothing changed)."""


def edited_layout(layout: TaskLayout, command: object) -> TaskLayout:
    """``layout`` with an obstacle added, moved (optionally resized) or removed; the new
    layout validates itself (``TaskLayout``: overlaps, reach, count)."""
    obstacles = list(layout.obstacles)
    names = [o.name for o in obstacles]
    if isinstance(command, cmd.AddObstacle):
        if command.name in names:
            raise ObstacleEditRefused(f"an obstacle named {command.name!r} exists already")
        obstacles.append(
            ObstacleConfig(command.name, (command.x, command.y), command.radius, command.height)
        )
    elif isinstance(command, cmd.MoveObstacle | cmd.RemoveObstacle):
        if command.name not in names:
            raise ObstacleEditRefused(f"no obstacle named {command.name!r}; there are {names}")
        i = names.index(command.name)
        if isinstance(command, cmd.RemoveObstacle):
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

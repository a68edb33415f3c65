"""The obstacle routes: list, add, move and remove, in the control process and the
3D view alike (a refused change changes nothing)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException

from haptwin.control.ipc import commands as cmd
from haptwin.server import schemas as s
from haptwin.server.auth import Auth
from haptwin.server.routes.errors import DESIGN, GUARD, SENDS, refusals

router = APIRouter(prefix="/api", responses=refusals(GUARD))
NO_OBSTACLE = {404: "no obstacle of that name"}


@router.get("/obstacles")
def obstacles(c: Auth) -> list[s.ObstacleOut]:
    return list(c.obstacles.values())


@router.post("/obstacles", status_code=201, responses=refusals({**SENDS, **DESIGN}))
def add_obstacle(body: s.ObstacleIn, c: Auth) -> s.ObstacleOut:
    c.refuse_during_a_study_trial()
    c.send(cmd.AddObstacle(body.name, body.x, body.y, body.radius, body.height))
    c.obstacles[body.name] = s.ObstacleOut(**body.model_dump())
    c.refresh_view()
    return c.obstacles[body.name]


@router.put("/obstacles/{name}", responses=refusals({**NO_OBSTACLE, **SENDS, **DESIGN}))
def move_obstacle(name: str, body: s.ObstacleMove, c: Auth) -> s.ObstacleOut:
    if name not in c.obstacles:
        raise HTTPException(404, detail=f"no obstacle named {name!r}")
    c.refuse_during_a_study_trial()
    c.send(cmd.MoveObstacle(name, body.x, body.y, body.radius, body.height))
    old = c.obstacles[name]
    c.obstacles[name] = s.ObstacleOut(
        name=name,
        x=body.x,
        y=body.y,
        radius=old.radius if body.radius is None else body.radius,
        height=old.height if body.height is None else body.height,
    )
    c.refresh_view()
    return c.obstacles[name]


@router.delete("/obstacles/{name}", responses=refusals({**NO_OBSTACLE, **SENDS, **DESIGN}))
def remove_obstacle(name: str, c: Auth) -> s.Ack:
    if name not in c.obstacles:
        raise HTTPException(404, detail=f"no obstacle named {name!r}")
    c.refuse_during_a_study_trial()
    data = c.send(cmd.RemoveObstacle(name))
    del c.obstacles[name]
    c.refresh_view()
    return s.Ack(data=data)

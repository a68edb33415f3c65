"""The participant screen's camera, in a process of its own: the slave's workspace as a
fixed camera at the slave's table sees it, rendered offscreen by MuJoCo.

The process holds the slave's world (``TwinWorld(arms=("slave",))``: the slave arm, the
table, the holes, the puck and the obstacles) and poses it from the telemetry ring: the
slave's joint angles and the puck's position. It never steps the world; it only draws it.

What the camera shows carries the link's delay, as a camera at the slave's site sending
over the same link would:

- the built-in simulation's rows hold the slave as it is (``delayed_rows=False``): each
  frame shows the row of ``d`` ago, d drawn per frame from the link's delay and jitter
  (normal, not below zero), and a frame is lost with the link's loss probability (the
  screen keeps the last one), the statistics of ``control.link.delay.LinkConfig``;
- a lab's master ring holds the slave's records as they reached the master
  (``delayed_rows=True``): the link has delayed them already, and its measured delay
  is counted into the frame's latency.

Rendering needs an OpenGL context without a screen: ``MUJOCO_GL`` (``egl``, else
``osmesa``) is chosen by ``ParticipantCamera`` before this process starts, as MuJoCo
reads it when it is imported. A renderer that cannot start is reported, not retried.
It draws only while someone watches (the console says so: ``active``), about 12 ms a
frame at 480 × 360 on the developers' machine.
"""

from __future__ import annotations

import io
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING

import numpy as np

from haptwin.control.ipc.layout import FIELDS, INDEX, SLICES
from haptwin.sim.screen_view import CAMERA_FPS

if TYPE_CHECKING:
    from haptwin.sim.world import SimConfig

_SL = {name: slice(a, b) for (name, _), (a, b) in zip(FIELDS, SLICES, strict=True)}
#: Rows kept for the delay [ticks]: the longest link delay the console sets (1 s) and
#: its jitter.
HISTORY = 1500


@dataclass(frozen=True)
class CameraSpec:
    """The fixed camera: image size [px], frame rate [Hz], JPEG quality, and where it
    stands (MuJoCo's free camera: distance [m], azimuth and elevation [deg] around the
    table's centre)."""

    width: int = 480
    height: int = 360
    fps: float = CAMERA_FPS
    quality: int = 80
    distance: float = 1.4
    azimuth: float = 180.0
    elevation: float = -40.0


@dataclass(frozen=True)
class LinkDraw:
    """The link the frames pass through: one-way delay and jitter [s], loss."""

    delay_s: float = 0.0
    jitter_s: float = 0.0
    loss: float = 0.0


class _History:
    """The last ``HISTORY`` rows' tick, slave joint angles and puck, and their link delay."""

    def __init__(self) -> None:
        self.ticks = np.full(HISTORY, -1.0)
        self.q = np.zeros((HISTORY, 7))
        self.puck = np.zeros((HISTORY, 3))
        self.link_delay = np.zeros(HISTORY)
        self.n = 0

    def add(self, rows: np.ndarray) -> None:
        for row in rows[-HISTORY:]:
            i = self.n % HISTORY
            self.ticks[i] = row[INDEX["tick"]]
            self.q[i] = row[_SL["q_s"]]
            self.puck[i] = row[_SL["puck"]]
            self.link_delay[i] = row[INDEX["link_delay_m"]]
            self.n += 1

    def at(self, ticks_ago: int) -> int | None:
        """The slot of the newest row at least ``ticks_ago`` older than the newest."""
        if self.n == 0:
            return None
        newest = self.ticks[(self.n - 1) % HISTORY]
        ok = (self.ticks >= 0) & (self.ticks <= newest - ticks_ago)
        if not ok.any():
            return int(np.argmin(np.where(self.ticks >= 0, self.ticks, np.inf)))
        return int(np.argmax(np.where(ok, self.ticks, -np.inf)))


def render_main(
    conn: Connection, ring_name: str, sim: SimConfig, spec: CameraSpec, delayed_rows: bool
) -> None:
    """Entry point of the camera's process (spawned by ``ParticipantCamera``).

    Messages in: ``("active", bool)``, ``("layout", TaskLayout)``, ``("link",
    LinkDraw)``, ``("stop", None)``. Out: ``("ready", renderer name)`` or ``("error",
    why)`` once, then ``("frame", jpeg bytes, meta)`` per frame drawn."""
    import os

    import mujoco
    from PIL import Image

    from haptwin.control.ipc.ring import TelemetryReader, TelemetryRing
    from haptwin.sim.world import TwinWorld

    try:
        world = TwinWorld(sim, arms=("slave",))
        renderer = mujoco.Renderer(world.model, spec.height, spec.width)
    except Exception as exc:  # noqa: BLE001 - no GL here: said once, the page shows it
        conn.send(("error", f"no offscreen renderer ({os.environ.get('MUJOCO_GL')}): {exc}"))
        return
    ring = TelemetryRing.attach(ring_name)
    reader = TelemetryReader(ring)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    layout = world.layout
    camera.lookat[:] = layout.at(layout.table_center)
    camera.distance, camera.azimuth, camera.elevation = spec.distance, spec.azimuth, spec.elevation
    model, data = world.model, world.data
    q_index = world.slave.qpos_index
    puck = int(model.jnt_qposadr[world.body_joint("puck")])
    history = _History()
    link = LinkDraw()
    rng = np.random.default_rng(0)
    active = False
    period = 1.0 / spec.fps
    conn.send(("ready", os.environ.get("MUJOCO_GL", "")))
    seq = 0
    try:
        while True:
            while conn.poll(0 if active else 0.2):
                kind, value = conn.recv()
                if kind == "stop":
                    return
                if kind == "active":
                    active = bool(value)
                elif kind == "layout":
                    world.set_obstacles(value)
                elif kind == "link":
                    link = value
            if not active:
                reader.poll()  # nothing to draw: the rows are not kept
                continue
            start = time.monotonic()
            history.add(reader.poll())
            if link.loss > 0 and rng.random() < link.loss:
                time.sleep(period)  # the frame was lost on the link: the screen keeps the last
                continue
            d = max(link.delay_s + link.jitter_s * rng.standard_normal(), 0.0)
            slot = history.at(0 if delayed_rows else round(d * 1000))
            if slot is None:
                time.sleep(0.05)
                continue
            data.qpos[q_index] = history.q[slot]
            data.qpos[puck : puck + 3] = history.puck[slot]
            mujoco.mj_kinematics(model, data)
            renderer.update_scene(data, camera)
            image = renderer.render()
            buf = io.BytesIO()
            Image.fromarray(image).save(buf, format="JPEG", quality=spec.quality)
            render_ms = (time.monotonic() - start) * 1e3
            delay_ms = (float(history.link_delay[slot]) if delayed_rows else d) * 1e3
            seq += 1
            meta = {
                "seq": seq,
                "tick": int(history.ticks[slot]),
                "render_ms": render_ms,
                "delay_ms": delay_ms,
                "latency_ms": delay_ms + render_ms,
                "at": time.monotonic(),
            }
            conn.send(("frame", buf.getvalue(), meta))
            time.sleep(max(period - (time.monotonic() - start), 0.0))
    except (EOFError, OSError, BrokenPipeError):
        return  # the console is gone
    finally:
        renderer.close()
        ring.close()

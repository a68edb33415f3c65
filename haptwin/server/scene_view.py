"""The console's 3D view (viser): both arms and the task, posed live from telemetry.

The server keeps its own copy of the simulated scene: each frame it sets the joint
angles and the puck from the newest telemetry row, runs MuJoCo's forward kinematics
and moves one viser node per geom. Obstacles follow the console's obstacle list, each
with its fixture's reach as a translucent shell and a gizmo to drag it over the table
(a refused position snaps back and says why); a gizmo at the operator's hand
reference drags the master through the interactive hand. During a trial the slave's
peg tip leaves a trail.

viser has no authentication of its own, so its port admits only the console's relay
(``GET /view`` in ``server.app``, behind the token and an ``Origin`` check): every
connection must present this run's random secret in the ``X-Haptwin-View-Secret``
handshake header, which only the relay adds. Any other connection is closed before a
single message of it is handled, its messages are dropped, and the gizmo callbacks act
only for clients that came through the relay.

The page frames the view from its partner loopback name (``127.0.0.1`` <-> ``localhost``,
``PARTNER_HOSTS``): another site, so Chromium draws it in a process of its own and the
software-rendered scene cannot stall the page. The console's cookie does not reach that
site; the view's websocket presents ``view_key(token)`` instead, which the page gets
from ``GET /api/view`` and hands to the view in the address's fragment.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import secrets
import threading
import time
from collections.abc import Callable, Iterator

import mujoco
import numpy as np
import rich
import viser

from haptwin.control.ipc.layout import TrialState, field
from haptwin.server.view_camera import frame_points
from haptwin.sim.world import SimConfig, TwinWorld
from haptwin.task.layout import TaskLayout

#: The handshake header that carries the view's per-run secret (added by the relay).
SECRET_HEADER = "X-Haptwin-View-Secret"
#: Close code for a connection without the secret.
REFUSED = 4403
#: The view is posed at most this often, and only when the telemetry changed: a
#: browser with software WebGL cannot draw more (PLATFORM-NOTES, headless Chromium).
FRAME_HZ = 15.0
GIZMO_SCALE = 0.2
TRAIL_POINTS = 600
_ARM_COLORS = {"master": (236, 164, 92), "slave": (120, 160, 220)}
#: Each loopback name's partner: the view is served from the one the page is not on.
PARTNER_HOSTS = {"127.0.0.1": "localhost", "localhost": "127.0.0.1"}


def view_key(token: str) -> str:
    """The key the view's websocket presents (``?key=``): derived from the access token
    (HMAC-SHA256), so a console restarted with the same token admits a view that
    reconnects by itself, and it opens the view's relay only, not the API."""
    return hmac.new(token.encode("utf-8"), b"haptwin 3D view", hashlib.sha256).hexdigest()


def view_key_matches(given: str | None, token: str) -> bool:
    """Whether ``given`` is ``view_key(token)``, in constant time."""
    if not given:
        return False
    return hmac.compare_digest(given.encode("utf-8", "surrogatepass"), view_key(token).encode())


def partner_origin(host: str | None, scheme: str = "http") -> str | None:
    """The origin of the page that frames a view served at ``host`` (``name[:port]``):
    the same port on the partner loopback name; ``None`` for any other host."""
    if not host:
        return None
    name, sep, port = host.strip().lower().rpartition(":")
    if not sep or not port.isdigit():
        name, port = host.strip().lower(), ""
    other = PARTNER_HOSTS.get(name)
    if other is None:
        return None
    return f"{scheme}://{other}{':' + port if port else ''}"


@contextlib.contextmanager
def _quiet_viser() -> Iterator[None]:
    """viser prints a boxed banner with its own address when it starts and a line when
    it stops, whatever its ``verbose`` says (1.1.1: ``rich.print``, on rich's global
    console). The console's one address is the page's, so rich's console is quiet
    meanwhile (``Console.quiet``: it prints nothing)."""
    console = rich.get_console()
    was = console.quiet
    console.quiet = True
    try:
        yield
    finally:
        console.quiet = was


def framed_points(world: TwinWorld, sim: SimConfig) -> np.ndarray:
    """What the default camera frames [m], (n, 3): both arms' geoms at the neutral pose,
    and the table top's corners (the board)."""
    model = world.model
    d = mujoco.MjData(model)
    d.qpos[world.master.qpos_index] = world.neutral_q
    d.qpos[world.slave.qpos_index] = world.neutral_q
    mujoco.mj_kinematics(model, d)
    arms = [
        d.geom_xpos[g]
        for g in range(model.ngeom)
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE
        and model.body(model.geom_bodyid[g]).name.startswith(tuple(f"{a}_" for a in _ARM_COLORS))
    ]
    return np.array([*arms, *table_corners(sim.scene.layout)])


def table_corners(layout: TaskLayout) -> np.ndarray:
    """The table top's four corners [m], (4, 3), in the slave's base frame."""
    (cx, cy), (hx, hy) = layout.table_center, layout.table_half_size
    return np.array(
        [(cx + sx * hx, cy + sy * hy, layout.table_height) for sx in (-1, 1) for sy in (-1, 1)]
    )


def _color(rgba: np.ndarray) -> tuple[int, int, int]:
    return tuple(int(255 * c) for c in rgba[:3])


class SceneView:
    """A viser server showing the twin arms.

    Args:
        latest_row: returns the newest telemetry row, or ``None``.
        sim: the simulated world's configuration (the same the control process runs).
        host, port: where viser listens (``port=0``: any free port).
    """

    def __init__(
        self,
        latest_row: Callable[[], np.ndarray | None],
        sim: SimConfig,
        host: str = "127.0.0.1",
        port: int = 0,
        move_obstacle: Callable[[str, float, float], str | None] | None = None,
        hand_target: Callable[[float, float, float], str | None] | None = None,
        watched: Callable[[], bool] = lambda: True,
    ) -> None:
        self._latest = latest_row
        self._watched = watched
        #: Frames posed (sent to the clients) and frames skipped, no page being on screen.
        self.frames_posed = 0
        self.frames_unwatched = 0
        self._move_obstacle = move_obstacle
        self._hand_target = hand_target
        self._gizmos: dict[str, object] = {}
        self.world = TwinWorld(sim)
        self.model, self.data = self.world.model, mujoco.MjData(self.world.model)
        #: What a connection must present in ``SECRET_HEADER``; new for every run.
        self.secret = secrets.token_urlsafe(32)
        self._relayed: set[int] = set()
        with _quiet_viser():
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self._admit_only_the_relay()
        self.port = self.server.get_port()
        self._nodes: dict[int, object] = {}
        self._shells: list[object] = []
        self._trail: list[np.ndarray] = []
        self._trail_node = None
        self._fixture_distance = None
        self._layout_version = -1
        self._lock = threading.Lock()
        self.server.scene.set_up_direction("+z")
        # Floating: the panel reserves no width, so the scene fills the console's frame.
        self.server.gui.configure_theme(
            control_layout="floating", show_logo=False, show_share_button=False
        )
        self.show_panel(False)
        self.server.scene.add_grid("/floor", width=4, height=4, position=(0.0, -0.65, -0.75))
        self._add_geoms()
        self._frame_camera(sim)
        self._add_task_labels(sim)
        self._last_pose: np.ndarray | None = None
        self._master_base = np.asarray(sim.scene.master_base, dtype=float)
        self._hand = None
        self._hand_dragging = False
        if hand_target is not None:
            self._add_hand_gizmo()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="haptwin-scene", daemon=True)
        self._thread.start()

    # -- who may connect --------------------------------------------------------------

    def _admit_only_the_relay(self) -> None:
        """Close every viser connection without the secret, and drop its messages.

        viser offers no handshake hook, so this sits on its websocket layer: the
        connection callbacks run after the handshake and before any message of the
        connection is read, and every incoming message passes ``_handle_incoming_message``.
        If a viser version moves these, the view refuses to start rather than run open.
        """
        ws = getattr(self.server, "_websock_server", None)
        live = getattr(ws, "_live_connections", None)
        dispatch = getattr(ws, "_handle_incoming_message", None)
        if not isinstance(live, dict) or dispatch is None:
            self.server.stop()
            raise RuntimeError(
                f"viser {viser.__version__}: cannot restrict its port to the console's "
                "relay; the 3D view stays off"
            )

        async def admit(conn: object) -> None:
            client_id = conn.client_id  # type: ignore[attr-defined]
            connection = live.get(client_id)
            given = connection.request.headers.get(SECRET_HEADER, "") if connection else ""
            if hmac.compare_digest(given.encode("utf-8", "surrogatepass"), self.secret.encode()):
                self._relayed.add(client_id)
            elif connection is not None:
                await connection.close(REFUSED, "only through the console's /view relay")

        async def forget(conn: object) -> None:
            self._relayed.discard(conn.client_id)  # type: ignore[attr-defined]

        async def gated(client_id: int, message: object) -> None:
            if client_id in self._relayed:
                await dispatch(client_id, message)

        ws.on_client_connect(admit)
        ws.on_client_disconnect(forget)
        ws._handle_incoming_message = gated

    def show_panel(self, show: bool) -> None:
        """Show viser's own panel (connection, scene tree, Save Canvas) or minimise it to
        a bar in the frame's top right corner, clear of the table (viser's placement API,
        replayed to every client that connects later)."""
        panel = self.server.gui.main_panel
        panel.float(x=-8, y=8)
        if show:
            panel.expand()
        else:
            panel.minimize()
        self.panel_shown = show

    @property
    def clients(self) -> int:
        """Browsers connected through the relay now."""
        return len(self._relayed)

    def relayed(self, event: object) -> bool:
        """Whether a viser event comes from a client that connected through the relay."""
        return getattr(event, "client_id", None) in self._relayed

    # -- building ----------------------------------------------------------------------

    def _arm_of(self, geom: int) -> str | None:
        body = self.model.body(self.model.geom_bodyid[geom]).name
        for arm in _ARM_COLORS:
            if body.startswith(arm + "_"):
                return arm
        return None

    def _add_geom(self, g: int) -> None:
        m = self.model
        name = f"/scene/geom_{g}"
        arm = self._arm_of(g)
        color = _ARM_COLORS[arm] if arm else _color(m.geom_rgba[g])
        if m.body(m.geom_bodyid[g]).name == "slave_peg":
            color = (205, 205, 215)
        gtype = m.geom_type[g]
        size = m.geom_size[g]
        if gtype == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = m.geom_dataid[g]
            va, vn = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
            fa, fn = m.mesh_faceadr[mesh], m.mesh_facenum[mesh]
            node = self.server.scene.add_mesh_simple(
                name, m.mesh_vert[va : va + vn], m.mesh_face[fa : fa + fn], color=color
            )
        elif gtype == mujoco.mjtGeom.mjGEOM_BOX:
            node = self.server.scene.add_box(name, color=color, dimensions=2 * size)
        elif gtype in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
            length = 2 * size[1] + (2 * size[0] if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE else 0)
            node = self.server.scene.add_cylinder(
                name, radius=float(size[0]), height=float(length), color=color
            )
        else:
            return
        self._nodes[g] = node

    def _add_geoms(self) -> None:
        m = self.model
        for g in range(m.ngeom):
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                continue
            self._add_geom(g)

    def _frame_camera(self, sim: SimConfig) -> None:
        """The default camera: both arms and the board in frame (``view_camera``)."""
        camera = self.server.initial_camera
        position, look_at = frame_points(framed_points(self.world, sim), camera.fov)
        camera.position = tuple(position)
        camera.look_at = tuple(look_at)

    def _add_task_labels(self, sim: SimConfig) -> None:
        """Names over the holes and the arms' bases."""
        layout = sim.scene.layout
        for name, hole in (("start hole", layout.start_hole), ("finish hole", layout.finish_hole)):
            self.server.scene.add_label(
                f"/labels/{name.replace(' ', '_')}",
                name,
                position=tuple(layout.at(hole.xy, hole.height + 0.04)),
                anchor="bottom-center",
            )
        for arm, base in (("slave", (0.0, 0.0, 0.0)), ("master", sim.scene.master_base)):
            self.server.scene.add_label(
                f"/labels/{arm}", arm, position=(base[0], base[1], base[2] + 1.05)
            )

    # -- dragging ------------------------------------------------------------------------

    @staticmethod
    def _notify(event: object, title: str, body: str) -> None:
        client = getattr(event, "client", None)
        if client is not None:
            client.add_notification(title, body, auto_close_seconds=6.0, color="red")

    def _add_obstacle_gizmo(self, name: str, centre: np.ndarray) -> None:
        gizmo = self.server.scene.add_transform_controls(
            f"/gizmos/{name}",
            scale=GIZMO_SCALE,
            disable_rotations=True,
            active_axes=(True, True, False),
            position=tuple(centre),
        )
        self.server.scene.add_label(
            f"/gizmos/{name}/label", name, position=(0.0, 0.0, 0.05), anchor="bottom-center"
        )
        home = np.array(centre, dtype=float)

        @gizmo.on_drag_end
        def _(event: object) -> None:
            if not self.relayed(event):
                gizmo.position = tuple(home)
                return
            x, y = float(gizmo.position[0]), float(gizmo.position[1])
            error = self._move_obstacle(name, x, y) if self._move_obstacle else "read-only view"
            if error:
                gizmo.position = tuple(home)
                self._notify(event, f"{name} not moved", error)
            else:
                home[:2] = (x, y)

        self._gizmos[name] = gizmo

    def _add_hand_gizmo(self) -> None:
        self._hand = self.server.scene.add_transform_controls(
            "/gizmos/hand", scale=GIZMO_SCALE, disable_rotations=True, position=(0.0, 0.0, 0.0)
        )

        @self._hand.on_drag_start
        def _(event: object) -> None:
            self._hand_dragging = self.relayed(event)

        @self._hand.on_drag_end
        def _(event: object) -> None:
            self._hand_dragging = False
            if not self.relayed(event):
                return
            target = np.asarray(self._hand.position) - self._master_base
            error = self._hand_target(*map(float, target))
            if error:
                self._notify(event, "hand not moved", error)

    def set_layout(self, layout: TaskLayout, fixture_distance: float) -> None:
        """Show ``layout``'s obstacles and their fixture shells of radius ``fixture_distance``."""
        with self._lock:
            self.world.set_obstacles(layout)
            for g in range(self.model.ngeom):
                if self.model.geom(g).name.startswith("obstacle_slot"):
                    old = self._nodes.pop(g, None)
                    if old is not None:
                        old.remove()
                    if self.model.geom_rgba[g][3] > 0:
                        self._add_geom(g)
            for shell in self._shells:
                shell.remove()
            self._shells = [
                self.server.scene.add_icosphere(
                    f"/fixtures/{o.name}",
                    radius=fixture_distance,
                    color=(220, 60, 60),
                    opacity=0.15,
                    position=tuple(c),
                )
                for o, c in zip(layout.obstacles, layout.obstacle_centres(), strict=True)
            ]
            self._fixture_distance = fixture_distance
            for gizmo in self._gizmos.values():
                gizmo.remove()
            self._gizmos = {}
            for o in layout.obstacles:
                self._add_obstacle_gizmo(o.name, layout.at(o.xy, o.height))

    # -- per frame ---------------------------------------------------------------------

    def _run(self) -> None:
        period = 1.0 / FRAME_HZ
        while not self._stop.is_set():
            start = time.monotonic()
            row = self._latest()
            if row is not None and not self._watched():
                self.frames_unwatched += 1  # every page's tab is hidden: pose nothing
            elif row is not None:
                self.show(row)
            self._stop.wait(max(0.0, period - (time.monotonic() - start)))

    def show(self, row: np.ndarray) -> None:
        """Pose everything as in ``row``; nothing is sent when the arms, the puck, the hand
        reference and the trial state are as last posed."""
        w, d = self.world, self.data
        pose = np.concatenate(
            [np.atleast_1d(field(row, n)) for n in ("q_m", "q_s", "puck", "x_ref", "trial_state")]
        )
        if self._last_pose is not None and np.allclose(pose, self._last_pose, atol=1e-5):
            return
        self._last_pose = pose
        self.frames_posed += 1
        with self._lock:
            d.qpos[w.master.qpos_index] = field(row, "q_m")
            d.qpos[w.slave.qpos_index] = field(row, "q_s")
            puck = w.model.jnt_qposadr[w.body_joint("puck")]
            d.qpos[puck : puck + 3] = field(row, "puck")
            mujoco.mj_kinematics(self.model, d)
            quat = np.empty(4)
            with self.server.atomic():
                for g, node in self._nodes.items():
                    mujoco.mju_mat2Quat(quat, d.geom_xmat[g])
                    node.position = d.geom_xpos[g]
                    node.wxyz = quat
            self._update_trail(row)
            if self._hand is not None and not self._hand_dragging:
                self._hand.position = tuple(self._master_base + np.asarray(field(row, "x_ref")))

    def _update_trail(self, row: np.ndarray) -> None:
        state = int(field(row, "trial_state"))
        if state in (TrialState.ARMED, TrialState.IDLE):
            self._trail.clear()
            if self._trail_node is not None:  # a reset or a new trial wipes the old trail
                self._trail_node.remove()
                self._trail_node = None
        grew = False
        if state == TrialState.RUNNING:
            tip = np.array(field(row, "x_s"))
            if not self._trail or np.linalg.norm(tip - self._trail[-1]) > 0.003:
                self._trail.append(tip)
                del self._trail[:-TRAIL_POINTS]
                grew = True
        if grew and len(self._trail) >= 2:
            pts = np.array(self._trail)
            segments = np.stack([pts[:-1], pts[1:]], axis=1)
            self._trail_node = self.server.scene.add_line_segments(
                "/trail", segments, colors=(30, 120, 30), thickness=0.003
            )

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        with _quiet_viser():
            self.server.stop()

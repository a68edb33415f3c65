import mujoco
import numpy as np
import pytest

from haptwin.control.ipc.layout import INDEX, WIDTH, TrialState
from haptwin.server.scene_view import SceneView
from haptwin.sim.world import SimConfig


def test_the_view_poses_every_geom_from_a_telemetry_row_and_draws_fixtures():
    sim = SimConfig()
    rows = {"row": None}
    view = SceneView(lambda: rows["row"], sim, port=0)
    try:
        q = view.world.neutral_q + 0.1
        row = np.zeros(WIDTH)
        row[INDEX["q_m"] : INDEX["q_m"] + 7] = q
        row[INDEX["q_s"] : INDEX["q_s"] + 7] = q
        row[INDEX["puck"] : INDEX["puck"] + 3] = [0.6, 0.0, -0.1]
        row[INDEX["trial_state"]] = TrialState.RUNNING
        view.show(row)
        # Each node stands where MuJoCo's kinematics put its geom.
        data = mujoco.MjData(view.model)
        data.qpos[view.world.master.qpos_index] = q
        data.qpos[view.world.slave.qpos_index] = q
        puck = view.model.jnt_qposadr[view.world.body_joint("puck")]
        data.qpos[puck : puck + 7] = [0.6, 0.0, -0.1, 1, 0, 0, 0]
        mujoco.mj_kinematics(view.model, data)
        assert len(view._nodes) > 40
        for g, node in list(view._nodes.items())[:60]:
            np.testing.assert_allclose(node.position, data.geom_xpos[g], atol=1e-9)
        view.set_layout(sim.scene.layout, 0.07)
        assert len(view._shells) == len(sim.scene.layout.obstacles)
        assert view.port > 0
    finally:
        view.close()


@pytest.fixture
def view():
    v = SceneView(lambda: None, SimConfig(), port=0)
    yield v
    v.close()


def _neutral_row(view) -> np.ndarray:
    row = np.zeros(WIDTH)
    row[INDEX["q_m"] : INDEX["q_m"] + 7] = view.world.neutral_q
    row[INDEX["q_s"] : INDEX["q_s"] + 7] = view.world.neutral_q
    return row


def _ndc(camera_pos, look_at, fov, points):
    """Points in the default camera's normalised image coordinates (±1 at the edges of
    a square frame; +z up, as the view is set)."""
    forward = np.asarray(look_at, float) - np.asarray(camera_pos, float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = np.asarray(points) - camera_pos
    depth = rel @ forward
    scale = np.tan(fov / 2) * depth
    return np.stack([rel @ right / scale, rel @ up / scale], axis=1), depth


def test_the_default_camera_frames_both_arms_whole(view):
    view.show(_neutral_row(view))
    camera = view.server.initial_camera
    for arm in ("master", "slave"):
        geoms = [g for g in view._nodes if view._arm_of(g) == arm]
        assert len(geoms) > 10, arm
        points = np.array([view.data.geom_xpos[g] for g in geoms])
        xy, depth = _ndc(camera.position, camera.look_at, camera.fov, points)
        assert (depth > 0).all(), arm  # in front of the camera
        # Inside a square frame with a 10 % margin (a wide frame shows more at the sides).
        assert np.abs(xy).max() < 0.9, (arm, np.abs(xy).max(axis=0))


def test_the_peg_trail_grows_while_running_and_clears_on_a_reset(view):
    row = _neutral_row(view)
    row[INDEX["trial_state"]] = TrialState.RUNNING
    for k in range(5):  # the tip moves 1 cm a frame
        row[INDEX["x_s"] : INDEX["x_s"] + 3] = [0.5 + 0.01 * k, 0.0, 0.1]
        row[INDEX["q_s"]] = 0.01 * k  # a changed pose, so that the frame is posed
        view.show(row)
    assert len(view._trail) == 5 and view._trail_node is not None
    row[INDEX["trial_state"]] = TrialState.IDLE  # what a reset leaves
    view.show(row)
    assert view._trail == [] and view._trail_node is None


def test_holes_arms_and_obstacles_are_labelled_and_the_gizmos_are_large(view):
    layout = SimConfig().scene.layout
    view.set_layout(layout, 0.07)
    nodes = view.server.scene._handle_from_node_name
    texts = {
        name: nodes[name].text for name in nodes if name.endswith(("_hole", "master", "slave"))
    }
    assert texts == {
        "/labels/start_hole": "start hole",
        "/labels/finish_hole": "finish hole",
        "/labels/slave": "slave",
        "/labels/master": "master",
    }
    for o in layout.obstacles:
        assert nodes[f"/gizmos/{o.name}/label"].text == o.name
        assert view._gizmos[o.name].scale >= 0.2  # 20 cm handles: easy to grab

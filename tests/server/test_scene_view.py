import mujoco
import numpy as np
import pytest

from haptwin.control.ipc.layout import INDEX, WIDTH, TrialState
from haptwin.server.scene_view import SceneView
from haptwin.server.view_camera import frame_points, image_coordinates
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


def test_the_default_camera_frames_both_arms_whole_and_the_board(view):
    view.show(_neutral_row(view))
    camera = view.server.initial_camera
    layout = SimConfig().scene.layout
    (cx, cy), (hx, hy) = layout.table_center, layout.table_half_size
    corners = np.array(
        [(cx + a * hx, cy + b * hy, layout.table_height) for a in (-1, 1) for b in (-1, 1)]
    )
    for what in ("master", "slave", "board"):
        if what == "board":
            points = corners
        else:
            geoms = [g for g in view._nodes if view._arm_of(g) == what]
            assert len(geoms) > 10, what
            points = np.array([view.data.geom_xpos[g] for g in geoms])
        xy, depth = image_coordinates(camera.position, camera.look_at, camera.fov, points)
        assert (depth > 0).all(), what  # in front of the camera
        # Inside a square frame with a 10 % margin (a wide frame shows more at the sides).
        assert np.abs(xy).max() < 0.9, (what, np.abs(xy).max(axis=0))
    # Not from afar: what it frames reaches near the frame's edge.
    assert (
        np.abs(image_coordinates(camera.position, camera.look_at, camera.fov, corners)[0]).max()
        > 0.3
    )


def test_frame_points_centres_a_cube_at_the_fill_it_is_given():
    cube = np.array([(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) + 5.0
    fov = np.pi / 2
    position, look_at = frame_points(cube, fov, direction=(1.0, 0.0, 0.0), fill=0.5)
    np.testing.assert_allclose(look_at, [5.0, 5.0, 5.0])
    # From +x at distance D the near face's corners (depth D - 1) are at 1 / (D - 1):
    # the fill of 0.5 puts the camera at D = 3 (tan(45°) = 1).
    np.testing.assert_allclose(position, [8.0, 5.0, 5.0], atol=1e-6)
    with pytest.raises(ValueError, match="points"):
        frame_points(np.zeros((3, 2)), fov)
    with pytest.raises(ValueError, match="fov"):
        frame_points(cube, 0.0)


def test_viser_is_silent_and_its_panel_minimised_through_its_api(capsys):
    view = SceneView(lambda: None, SimConfig(), port=0)
    try:
        assert view.panel_shown is False
        view.show_panel(True)
        assert view.panel_shown is True
    finally:
        view.close()
    out = capsys.readouterr()
    assert "viser" not in out.out + out.err and "http" not in out.out + out.err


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

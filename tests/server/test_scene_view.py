import mujoco
import numpy as np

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

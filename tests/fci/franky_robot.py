"""The simulated "robot" for the fci tests: two FR3s served over the libfranka protocol.

Runs in its own virtual environment (franky-sim needs pinocchio 3; haptwin uses 4), as
the separate machine a real Franka controller is. Prints ``READY <host> <host>`` once
both arms listen, then serves until killed. Imports nothing from haptwin.

    .venv-fci/bin/python tests/fci/franky_robot.py
"""

from __future__ import annotations

import argparse
import sys

from franky_sim import SimulationServer
from franky_sim.mujoco_simulator import MujocoSimulator

#: Where both simulated arms start [rad]: haptwin's neutral pose moves them from here.
START_Q = (0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--hosts", nargs=2, default=["127.0.0.1", "127.0.0.2"])
    args = parser.parse_args()
    with MujocoSimulator() as sim:
        # 1.5 m apart so that the two arms never touch in the shared MuJoCo scene.
        sim.add_robot(initial_q=START_Q, position=(0.0, 0.0, 0.0))
        sim.add_robot(initial_q=START_Q, position=(0.0, 1.5, 0.0))
        with SimulationServer(sim, hostname_candidates=list(args.hosts)) as server:
            hosts = [r.hostname for r in sim.robots]
            print("READY", *hosts, flush=True)
            try:
                server.run_forever()
            except KeyboardInterrupt:
                pass
    return 0


if __name__ == "__main__":
    sys.exit(main())

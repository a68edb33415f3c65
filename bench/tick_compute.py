"""Per-tick compute of both sides (Kalman, fixtures, mixing, safety, pinocchio), as JSON.

    python bench/tick_compute.py [--ticks N]

The world runs with the slave's peg near an obstacle so that the virtual channel is
active; only ``Teleoperation.tick`` (both packets, both sides) is timed, not physics.
"""

from __future__ import annotations

import argparse
import gc
import json
import time

import numpy as np

from haptwin.control.config import Condition, CouplingConfig, FixtureConfig
from haptwin.control.teleop import Teleoperation
from haptwin.sim.world import TwinWorld


def percentiles(samples_s: np.ndarray) -> dict[str, float]:
    us = samples_s * 1e6
    return {
        name: round(float(np.percentile(us, p)), 2)
        for name, p in (("p50", 50), ("p99", 99), ("p999", 99.9))
    }


def measure(condition: Condition, ticks: int) -> dict[str, float]:
    world = TwinWorld()
    # A fixture reach that covers the start hole keeps the virtual channel busy.
    config = CouplingConfig(condition=condition, fixture=FixtureConfig(distance=0.3))
    teleop = Teleoperation(
        world.master.model,
        world.slave.model,
        config,
        world.timestep,
        world.config.scene.layout.obstacle_centres(),
    )
    durations = np.empty(ticks)
    gc.collect()
    gc.disable()  # the control process runs its loop with the collector off
    wobble = np.array([0.3, -0.2, 0.2, 0.1, 0.1, -0.1, 0.05])
    for k in range(ticks):
        master, slave = world.master.read(), world.slave.read()
        start = time.perf_counter()
        out = teleop.tick(master, slave, world.time)
        durations[k] = time.perf_counter() - start
        world.master.write(out.master.tau + wobble * np.sin(k / 300))
        world.slave.write(out.slave.tau)
        world.step()
    gc.enable()
    return percentiles(durations[ticks // 10 :])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ticks", type=int, default=20000)
    args = parser.parse_args()
    result = {"ticks": args.ticks, "tick_compute_us": {}}
    for condition in Condition:
        result["tick_compute_us"][condition.value] = measure(condition, args.ticks)
    result["target_p99_us"] = 100.0
    print(json.dumps(result))


if __name__ == "__main__":
    main()

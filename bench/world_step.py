"""Cost of one 1 kHz world step (both simulated arms, the task), as JSON.

python bench/world_step.py [--steps N]
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np

from haptwin.sim.world import TwinWorld


def percentiles(samples_s: np.ndarray) -> dict[str, float]:
    us = samples_s * 1e6
    return {
        k: round(float(np.percentile(us, p)), 2)
        for k, p in (("p50", 50), ("p99", 99), ("p999", 99.9))
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args()
    world = TwinWorld()
    zero = np.zeros(7)
    full = np.empty(args.steps)
    for i in range(args.steps):
        t0 = time.perf_counter()
        world.master.write(zero)
        world.slave.write(zero)
        world.step()
        full[i] = time.perf_counter() - t0
    physics = np.empty(args.steps)
    for i in range(args.steps):
        t0 = time.perf_counter()
        mujoco.mj_step(world.model, world.data)
        physics[i] = time.perf_counter() - t0
    print(
        json.dumps(
            {
                "steps": args.steps,
                "world_step_us": percentiles(full),
                "mj_step_only_us": percentiles(physics),
                "drivers_overhead_us_p50": round(float(np.median(full - physics) * 1e6), 2),
            }
        )
    )


if __name__ == "__main__":
    main()

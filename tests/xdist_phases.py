"""The suite's two phases on pytest-xdist workers: in parallel, then one worker alone.

Most tests run the simulation in pytest's own process, on one core: two workers run
two of them at once. The rest need the machine to themselves: a live control process
paced at 1 kHz whose timing they check (a heartbeat, stop signals, recorded streams),
Chromium drawing the 3D view in software beside a live console (1.5 cores: beside
another test the browser tests ran 2.5 times slower), franky-sim at fixed loopback
addresses, two network namespaces. Beside another test they run late and fail (a
console heartbeat missed, ``server_lost``; a recorded stream short of its count).

So the scheduler (``--dist loadgroup``, which ``tests/conftest.py`` sets up) runs the
suite in two phases:

1. **parallel**: every module is a work unit of its own (its tests in order on one
   worker, its module fixtures built once), longest first by ``module_seconds.json``,
   so the phase ends on short modules;
2. **alone**: the ``ALONE`` group (every module with a test marked ``alone``,
   ``browser``, ``fci`` or ``netns``) starts once every other worker has
   finished and shut down, and runs on the one worker left, as in a serial run.

``module_seconds.json`` holds each module's time in a serial run (``pytest
--durations=0``: ``python -m tests.xdist_phases LOG`` rewrites it from that log); a
module it does not list counts as short.
"""

from __future__ import annotations

import json
import re
import sys
from collections import defaultdict
from pathlib import Path

from xdist.scheduler.loadgroup import LoadGroupScheduling

#: The xdist group of the tests that run alone, after every other.
ALONE = "alone"
#: Each module's serial time [s], for the parallel phase's order.
SECONDS_FILE = Path(__file__).with_name("module_seconds.json")


def module_seconds() -> dict[str, float]:
    """Each test module's serial time [s] (``SECONDS_FILE``), empty if it is missing."""
    try:
        return {k: float(v) for k, v in json.loads(SECONDS_FILE.read_text()).items()}
    except (OSError, ValueError):
        return {}


class PhasedScheduling(LoadGroupScheduling):
    """``LoadGroupScheduling`` in two phases: the groups in parallel, then ``ALONE``."""

    def __init__(self, config, log=None) -> None:
        super().__init__(config, log)
        self._seconds = module_seconds()
        #: The worker that runs the ``ALONE`` group, once the parallel phase ends.
        self._keeper = None

    def _weight(self, unit: dict[str, bool]) -> float:
        """A work unit's serial time [s]: the sum over the modules of its tests."""
        modules = {nodeid.split("::")[0] for nodeid in unit}
        return sum(self._seconds.get(m, 0.0) for m in modules)

    def schedule(self) -> None:
        assert self.collection_is_completed
        if self.collection is None:
            if not self._check_nodes_have_same_collection():
                self.log("**Different tests collected, aborting run**")
                return
            self.collection = list(next(iter(self.registered_collections.values())))
            if not self.collection:
                return
            units: dict[str, dict[str, bool]] = defaultdict(dict)
            for nodeid in self.collection:
                units[self._split_scope(nodeid)][nodeid] = False
            for scope in sorted(units, key=lambda s: (s == ALONE, -self._weight(units[s]))):
                self.workqueue[scope] = units[scope]
        # Twice: a worker runs a test only once it holds the next one (or is told to stop).
        for _ in range(2):
            for node in list(self.nodes):
                self._reschedule(node)

    def mark_test_complete(self, node, item_index: int, duration: float = 0) -> None:
        super().mark_test_complete(node, item_index, duration)
        for other in list(self.nodes):
            if other is not node:
                self._reschedule(other)

    def remove_node(self, node):
        crashed = super().remove_node(node)
        if node is self._keeper:  # it crashed: its replacement or another worker takes over
            self._keeper = None
        for other in list(self.nodes):
            self._reschedule(other)
        return crashed

    def _reschedule(self, node) -> None:
        if node.shutting_down or node not in self.registered_collections:
            return
        if not self.workqueue:
            node.shutdown()
            return
        if next(iter(self.workqueue)) == ALONE:
            if self._keeper is None:
                self._keeper = node
            if node is not self._keeper:
                node.shutdown()  # it finishes what it holds, then leaves the machine
                return
            if any(other is not node for other in self.assigned_work):
                return  # another worker is still finishing its parallel work
        elif self._pending_of(self.assigned_work[node]) > 2:
            return
        self._assign_work_unit(node)


def seconds_from_log(text: str) -> dict[str, float]:
    """Each module's total time [s] from ``pytest --durations=0`` output."""
    out: dict[str, float] = defaultdict(float)
    for seconds, nodeid in re.findall(r"^([\d.]+)s (?:call|setup|teardown)\s+(\S+)", text, re.M):
        out[nodeid.split("::")[0]] += float(seconds)
    return {k: round(v, 1) for k, v in sorted(out.items())}


if __name__ == "__main__":
    SECONDS_FILE.write_text(
        json.dumps(seconds_from_log(Path(sys.argv[1]).read_text()), indent=1) + "\n"
    )

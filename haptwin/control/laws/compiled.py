"""The loop's compiled kernels (``control.laws.kernels``), imported when a loop's parts are built.

numba's import and the load of its cached kernels take about a second per process
(``python -X importtime``: 1.07 s of the 1.3 s that ``import haptwin.cli.main`` took
here). The processes that only read configurations and records (the console, most
``haptwin`` commands, the trial finalize worker) never run a kernel. Every loop runs
them from its first tick, so no first call inside the 1 kHz loop may wait for them.

So the parts of a loop that run a kernel load them in their constructors, before any
tick: ``SafetyStage``, ``MasterSide``, ``TorqueKalmanFilter``, the simulated arm and
the Panda's Coriolis split. The per-tick calls go through ``kernels()`` as well, which
by then only returns the loaded module.
"""

from __future__ import annotations

from types import ModuleType

_module: ModuleType | None = None


def kernels() -> ModuleType:
    """``haptwin.control.laws.kernels``, imported (and its kernels loaded) on the first call."""
    global _module
    if _module is None:
        from haptwin.control.laws import kernels as module

        _module = module
    return _module

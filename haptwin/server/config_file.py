"""A console configuration file (TOML) for ``haptwin up --config FILE``.

    seed = 3                      # the simulated world's seed
    autopilot = false             # start with the simulated operator driving

    [coupling]
    condition = "position"        # none | position | torque
    weights = { real = 1.0, virtual = 0.5 }
    fixture = { gain = 4.0, distance = 0.07 }

    [[obstacles]]                 # replaces the default obstacles when present
    name = "post_a"
    x = 0.62
    y = -0.06
    radius = 0.02                 # optional
    height = 0.06                 # optional

Every value is checked as the API checks it; an unknown key, a bad value or an
unreadable file is a ``ConfigError`` that names it, and nothing starts.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

from haptwin.control.config import ChannelWeights, CouplingConfig, FixtureConfig
from haptwin.control.process import ProcessConfig
from haptwin.errors import ConfigError
from haptwin.sim.layout import ObstacleConfig
from haptwin.sim.world import SimConfig

_TOP = {"seed", "autopilot", "coupling", "obstacles"}
_COUPLING = {"condition", "weights", "fixture"}


def _only(table: dict, allowed: set[str], where: str) -> None:
    unknown = set(table) - allowed
    if unknown:
        raise ConfigError(where, f"unknown keys {sorted(unknown)}; allowed: {sorted(allowed)}")


def load_process_config(path: Path) -> ProcessConfig:
    """The control process configuration that ``path`` describes."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError("config", f"no such file: {path}") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError("config", f"{path} is not a readable TOML file: {exc}") from None
    _only(data, _TOP, "config")
    sim = SimConfig()
    if "seed" in data:
        sim = dataclasses.replace(sim, seed=data["seed"])
    if "obstacles" in data:
        try:
            obstacles = tuple(
                ObstacleConfig(
                    o["name"], (o["x"], o["y"]), o.get("radius", 0.02), o.get("height", 0.06)
                )
                for o in data["obstacles"]
            )
        except (KeyError, TypeError) as exc:
            raise ConfigError("obstacles", f"each needs name, x and y: {exc}") from None
        layout = dataclasses.replace(sim.scene.layout, obstacles=obstacles)
        sim = dataclasses.replace(sim, scene=dataclasses.replace(sim.scene, layout=layout))
    coupling = CouplingConfig()
    table = data.get("coupling", {})
    _only(table, _COUPLING, "coupling")
    try:
        if "condition" in table:
            coupling = dataclasses.replace(coupling, condition=table["condition"])
        if "weights" in table:
            coupling = dataclasses.replace(coupling, weights=ChannelWeights(**table["weights"]))
        if "fixture" in table:
            coupling = dataclasses.replace(coupling, fixture=FixtureConfig(**table["fixture"]))
    except TypeError as exc:
        raise ConfigError("coupling", str(exc)) from None
    autopilot = data.get("autopilot", False)
    if not isinstance(autopilot, bool):
        raise ConfigError("autopilot", f"must be true or false, got {autopilot!r}")
    return ProcessConfig(sim=sim, coupling=coupling, autopilot=autopilot)

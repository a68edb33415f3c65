"""The simulated link's options, shared by ``haptwin trial`` and ``haptwin up``."""

from __future__ import annotations

import argparse

from haptwin.control.link.delay import LinkConfig
from haptwin.control.link.passivity import PassivityMode


def add_link_options(p: argparse.ArgumentParser) -> None:
    """``--delay-ms``, ``--jitter-ms``, ``--loss`` and ``--passivity``."""
    p.add_argument("--delay-ms", type=float, default=0.0, help="one-way link delay [ms]")
    p.add_argument(
        "--jitter-ms", type=float, default=0.0, help="standard deviation of the delay [ms]"
    )
    p.add_argument("--loss", type=float, default=0.0, help="probability of losing a packet")
    p.add_argument(
        "--passivity",
        choices=[m.value for m in PassivityMode],
        default=PassivityMode.OFF.value,
        help="energy accounting on both sides: off, tdpa (time-domain passivity), two-layer",
    )


def link_from_args(args: argparse.Namespace, seed: int = 0) -> LinkConfig:
    """The link of the options (``ConfigError`` naming the bound a value breaks)."""
    return LinkConfig(
        delay_s=args.delay_ms / 1000.0, jitter_s=args.jitter_ms / 1000.0, loss=args.loss, seed=seed
    )

"""One end of the network link at 1 kHz, measuring it: the netns tests' and bench's probe.

Sends a record every millisecond and takes the other end's as the arm processes do
(``NetPeer.read`` once per tick), for ``--seconds``; then prints one JSON object: the
records received and lost, and the one-way delay (half the round trip) of each new one
[ms], as percentiles, and what each send cost the sending loop (``publish_us``: a full
Zenoh queue makes ``put`` wait up to its ``wait_before_drop`` before dropping). With
``--poll-us P`` it also takes records every P µs between its
sends and gives ``clock_delay_ms``: arrival minus the sender's clock, which means
something only when both ends share a clock (one machine, namespaces included), and
then is the transport's own delay without the tick's wait (the round trip then loses
the tick's wait too). Run one with ``--role master --listen EP`` and one with ``--role
slave --connect EP``, each in its own namespace.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from haptwin.control.ipc.lab_link import RECORD_WIDTH
from haptwin.control.ipc.net_peer import NetPeer


def _percentiles(values: list[float]) -> dict | None:
    if not values:
        return None
    v = np.asarray(values)
    return {
        "p50": float(np.percentile(v, 50)),
        "p99": float(np.percentile(v, 99)),
        "max": float(v.max()),
        "samples": len(values),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--role", choices=("master", "slave"), required=True)
    p.add_argument("--listen", default=None)
    p.add_argument("--connect", default=None)
    p.add_argument("--key", required=True, help="the link key, hexadecimal")
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--wait", type=float, default=10.0, help="longest wait for the other end")
    p.add_argument("--poll-us", type=float, default=None, help="also poll this often [µs]")
    args = p.parse_args()
    peer = NetPeer(
        args.role,
        bytes.fromhex(args.key),
        listen=(args.listen,) if args.listen else (),
        connect=(args.connect,) if args.connect else (),
    )
    record = np.zeros(RECORD_WIDTH)
    delays, clock_delays, publish_us, seen = [], [], [], -1
    poll = None if args.poll_us is None else args.poll_us * 1e-6
    start = time.monotonic()
    deadline = start + args.wait
    begun = None
    tick = start

    def take() -> None:
        nonlocal seen
        peer.read()
        if peer.latest_seq == seen:
            return
        seen = peer.latest_seq
        if begun is None:
            return
        if peer.stats.delay_s > 0:
            delays.append(peer.stats.delay_s * 1000.0)
        if poll is not None:
            clock_delays.append((time.monotonic() - peer.latest_sent) * 1000.0)

    while True:
        tick += 0.001
        now = time.monotonic()
        if begun is None and peer.latest_seq >= 0:
            begun = now  # the other end is here: measure from now on
        if (begun is None and now > deadline) or (begun and now - begun > args.seconds):
            break
        sent = time.perf_counter()
        peer.publish(record)
        if begun is not None:
            publish_us.append((time.perf_counter() - sent) * 1e6)
        take()
        while poll is not None and time.monotonic() < tick:  # poll between the sends
            time.sleep(poll)
            take()
        pause = tick - time.monotonic()
        if pause > 0:
            time.sleep(pause)
    stats = peer.stats
    print(
        json.dumps(
            {
                "role": args.role,
                "received": stats.received,
                "expected": stats.highest_seq + 1,
                "loss": stats.loss,
                "rejected": peer.rejected,
                "delay_ms": _percentiles(delays),
                "jitter_ms": stats.jitter_s * 1000.0,
                "clock_delay_ms": _percentiles(clock_delays),
                "publish_us": _percentiles(publish_us),
            }
        ),
        flush=True,
    )
    time.sleep(0.5)  # the other end's last records still find us
    peer.close()


if __name__ == "__main__":
    main()

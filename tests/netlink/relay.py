"""A seeded TCP relay that delays each direction's bytes: the tests' network impairment.

This kernel has no netem, so the delay and jitter of the netns tests come from here:
every chunk read from one side is sent on to the other ``delay + jitter`` later, with
the jitter drawn from a seeded normal distribution, clipped at 3 deviations and at 0.
TCP keeps its bytes in order, so a chunk never leaves before the one read before it.
Loss is not made here but by nftables rules in the namespaces (TCP then resends).

Run: ``python relay.py --listen HOST:PORT --upstream HOST:PORT --delay-ms D
--jitter-ms J --seed S``; it prints ``READY`` once it listens and serves until killed.
"""

from __future__ import annotations

import argparse
import collections
import socket
import threading
import time

import numpy as np

CHUNK = 65536


def _address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host, int(port)


class Pump:
    """One direction of one connection: read from ``src``, send to ``dst`` later."""

    def __init__(self, src: socket.socket, dst: socket.socket, delay: float, jitter: float, rng):
        self.src, self.dst = src, dst
        self.delay, self.jitter, self.rng = delay, jitter, rng
        self.queue: collections.deque[tuple[float, bytes]] = collections.deque()
        self.ready = threading.Condition()
        self.closed = False
        self.last_release = 0.0

    def _hold(self) -> float:
        draw = float(np.clip(self.rng.standard_normal(), -3.0, 3.0)) if self.jitter else 0.0
        return max(0.0, self.delay + self.jitter * draw)

    def read(self) -> None:
        try:
            while True:
                data = self.src.recv(CHUNK)
                if not data:
                    break
                release = max(self.last_release, time.monotonic() + self._hold())
                self.last_release = release
                with self.ready:
                    self.queue.append((release, data))
                    self.ready.notify()
        except OSError:
            pass
        with self.ready:
            self.closed = True
            self.ready.notify()

    def send(self) -> None:
        try:
            while True:
                with self.ready:
                    while not self.queue and not self.closed:
                        self.ready.wait()
                    if not self.queue:
                        break
                    release, data = self.queue.popleft()
                wait = release - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                self.dst.sendall(data)
        except OSError:
            pass
        for s in (self.dst, self.src):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def start(self) -> None:
        for target in (self.read, self.send):
            threading.Thread(target=target, daemon=True).start()


def serve(args: argparse.Namespace) -> None:
    server = socket.create_server(_address(args.listen), reuse_port=False)
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    print("READY", flush=True)
    connection = 0
    delay, jitter = args.delay_ms / 1000.0, args.jitter_ms / 1000.0
    while True:
        client, _ = server.accept()
        try:
            upstream = socket.create_connection(_address(args.upstream), timeout=5.0)
        except OSError:
            client.close()
            continue
        upstream.settimeout(None)
        for s in (client, upstream):
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        for direction, (src, dst) in enumerate(((client, upstream), (upstream, client))):
            rng = np.random.default_rng((args.seed, connection, direction))
            Pump(src, dst, delay, jitter, rng).start()
        connection += 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--listen", required=True)
    parser.add_argument("--upstream", required=True)
    parser.add_argument("--delay-ms", type=float, default=0.0)
    parser.add_argument("--jitter-ms", type=float, default=0.0)
    parser.add_argument("--seed", type=int, default=0)
    serve(parser.parse_args())


if __name__ == "__main__":
    main()

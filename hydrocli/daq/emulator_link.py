"""The emulator in real time: the device of :mod:`hydrocli.daq.emulator` on a pty or TCP link,
its tick schedule, and the ``daq-emulator`` command's run and report."""

from __future__ import annotations

import contextlib
import errno
import ipaddress
import math
import os
import select
import socket
import sys
import time
import tty
from collections.abc import Callable
from typing import Any

import numpy as np

from hydrocli.daq import protocol as P
from hydrocli.daq.emulator import Device, parse_fault
from hydrocli.errors import InputError
from hydrocli.plant.nonlinear import NonlinearPlant
from hydrocli.plant.params import PlantParams

__all__ = ["run_link", "serve", "split_tcp", "run_emulator", "describe_run"]


# --------------------------------------------------------------------------- real time
class _Link:
    """A non-blocking byte link (pty master fd or TCP socket) with an output buffer.

    The output buffer is the device's sample FIFO: while the host does not read it holds up
    to ``limit`` bytes (then drops the oldest, like a full FIFO).
    """

    def __init__(self, fd: int = -1, sock: socket.socket | None = None, limit: int = 1 << 16):
        self.fd, self.sock, self.out, self.limit = fd, sock, b"", int(limit)
        self.gone = False
        if sock is not None:
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        else:
            os.set_blocking(fd, False)

    def fileno(self) -> int:
        return self.sock.fileno() if self.sock is not None else self.fd

    def read(self) -> bytes | None:
        """Bytes available (b"" if none); None when the other side has gone."""
        if self.gone:
            return None
        try:
            data = self.sock.recv(4096) if self.sock is not None else os.read(self.fd, 4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            gone = exc.errno in (errno.EIO, errno.ECONNRESET, errno.EPIPE, errno.ENOTCONN)
            return None if gone else b""
        return data if data or self.sock is None else None

    def write(self, data: bytes) -> None:
        """Queue and send what the link takes; a reset or closed peer marks the link gone."""
        if self.gone:
            return
        self.out += data
        if len(self.out) > self.limit:  # host not reading: drop the oldest, like a full FIFO
            self.out = self.out[-self.limit :]
        if not self.out:
            return
        try:
            n = self.sock.send(self.out) if self.sock is not None else os.write(self.fd, self.out)
            self.out = self.out[n:]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:  # ECONNRESET, EPIPE, EIO: the host went away
            self.gone = True

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.close() if self.sock is not None else os.close(self.fd)


def run_link(
    link: _Link,
    device: Device,
    clock: Callable[[], float] = time.perf_counter,
    should_stop: Callable[[], bool] = lambda: False,
) -> str:
    """Serve one connected host in real time until it leaves or a disconnect fault fires;
    why the session ended.

    The ticks follow an absolute schedule, like a hardware timer: tick ``k`` is due ``k`` tick
    intervals after START and stamped with ``clock`` at the tick.  Woken late (its own thread
    descheduled), the emulator runs each due tick in turn, reading the link between them, and
    passes how late it woke to :meth:`Device.tick` (its latency, apart from device overruns).
    """
    origin: float | None = None  # clock reading of tick 0 (the device's START)
    run = device.runs
    while not should_stop():
        due = math.inf if origin is None else origin + device.k * device.tick_interval
        wait = 0.05 if origin is None else min(0.05, max(0.0, due - clock()))
        ready, _, _ = select.select([link], [], [], wait)
        if ready:
            data = link.read()
            if data is None:
                return "host disconnected"
            if data:
                link.write(device.handle(data))
        if link.gone:
            return "host disconnected"
        if not device.streaming:
            origin = None
            link.write(b"")  # flush what is queued
            continue
        now = clock()
        if origin is None or device.runs != run:
            origin = due = now  # START was just acknowledged: tick 0 is now
            run = device.runs
        if now >= due:  # one tick per pass: the link is read between catch-up ticks
            link.write(device.tick(now - origin, now - due))
        if device.disconnected:
            return "disconnect fault"
    return "stopped"


def _frame_limit(device: Device) -> int:
    """Bytes of the device FIFO: ``buffer`` DSAMPLE frames with every channel."""
    return max(1 << 16, device.buffer * (P.OVERHEAD_V2 + P.LENGTHS[P.MsgType.DSAMPLE][1]))


def serve(
    device: Device,
    *,
    pty: bool = False,
    tcp: str | None = None,
    announce: Callable[[str], None] = print,
    should_stop: Callable[[], bool] = lambda: False,
) -> None:
    """Run the emulator over a pty or on ``tcp`` ``HOST:PORT`` (0: any free port) until
    killed; ``announce`` gets the one line a host needs to connect."""
    if pty:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line discipline: a byte pipe like a USB CDC port
        announce(os.ttyname(slave))
        try:
            _session(_Link(fd=master, limit=_frame_limit(device)), device, should_stop)
        finally:
            os.close(slave)
        return
    host, port = split_tcp(tcp or "127.0.0.1:0", allow_all=True)
    with socket.create_server((host, port)) as server:
        h, p = server.getsockname()[:2]
        announce(f"socket://{h}:{p}")
        server.settimeout(0.2)
        while not (device.disconnected or should_stop()):
            try:
                conn, _ = server.accept()
            except (TimeoutError, ConnectionError, InterruptedError):
                continue  # a client that reset before accept() is just gone
            _session(_Link(sock=conn, limit=_frame_limit(device)), device, should_stop)


def _session(link: _Link, device: Device, should_stop: Callable[[], bool]) -> None:
    """One host's session; whatever ends it ends the device's run and closes the link."""
    try:
        run_link(link, device, should_stop=should_stop)
    finally:
        device.end_run()
        device.streaming = False
        link.close()


def split_tcp(text: str, allow_all: bool = False) -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port); an address on every interface only with ``allow_all``."""
    host, sep, port = text.rpartition(":")
    host = host.strip("[]")
    if not sep or not port.isdigit():
        raise ValueError(f"--tcp {text!r}: expected HOST:PORT, e.g. 127.0.0.1:5555")
    if not 0 <= int(port) <= 65535:
        raise ValueError(f"--tcp {text!r}: port {port} is not within 0 .. 65535")
    if not allow_all and _all_interfaces(host):
        raise ValueError(
            f"--tcp {text!r} listens on every network interface (anyone on the network could "
            "drive the emulated bench); use 127.0.0.1, or add --listen-all to mean it"
        )
    return host or "0.0.0.0", int(port)


def _all_interfaces(host: str) -> bool:
    """True if binding ``host`` listens on every interface (``""``, ``0``, ``0.0.0.0``,
    ``::``, or a name that resolves to one of them)."""
    if host in ("", "*"):
        return True
    try:
        infos = socket.getaddrinfo(host, None, proto=socket.IPPROTO_TCP)
    except (OSError, UnicodeError):
        return False  # an unknown name: binding it fails with its own message
    return any(ipaddress.ip_address(str(i[4][0]).split("%")[0]).is_unspecified for i in infos)


def run_emulator(
    params: PlantParams,
    *,
    pty: bool = False,
    tcp: str | None = None,
    faults: list[str] | tuple[str, ...] = (),
    seed: int = 0,
    force_noise: float = 0.0,
    pressure_noise: float = 0.0,
    announce: Callable[[str], None] = print,
    listen_all: bool = False,
    max_version: int = P.VERSION,
    report: Callable[[dict[str, Any]], None] | None = None,
) -> None:
    """Build a :class:`Device` on the nonlinear plant of ``params`` and :func:`serve` it.

    ``report`` receives :meth:`Device.run_stats` after every run (default: one line on stderr,
    :func:`describe_run`); a bad fault switch or link choice is an InputError naming it.
    """

    if pty == bool(tcp):
        raise InputError("daq-emulator: give exactly one of --pty or --tcp HOST:PORT")
    if max_version not in P.VERSIONS:
        raise InputError(f"daq-emulator: --protocol {max_version}: expected one of 1, 2")
    try:
        if tcp:
            split_tcp(tcp, allow_all=listen_all)
        specs = tuple(parse_fault(f) for f in faults)
    except ValueError as exc:
        raise InputError(f"daq-emulator: {exc}") from None
    device = Device(
        NonlinearPlant(params),
        np.random.default_rng(seed),
        force_noise,
        pressure_noise,
        specs,
        max_version=max_version,
        on_run_end=report or (lambda s: print(describe_run(s), file=sys.stderr, flush=True)),
    )
    try:
        serve(device, pty=pty, tcp=tcp, announce=announce)
    except OSError as exc:
        raise InputError(f"daq-emulator: cannot open the link: {exc}") from None


def describe_run(stats: dict[str, Any]) -> str:
    """One line on a run's timing (:meth:`Device.run_stats`): device overruns, own latency."""
    ms = 1e3
    return (
        f"daq-emulator: {stats['mode']}-run of {stats['ticks']} ticks at {stats['rate']:g} Hz: "
        f"{stats['overruns']} device overruns (tick computation longer than the period, "
        f"also when re-timed; p99 {stats['compute_p99'] * ms:.3f} ms, max "
        f"{stats['compute_max'] * ms:.3f} ms; {stats['interfered']} ticks over it once only: "
        "CPU time the machine charged); "
        f"emulator wake-up latency p50 {stats['latency_p50'] * ms:.3f} / p99 "
        f"{stats['latency_p99'] * ms:.3f} / max {stats['latency_max'] * ms:.1f} ms, "
        f"{stats['late_ticks']} ticks woken more than a period late (caught up)"
    )

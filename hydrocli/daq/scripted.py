"""A scripted DAQ port: expected request/response pairs, for testing the host without timing.

In the spirit of PyMeasure's ``expected_protocol``: the test lists what the host must send and
what the device answers; :class:`ScriptedPort` stands in for the pyserial port, checks every
frame the host writes against the next expected request (payload bytes and type; the frame
``seq`` is free) and queues the scripted answers for the host to read at once.  No thread, no
clock: a host that sends something unexpected fails with the exchange so far.

    port = ScriptedPort([
        (P.Stop(), []),                                   # the host quiets the device first
        (P.Hello(2), [P.Ident(2, 5000.0, "dev", 7, 4096, 1 << 16)]),
        (P.Configure(1000.0), [ack]),                     # ack: ACK for that frame
    ])
    SerialTarget("scripted", transport=port).open()
    port.assert_done()
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from hydrocli.daq import protocol as P

__all__ = ["ScriptedPort", "ack", "nack"]

Reply = P.Message | bytes | Callable[[P.Frame], "P.Message | bytes"]


def ack(frame: P.Frame) -> P.Message:
    """The ACK a device sends for ``frame``."""
    return P.Ack(frame.seq, frame.type)


def nack(reason: int) -> Callable[[P.Frame], P.Message]:
    """A reply that NACKs the request with ``reason`` (a NackReason)."""
    return lambda frame: P.Nack(frame.seq, frame.type, int(reason))


class ScriptedPort:
    """A pyserial-like port that plays a script of (request, replies) pairs.

    A request None sends its replies unprompted once the exchange reaches them.  A reply is a
    message (framed in the negotiated version), raw bytes, or a callable of the request frame
    returning either.  ``ignore``: requests recorded in :attr:`sent` but not matched (e.g.
    Heartbeat, whose number depends on time).
    """

    def __init__(
        self,
        script: Sequence[tuple[P.Message | None, Sequence[Reply]]],
        ignore: tuple[type, ...] = (),
    ):
        self.script = list(script)
        self.ignore = ignore
        self.pos = 0
        self.version = 1
        self.inbox = b""  # what the host will read
        self.sent: list[P.Message] = []  # every message the host wrote, in order
        self.errors: list[str] = []
        self.closed = False
        self._decoder = P.Decoder()
        self._seq = 0
        self._unprompted()

    # ------------------------------------------------------------ pyserial interface
    def write(self, data: bytes) -> int:
        """Take bytes from the host: check each complete frame against the script."""
        frames, _ = self._decoder.feed(bytes(data))
        for f in frames:
            self._on_request(f)
        return len(data)

    def read(self, size: int = 1) -> bytes:
        """Up to ``size`` of the queued reply bytes (never waits)."""
        out, self.inbox = self.inbox[:size], self.inbox[size:]
        return out

    @property
    def in_waiting(self) -> int:
        """Bytes queued for the host."""
        return len(self.inbox)

    def reset_input_buffer(self) -> None:
        """Drop the queued replies (as pyserial drops unread input)."""
        self.inbox = b""

    def flush(self) -> None:
        """Nothing to flush: writes are handled at once."""

    def close(self) -> None:
        """Mark the port closed (:attr:`closed`)."""
        self.closed = True

    # ------------------------------------------------------------ the script
    def assert_done(self) -> None:
        """Raise AssertionError unless every request was made, and nothing else."""
        left = [repr(req) for req, _ in self.script[self.pos :] if req is not None]
        problems = self.errors + ([f"never sent: {', '.join(left)}"] if left else [])
        assert not problems, "; ".join(problems)

    def _on_request(self, frame: P.Frame) -> None:
        msg = P.decode(frame)
        self.sent.append(msg)
        if isinstance(msg, self.ignore):
            return
        if self.pos >= len(self.script):
            self.errors.append(f"unexpected {msg!r} after the end of the script")
            return
        want, replies = self.script[self.pos]
        if want is None or not _same(want, frame):
            self.errors.append(f"step {self.pos}: expected {want!r}, host sent {msg!r}")
            return
        self.pos += 1
        self._reply(frame, replies)
        self._unprompted()

    def _unprompted(self) -> None:
        while self.pos < len(self.script) and self.script[self.pos][0] is None:
            self._reply(None, self.script[self.pos][1])
            self.pos += 1

    def _reply(self, frame: P.Frame | None, replies: Sequence[Reply]) -> None:
        for r in replies:
            item: Any = r(frame) if callable(r) and frame is not None else r
            if isinstance(item, bytes):
                self.inbox += item
                continue
            self.inbox += P.encode(item, self._seq, self.version)
            self._seq = (self._seq + 1) & 0xFFFF
            if isinstance(item, P.Ident) and item.version in P.VERSIONS:
                self.version = item.version


def _same(want: P.Message, frame: P.Frame) -> bool:
    return int(want.TYPE) == frame.type and P.encode_payload(want) == frame.payload

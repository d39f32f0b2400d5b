"""The DAQ protocol codec: pure functions over bytes."""

import struct

import pytest

from hydrocli.daq import protocol as P

MESSAGES = [
    P.Hello(),
    P.Ident(1, 5000.0, "acme force-DAQ sn 42 fw 1.0"),
    P.Configure(1000.0, (P.Channel.FORCE, P.Channel.PS), 1.05e4, 9e6, 10.0, 0.05),
    P.Start(),
    P.Stop(),
    P.Valve(123456, -2.5),
    P.Sample(7, 0.007, 6, 1.5, (5000.0, 3.0e6, 1.0e6, 6.0e6)),
    P.Sample(0, 0.0, -1, 0.0, (1.0,)),
    P.Fault(int(P.FaultCode.WATCHDOG), 0.0, "no valve command"),
    P.Ack(65535, int(P.MsgType.START)),
    P.Nack(3, int(P.MsgType.CONFIGURE), int(P.NackReason.BAD_CONFIG)),
]


def test_crc_is_ccitt_false():
    assert P.crc16(b"123456789") == 0x29B1
    assert P.crc16(b"") == 0xFFFF


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: type(m).__name__)
def test_round_trip(msg):
    frames, rest, errors = P.decode_frames(P.encode(msg, 17))
    assert rest == b"" and errors == []
    assert frames[0].seq == 17 and frames[0].type == msg.TYPE
    back = P.decode(frames[0])
    if isinstance(msg, P.Sample | P.Configure):  # float32 on the wire
        assert type(back) is type(msg)
        assert _close(back, msg)
    else:
        assert back == msg


def _close(a, b):
    for x, y in zip(a.__dict__.values(), b.__dict__.values(), strict=True):
        if isinstance(x, str | bytes):
            assert x == y
        elif isinstance(x, tuple):
            assert x == pytest.approx(y, rel=1e-6)
        else:
            assert x == pytest.approx(y, rel=1e-6, abs=1e-6)
    return True


def test_frame_layout_is_documented_one():
    raw = P.encode_frame(P.MsgType.VALVE, 0x0102, b"\x01\x02")
    assert raw[:2] == b"\xa5\x5a"
    assert raw[2] == 0x20
    assert struct.unpack("<HH", raw[3:7]) == (0x0102, 2)
    assert struct.unpack("<H", raw[-2:])[0] == P.crc16(raw[2:-2])


def test_crc_error_is_reported_and_frame_dropped():
    good = P.encode(P.Valve(1, 1.0), 1)
    bad = bytearray(P.encode(P.Valve(2, 2.0), 2))
    bad[9] ^= 0x40  # a flipped bit in the payload
    frames, rest, errors = P.decode_frames(bytes(bad) + good)
    assert [P.decode(f) for f in frames] == [P.Valve(1, 1.0)]
    assert any(e.kind == "crc" for e in errors)
    assert rest == b""


def test_truncated_frame_is_kept_until_complete():
    raw = P.encode(P.Sample(1, 0.001, 0, 0.5, (1.0, 2.0, 3.0, 4.0)), 5)
    for cut in range(1, len(raw)):
        frames, rest, errors = P.decode_frames(raw[:cut])
        assert frames == [] and errors == [] and rest == raw[:cut]
        frames, rest, errors = P.decode_frames(rest + raw[cut:])
        assert len(frames) == 1 and rest == b"" and errors == []


def test_resync_after_garbage():
    garbage = b"\x00\xff\xa5\x13\x37\xa5\x5a\x30\xff\xff\xff\xff"  # includes a fake sync+header
    msgs = [P.Valve(i, float(i)) for i in range(3)]
    stream = garbage + b"".join(P.encode(m, i) for i, m in enumerate(msgs))
    dec = P.Decoder()
    got = []
    for i in range(0, len(stream), 5):  # arrives in pieces
        frames, _ = dec.feed(stream[i : i + 5])
        got += [P.decode(f) for f in frames]
    assert got == msgs
    assert dec.errors["garbage"] > 0 or dec.errors["length"] > 0


def test_impossible_length_is_skipped():
    bogus = P.SYNC + bytes([0x30]) + struct.pack("<HH", 0, P.MAX_PAYLOAD + 1)
    frames, _, errors = P.decode_frames(bogus + P.encode(P.Stop(), 9))
    assert [P.decode(f) for f in frames] == [P.Stop()]
    assert errors[0].kind == "length"


def test_split_sync_byte_is_kept():
    raw = P.encode(P.Stop(), 1)
    frames, rest, _ = P.decode_frames(b"\x00" + raw[:1])
    assert frames == [] and rest == raw[:1]


def test_bad_payload_and_unknown_type_raise():
    with pytest.raises(ValueError, match="unknown message type"):
        P.decode(P.Frame(0x55, 0, b""))
    with pytest.raises(ValueError, match="VALVE"):
        P.decode(P.Frame(int(P.MsgType.VALVE), 0, b"\x00"))
    with pytest.raises(ValueError):
        P.encode_frame(P.MsgType.SAMPLE, 0, bytes(P.MAX_PAYLOAD + 1))


def test_channel_mask_round_trip():
    chans = (P.Channel.FORCE, P.Channel.P2)
    assert P.mask_channels(P.channel_mask(chans)) == chans


# --------------------------------------------------------------------------- defects (issue 16)
def test_a_flipped_length_bit_costs_one_byte_not_a_stall():
    """v1: a SAMPLE whose length field became 0x120 (a flipped bit) used to make the receiver
    wait for 290 more bytes; a length the type cannot have is now rejected at the header."""
    bad = bytearray(P.encode(P.Sample(1, 0.001, 0, 0.5, (1.0, 2.0, 3.0, 4.0)), 5))
    bad[6] ^= 0x01  # len 0x0020 -> 0x0120, still <= MAX_PAYLOAD
    good = P.encode(P.Valve(2, 2.0), 6)
    frames, rest, errors = P.decode_frames(bytes(bad) + good)
    assert [P.decode(f) for f in frames] == [P.Valve(2, 2.0)]
    assert rest == b"" and errors[0] == P.FrameError("length", 1)


@pytest.mark.parametrize(
    "msg_type, length",
    [(P.MsgType.VALVE, 9), (P.MsgType.START, 2), (P.MsgType.SAMPLE, 36), (P.MsgType.ACK, 4)],
)
def test_fixed_length_types_are_checked_against_their_length(msg_type, length):
    raw = P.encode_frame(msg_type, 0, bytes(length))
    frames, _, errors = P.decode_frames(raw + P.encode(P.Stop(), 1))
    assert [f.type for f in frames] == [P.MsgType.STOP]
    assert errors[0].kind == "length"


def test_v2_header_crc_catches_a_plausible_length():
    """v2: a length changed to another value the type allows is caught by the header CRC."""
    bad = bytearray(P.encode(P.Sample(1, 0.001, 0, 0.5, (1.0, 2.0, 3.0, 4.0)), 5, version=2))
    bad[5] = 0x1C  # 32 -> 28: a SAMPLE with three channels, plausible
    good = P.encode(P.Valve(2, 2.0), 6, version=2)
    frames, rest, errors = P.decode_frames(bytes(bad) + good)
    assert [P.decode(f) for f in frames] == [P.Valve(2, 2.0)] and rest == b""
    assert errors[0] == P.FrameError("header", 1)
    assert frames[0].version == 2


@pytest.mark.parametrize(
    "seconds, ms", [(0.05, 50), (0.001, 1), (65.535, 65535), (0.1, 100), (2.0, 2000)]
)
def test_watchdog_on_the_wire(seconds, ms):
    assert P.watchdog_ms(seconds) == ms


@pytest.mark.parametrize("seconds", [70.0, 0.0004, 0.0, -1.0, 0.0105, float("nan")])
def test_watchdog_the_wire_cannot_carry_is_refused(seconds):
    with pytest.raises(ValueError, match="whole milliseconds 1 .. 65535"):
        P.watchdog_ms(seconds)
    with pytest.raises(ValueError, match="whole milliseconds"):
        P.encode(P.Configure(1000.0, watchdog=seconds), 0)


def test_short_ident_is_a_precise_error():
    frames, _, errors = P.decode_frames(P.encode_frame(P.MsgType.IDENT, 0, b"\x01\x00\x00"))
    assert errors == [] and len(frames) == 1
    with pytest.raises(ValueError, match="at least 5 B"):
        P.decode(frames[0])


V2_MESSAGES = [
    P.Ident(2, 5000.0, "acme force-DAQ sn 42", 7, 4096, 1 << 20),
    P.Start(P.StartMode.DEVICE_RUN),
    P.PidGains(2.0, 0.125, 0.5, 24.0, 0.25, 2.0**-10),
    P.BppidWeights(
        2,
        (0.0, 0.0, 0.0),
        (20.0, 2.0, 1.0),
        24.0,
        0.0,
        10.0,
        2.0**-10,
        tuple(float(i) / 8 for i in range(8)),
        (0.5, -0.5),
        tuple(float(i) / 4 for i in range(6)),
        (0.25, 0.5, 0.75),
    ),
    P.PidGains(2.0, 0.125, 0.5, 24.0, 0.25, 2.0**-10, delay=1),
    P.BppidWeights(
        1,
        (0.0,) * 3,
        (1.0,) * 3,
        24.0,
        0.0,
        10.0,
        2.0**-10,
        (0.5,) * 4,
        (0.0,),
        (0.25,) * 3,
        (0.0,) * 3,
        delay=1,
    ),  # fmt: skip
    P.Setpoints(126, (0.0, 5000.0, 2500.0)),
    P.Heartbeat(),
    P.DSample(5, 0.005, 5000.0, 1.25, (2.0, 0.125, 0.0), P.FLAG_HELD, 3, (5000.0, 3e6, 1e6, 6e6)),
]


@pytest.mark.parametrize("msg", V2_MESSAGES, ids=lambda m: type(m).__name__)
def test_v2_round_trip(msg):
    raw = P.encode(msg, 300, version=2)
    assert raw[:2] == P.SYNC_V2
    frames, rest, errors = P.decode_frames(raw)
    assert rest == b"" and errors == [] and frames[0].version == 2
    assert P.decode(frames[0]) == msg  # chosen values are exact in float32


def test_controller_options_byte():
    """The computation delay is one options byte after the base layout (absent when off, so
    a controller without options has the base length); unknown option bits are refused."""
    base = P.encode_payload(P.PidGains(2.0, 0.1, 0.0, 24.0, 0.0, 1e-3))
    delayed = P.encode_payload(P.PidGains(2.0, 0.1, 0.0, 24.0, 0.0, 1e-3, delay=1))
    assert len(base) == 25 and delayed == base + b"\x01"
    bad = P.Frame(P.MsgType.CONTROLLER, 0, base + b"\x02")
    with pytest.raises(ValueError, match="unknown CONTROLLER options 0x02"):
        P.decode(bad)
    with pytest.raises(ValueError, match="delay must be 0 or 1"):
        P.encode_payload(P.PidGains(2.0, 0.1, 0.0, 24.0, 0.0, 1e-3, delay=2))


def test_hello_is_always_a_v1_frame():
    assert P.encode(P.Hello(2), 0, version=2)[:2] == P.SYNC


def test_bppid_that_does_not_fit_one_frame_is_refused():
    h = P.MAX_HIDDEN + 1
    big = P.BppidWeights(
        h, (0,) * 3, (1,) * 3, 24.0, 0.0, 10.0, 1e-3, (0.0,) * 4 * h, (0.0,) * h,
        (0.0,) * 3 * h, (0.0,) * 3,
    )  # fmt: skip
    with pytest.raises(ValueError, match="hidden neurons"):
        P.encode_payload(big)


# --------------------------------------------------------------------------- doc examples
def _doc_examples() -> dict[str, bytes]:
    """Label -> bytes of every example in docs/daq-protocol.md, "Example frames"."""
    from pathlib import Path

    text = Path(__file__).parents[1].joinpath("docs", "daq-protocol.md").read_text()
    section = text.split(". Example frames (hex)", 1)[1].split("\n## ", 1)[0]
    out: dict[str, bytes] = {}
    label = ""
    for line in section.split("```")[1].splitlines():
        if not line.strip():
            continue
        parts = line.split("  ")
        head, hexpart = parts[0].strip(), " ".join(p for p in parts[1:] if p.strip())
        if head and not _is_hex(head):
            label = head
            out[label] = b""
        elif head:
            hexpart = head
        out[label] += bytes.fromhex(hexpart.strip()) if hexpart.strip() else b""
    return out


def _is_hex(s: str) -> bool:
    try:
        bytes.fromhex(s)
    except ValueError:
        return False
    return True


DOC = {
    "HELLO v1 (seq 0)": (P.Hello(1), 0, 1),
    "START (seq 2)": (P.Start(), 2, 1),
    "ACK START seq 2": (P.Ack(2, 0x11), 3, 1),
    "VALVE ref 5, 1.5 V": (P.Valve(5, 1.5), 7, 1),
    "CONFIGURE 1 kHz, all channels, 10.5 kN, 9 MPa, 24 V, 50 ms (seq 1)": (
        P.Configure(1000.0, force_limit=10500.0, pressure_limit=9e6, valve_limit=24.0),
        1,
        1,
    ),
    "SAMPLE seq 5, t 5 ms, cmd 4, 1.25 V, F 5000 N, p1 3 MPa, p2 1 MPa, ps 6 MPa (frame seq 9)": (
        P.Sample(5, 0.005, 4, 1.25, (5000.0, 3e6, 1e6, 6e6)),
        9,
        1,
    ),
    "HELLO v2 (seq 0)": (P.Hello(2), 0, 1),
    "IDENT v2, 5 kHz, all capabilities, buffer 4096, table 65536, 'acme' (seq 0)": (
        P.Ident(2, 5000.0, "acme", 7, 4096, 65536),
        0,
        2,
    ),
    "ACK v2 START seq 4 (seq 1)": (P.Ack(4, 0x11), 1, 2),
    "CONTROLLER PID kp 2, ki 0.1, kd 0, 24 V, no filter, 1 mV/N (seq 2)": (
        P.PidGains(2.0, 0.1, 0.0, 24.0, 0.0, 1e-3),
        2,
        2,
    ),
    "SETPOINTS from tick 0: 0 N, 5000 N (seq 3)": (P.Setpoints(0, (0.0, 5000.0)), 3, 2),
    "START device-run (seq 4)": (P.Start(1), 4, 2),
    "HEARTBEAT (seq 5)": (P.Heartbeat(), 5, 2),
    "DSAMPLE seq 5, t 5 ms, r 5000 N, 1.25 V, gains 2/0.1/0, channels as SAMPLE (seq 9)": (
        P.DSample(5, 0.005, 5000.0, 1.25, (2.0, 0.1, 0.0), 0, 0, (5000.0, 3e6, 1e6, 6e6)),
        9,
        2,
    ),
}


def test_doc_examples_are_test_vectors():
    examples = _doc_examples()
    assert set(examples) == set(DOC)
    for label, raw in examples.items():
        msg, seq, version = DOC[label]
        assert P.encode(msg, seq, version) == raw, label
        frames, rest, errors = P.decode_frames(raw)
        assert rest == b"" and errors == [] and frames[0].seq == seq
        back = P.decode(frames[0])
        assert type(back) is type(msg) and _close(back, msg), label

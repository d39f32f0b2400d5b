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
        if isinstance(x, tuple):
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

# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The I/O board's frame codec: round trips, and every corruption, drop, duplicate and
reordering of a stream detected by CRC and sequence number."""

from __future__ import annotations

import pytest
from hypothesis import given, strategies as st

from pam_actuator.drivers import protocol as P

u8 = st.integers(0, 0xFF)
u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFFFFFF)
i32 = st.integers(-2**31, 2**31 - 1)

hellos = st.builds(P.Hello, u8, u16)
acks = st.builds(P.HelloAck, u8, u32, u8, u16, u16, u8, u8)
samples = st.builds(P.Sample, u32, u32, i32, st.tuples(u16, u16, u16, u16), u32, u8)
commands = st.builds(P.Command, u32, st.tuples(u16, u16), u8)
frames = st.one_of(hellos, acks, samples, commands)


def test_crc_is_ccitt_false():
    assert P.crc16(b'123456789') == 0x29B1


@given(frames)
def test_round_trip(frame):
    data = P.encode(frame)
    assert data.endswith(b'\x00') and b'\x00' not in data[:-1]
    assert len(data) <= P.FRAME_MAX
    assert P.decode(data) == frame


@given(frames, st.data())
def test_any_single_byte_corruption_is_refused(frame, data):
    wire = bytearray(P.encode(frame)[:-1])
    i = data.draw(st.integers(0, len(wire) - 1))
    flip = data.draw(st.integers(1, 0xFF))
    wire[i] ^= flip
    if 0 in wire:
        # a corrupted byte that became a delimiter splits the frame: neither half is valid
        reader = P.FrameReader()
        assert reader.feed(bytes(wire) + b'\x00') == []
        assert reader.bad >= 1
        return
    with pytest.raises(P.FrameError):
        P.decode(bytes(wire))


@given(st.lists(samples, min_size=1, max_size=30), st.data())
def test_stream_survives_garbage_and_counts_it(stream, data):
    """A stream with a corrupted frame: every other frame comes through, the bad one counted."""
    stream = [s._replace(seq=k) for k, s in enumerate(stream)]
    bad = data.draw(st.integers(0, len(stream) - 1))
    wire = b''
    for k, s in enumerate(stream):
        enc = bytearray(P.encode(s))
        if k == bad:
            enc[len(enc) // 2] ^= 0x5A
            if 0 in enc[:-1]:
                enc[len(enc) // 2] ^= 0x5A ^ 0x33   # keep it one frame
        wire += enc
    reader = P.FrameReader()
    out = []
    # fed in arbitrary chunks: frames split across reads are reassembled
    cut = sorted(data.draw(st.lists(st.integers(0, len(wire)), max_size=5)))
    for a, b in zip([0, *cut], [*cut, len(wire)]):
        out += reader.feed(wire[a:b])
    assert out == [s for k, s in enumerate(stream) if k != bad]
    assert reader.bad == 1


@given(st.lists(st.integers(0, 3), min_size=1, max_size=200),
       st.integers(0, 0xFFFFFFFF))
def test_sequence_check_counts_drops(steps, start):
    """Gaps of any size, across the 2**32 wrap: every missing number is counted as dropped."""
    check = P.SequenceCheck()
    seq, sent = start, 1
    assert check.accept(seq)
    for gap in steps:
        seq = (seq + gap + 1) & 0xFFFFFFFF
        sent += gap + 1
        assert check.accept(seq)
    assert check.dropped == sent - 1 - len(steps)
    assert check.duplicated == check.reordered == 0


def test_sequence_check_duplicate_and_reordered():
    check = P.SequenceCheck()
    assert [check.accept(s) for s in (5, 6, 6, 8, 7, 9)] == [True, True, False, True, False,
                                                             True]
    # 7 came late: reordered, not dropped; 6 twice: a duplicate
    assert (check.dropped, check.duplicated, check.reordered) == (0, 1, 1)
    assert [check.accept(s) for s in (12, 7, 10, 11, 10)] == [True, False, False, False, False]
    assert (check.dropped, check.duplicated, check.reordered) == (0, 3, 3)


@given(st.permutations(range(60)), st.integers(0, 0xFFFFFFFF), st.sets(st.integers(0, 59)))
def test_sequence_check_never_goes_back_and_counts_each_number_once(order, start, lost):
    """Any order of arrival, some numbers never coming, across the wrap: the accepted ones
    increase; every number is used, late, or dropped, once."""
    check = P.SequenceCheck()
    arrived = [k for k in order if k not in lost]
    used = [k for k in arrived if check.accept((start + k) & 0xFFFFFFFF)]
    assert used == sorted(used) and len(set(used)) == len(used)
    assert check.duplicated == 0
    if arrived:
        first, newest = arrived[0], max(arrived)
        # numbers before the first to arrive are not known to be missing
        assert check.dropped == len([k for k in range(first, newest) if k in lost])
        assert len(used) + check.reordered == len(arrived)


def test_decode_errors_name_the_kind():
    good = P.encode(P.Command(0x01010101, (0x0202, 0x0303), 1))
    assert good[0] == len(good) - 1           # one COBS block: every other byte is data
    with pytest.raises(P.FrameError, match='CRC') as e:
        P.decode(good[:3] + bytes([good[3] ^ 0x10]) + good[4:])
    assert e.value.kind == 'crc'
    body = bytes([0x7E, 1, 2])
    from cobs import cobs
    with pytest.raises(P.FrameError, match='unknown frame type 0x7e'):
        P.decode(cobs.encode(body + P.crc16(body).to_bytes(2, 'little')))
    body = bytes([0x20, 1, 2])
    with pytest.raises(P.FrameError, match='Command of 2 bytes: must be 9'):
        P.decode(cobs.encode(body + P.crc16(body).to_bytes(2, 'little')))
    reader = P.FrameReader()
    assert reader.feed(b'\x01' * (P.FRAME_MAX + 1)) == []
    assert reader.feed(b'\x01\x00') == []           # dropped up to the delimiter, counted once
    assert reader.errors['overlong'] == 1 and reader.bad == 1
    assert reader.feed(good) == [P.Command(0x01010101, (0x0202, 0x0303), 1)]

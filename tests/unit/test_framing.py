"""Frame scanner: any chunking, corrupted and truncated frames, garbage between frames."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from companion.link.framing import Codec, FrameScanner


def _frames(mav, n: int) -> list[bytes]:
    codec = Codec(1, 1)
    out = []
    for i in range(n):
        if i % 2:
            msg = mav.MAVLink_heartbeat_message(2, 12, 0, i, 4, 3)
        else:
            msg = mav.MAVLink_veg_detection_message(
                i, i, 0, i, 0.5, 0.1, 0.1, 0.2, 0.2, float(i), 0.0, -1.0
            )
        out.append(codec.pack(msg))
    return out


def _ids(msgs) -> list[tuple[str, int]]:
    return [(m.get_type(), m.get_seq()) for m in msgs]


def test_stream_of_valid_frames_decodes_all(mav):
    frames = _frames(mav, 20)
    scanner = FrameScanner()
    msgs = scanner.feed(b"".join(frames))
    assert [m.get_seq() for m in msgs] == list(range(20))
    assert scanner.counters.bad_crc == 0 and scanner.counters.dropped_bytes == 0


@settings(max_examples=60, deadline=None)
@given(cuts=st.lists(st.integers(min_value=0, max_value=2000), max_size=30))
def test_any_chunking_gives_the_same_messages(mav, cuts):
    data = b"".join(_frames(mav, 12))
    points = sorted({c % (len(data) + 1) for c in cuts})
    scanner = FrameScanner()
    msgs = []
    prev = 0
    for p in [*points, len(data)]:
        msgs += scanner.feed(data[prev:p])
        prev = p
    assert [m.get_seq() for m in msgs] == list(range(12))


def test_corrupted_frame_is_counted_and_next_one_survives(mav):
    f0, f1, f2 = _frames(mav, 3)
    bad = bytearray(f1)
    bad[12] ^= 0x55  # payload byte: CRC no longer matches
    scanner = FrameScanner()
    msgs = scanner.feed(f0 + bytes(bad) + f2)
    assert [m.get_seq() for m in msgs] == [0, 2]
    assert scanner.counters.bad_crc == 1


def test_corrupted_length_byte_does_not_swallow_next_frame(mav):
    f0, f1, f2 = _frames(mav, 3)
    bad = bytearray(f1)
    bad[1] = 250  # claims a 250-byte payload: pymavlink's parser would eat f2 with it
    scanner = FrameScanner()
    msgs = scanner.feed(f0 + bytes(bad) + f2)
    assert [m.get_seq() for m in msgs] == [0, 2]


def test_truncated_frame_is_dropped_without_losing_next(mav):
    f0, f1, f2 = _frames(mav, 3)
    scanner = FrameScanner()
    msgs = scanner.feed(f0 + f1[: len(f1) // 2] + f2)
    assert [m.get_seq() for m in msgs] == [0, 2]
    assert scanner.counters.rejected >= 1


@settings(max_examples=60, deadline=None)
@given(garbage=st.lists(st.binary(max_size=40), min_size=6, max_size=6))
def test_garbage_between_frames_never_loses_a_valid_frame(mav, garbage):
    frames = _frames(mav, 5)
    data = garbage[0]
    for f, g in zip(frames, garbage[1:], strict=True):
        data += f + g
    scanner = FrameScanner()
    # A trailing heartbeat flushes anything the last garbage claimed as an incomplete frame.
    msgs = scanner.feed(data) + scanner.feed(_frames(mav, 2)[1])
    seqs = [m.get_seq() for m in msgs if m.get_type() != "BAD_DATA"]
    assert seqs[:5] == [0, 1, 2, 3, 4]


def test_unknown_message_id_is_counted(mav):
    (f0,) = _frames(mav, 1)
    bad = bytearray(f0)
    bad[7:10] = (0xABCDEF).to_bytes(3, "little")
    scanner = FrameScanner()
    assert scanner.feed(bytes(bad)) == []
    assert scanner.counters.unknown_id == 1

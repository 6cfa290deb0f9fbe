"""MAVLink 2 signing on GCS links: key files, signatures checked by pymavlink, refusal and
counting of unsigned / wrongly signed / replayed frames, the FC link kept unsigned."""

from __future__ import annotations

import hashlib
import time

import pytest

from companion.errors import VegError
from companion.link.framing import Codec
from companion.link.link import MavLink
from companion.link.router import Router
from companion.link.signing import Signer, is_signed, load_key, strip
from companion.link.transports import inproc_pair

KEY = hashlib.sha256(b"veg test key").digest()
OTHER = hashlib.sha256(b"someone else").digest()


def _arm(mav):
    return mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)


def _signing_codec(sysid, compid, key):
    """A pymavlink peer that signs what it sends, as MAVProxy's `signing setup` does."""
    c = Codec(sysid, compid)
    c.mav.signing.secret_key = key
    c.mav.signing.sign_outgoing = True
    c.mav.signing.link_id = 7
    c.mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    return c


def test_key_file_formats(tmp_path):
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexed = tmp_path / "hex.key"
    hexed.write_text(KEY.hex() + "\n")
    phrase = tmp_path / "phrase.key"
    phrase.write_text("veg test key\n")
    assert load_key(raw) == load_key(hexed) == load_key(phrase) == KEY
    empty = tmp_path / "empty.key"
    empty.write_text("\n")
    with pytest.raises(VegError, match=r"empty\.key: empty"):
        load_key(empty)
    with pytest.raises(VegError, match=r"missing\.key: cannot read"):
        load_key(tmp_path / "missing.key")


def test_signed_frame_verifies_in_pymavlink_and_strips_back(mav):
    frame = Codec(1, 1).pack(_arm(mav))
    signed = Signer(KEY, link_id=3).sign(frame, 152)
    assert is_signed(signed) and len(signed) == len(frame) + 13
    rx = Codec(255, 190)
    rx.mav.signing.secret_key = KEY
    msg = rx.decode(signed)
    assert msg.command == 400 and rx.mav.signing.goodsig_count == 1
    wrong = Codec(255, 190)
    wrong.mav.signing.secret_key = OTHER
    with pytest.raises(mav.MAVError):
        wrong.decode(signed)
    assert strip(signed, 152) == frame  # same header, payload and CRC as before signing


def test_timestamps_increase_even_if_the_clock_stands_still():
    s = Signer(KEY, clock_s=lambda: 1.9e9)
    frame = bytes.fromhex("fd0900000101010000000000000002030451040000")  # any header+crc
    stamps = [int.from_bytes(s.sign(frame, 50)[-12:-6], "little") for _ in range(3)]
    assert stamps[1] == stamps[0] + 1 and stamps[2] == stamps[1] + 1


def _signed_router(mav):
    r = Router([(1, 191)])
    a, b = inproc_pair("fc")
    r.add_link("fc", MavLink(a, strip_signatures=True), None)
    fc = MavLink(b, Codec(1, 1))
    c, d = inproc_pair("gcs")
    gcs_side = MavLink(c, signer=Signer(KEY, link_id=1))
    r.add_link("gcs", gcs_side, None)
    return r, fc, gcs_side, d


def test_signed_gcs_link_refuses_and_counts_unsigned_and_wrong_commands(mav):
    r, fc, gcs_side, d = _signed_router(mav)
    fc.send(mav.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
    r.tick()
    unsigned = MavLink(d, Codec(255, 190))
    unsigned.send(_arm(mav))
    r.tick()
    assert fc.receive() == []
    MavLink(d, _signing_codec(255, 190, OTHER)).send(_arm(mav))
    r.tick()
    assert fc.receive() == []
    stats = gcs_side.stats()
    assert stats.unsigned_refused == 1 and stats.bad_signature == 1 and stats.rx_msgs == 0
    # a radio's unsigned RADIO_STATUS is still accepted (ArduPilot does the same)
    unsigned.send(mav.MAVLink_radio_status_message(200, 190, 100, 90, 80, 0, 0))
    assert [m.get_type() for m in r.tick()] == ["RADIO_STATUS"]


def test_signed_command_reaches_the_fc_unsigned_and_replies_go_back_signed(mav):
    r, fc, _gcs_side, d = _signed_router(mav)
    fc.send(mav.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
    r.tick()
    gcs = MavLink(d, _signing_codec(255, 190, KEY))
    gcs.codec.mav.signing.allow_unsigned_callback = None  # the GCS too refuses unsigned
    hb = gcs.receive()
    assert [m.get_type() for m in hb] == ["HEARTBEAT"]  # the FC's, signed by the companion
    assert gcs.codec.mav.signing.goodsig_count == 1
    gcs.send(_arm(mav))
    r.tick()
    got = fc.receive()
    assert [m.get_type() for m in got] == ["COMMAND_LONG"]
    assert not is_signed(bytes(got[0].get_msgbuf()))  # the FC link stays unsigned
    fc.send(mav.MAVLink_command_ack_message(400, 0, 0, 0, 255, 190))
    r.tick()
    ack = gcs.receive()
    assert [m.get_type() for m in ack] == ["COMMAND_ACK"]
    assert gcs.codec.mav.signing.goodsig_count == 2


def test_replayed_signed_frame_is_refused(mav):
    r, fc, gcs_side, d = _signed_router(mav)
    fc.send(mav.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
    r.tick()
    frame = _signing_codec(255, 190, KEY).pack(_arm(mav))
    raw = MavLink(d)
    raw.send_frame(frame)
    r.tick()
    assert len(fc.receive()) == 1
    raw.send_frame(frame)  # the same bytes again: an old timestamp
    r.tick()
    assert fc.receive() == [] and gcs_side.stats().bad_signature == 1

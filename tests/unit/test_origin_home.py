"""HOME_POSITION and GPS_GLOBAL_ORIGIN for GPS-free flight."""

from __future__ import annotations

import pytest

from companion.link.framing import Codec, FrameScanner
from companion.mission.origin import OriginHome
from companion.mission.schema import Origin


def _roundtrip(msgs, ids=(1, 1)):
    c = Codec(*ids)
    return FrameScanner().feed(b"".join(c.pack(m) for m in msgs))


def test_origin_and_home_are_broadcast_and_follow_arming_and_requests(mav):
    got = []
    oh = OriginHome(Origin(lat_deg=47.0, lon_deg=8.0, alt_m=400.0), on_origin=got.append)
    first = oh.step(0.0, [])
    kinds = [m.get_type() for m in first]
    assert kinds == ["GPS_GLOBAL_ORIGIN", "HOME_POSITION"]
    assert oh.step(1.0, []) == []  # every 2 s
    assert len(oh.step(2.1, [])) == 2
    # the FC reports a position, then arms: home moves there
    fc = _roundtrip([mav.MAVLink_local_position_ned_message(0, 3.0, 4.0, -0.1, 0, 0, 0),
                     mav.MAVLink_heartbeat_message(2, 12, 128 | 1, 0, 4, 3)])
    home = next(m for m in oh.step(2.2, fc) if m.get_type() == "HOME_POSITION")
    assert (home.x, home.y) == (3.0, 4.0)
    assert home.latitude > 47.0 * 1e7 and home.longitude > 8.0 * 1e7
    # a ground station sets the origin
    req = _roundtrip([mav.MAVLink_set_gps_global_origin_message(1, 470000000, 85000000,
                                                                500000, 0)], ids=(255, 190))
    out = oh.step(2.3, req)
    origin = next(m for m in out if m.get_type() == "GPS_GLOBAL_ORIGIN")
    assert origin.latitude == 470000000 and origin.longitude == 85000000
    assert got and got[-1].lon_deg == pytest.approx(8.5)

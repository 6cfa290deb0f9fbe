"""Connection strings: every accepted form parses; anything else is one clear error."""

from __future__ import annotations

import pytest

from companion.errors import ConnectionStringError
from companion.link.transports import ACCEPTED_FORMS, parse_endpoint


@pytest.mark.parametrize(
    ("text", "kind", "host", "port"),
    [
        ("udpin:0.0.0.0:14550", "udpin", "0.0.0.0", 14550),
        ("udp:127.0.0.1:14551", "udpin", "127.0.0.1", 14551),
        ("udpout:127.0.0.1:14550", "udpout", "127.0.0.1", 14550),
        ("tcp:127.0.0.1:5760", "tcp", "127.0.0.1", 5760),
        ("tcpin:0.0.0.0:5760", "tcpin", "0.0.0.0", 5760),
        ("udpin://0.0.0.0:14540", "udpin", "0.0.0.0", 14540),
        ("tcpin::5760", "tcpin", "0.0.0.0", 5760),
    ],
)
def test_network_forms(text, kind, host, port):
    ep = parse_endpoint(text)
    assert (ep.kind, ep.host, ep.port, ep.text) == (kind, host, port, text)


@pytest.mark.parametrize(
    ("text", "device", "baud"),
    [
        ("/dev/ttyUSB0,500000", "/dev/ttyUSB0", 500000),
        ("/dev/serial0", "/dev/serial0", 115200),
        ("serial:///dev/ttyACM0:57600", "/dev/ttyACM0", 57600),
        ("serial:/dev/ttyAMA0", "/dev/ttyAMA0", 115200),
    ],
)
def test_serial_forms(text, device, baud):
    ep = parse_endpoint(text)
    assert (ep.kind, ep.device, ep.baud) == ("serial", device, baud)


@pytest.mark.parametrize(
    "text",
    ["", "udp", "foo:1.2.3.4:5", "udpin:host", "tcp:127.0.0.1:notaport", "ttyUSB0", "udpin:1:2:3"],
)
def test_unknown_forms_name_the_string_and_the_accepted_forms(text):
    with pytest.raises(ConnectionStringError) as err:
        parse_endpoint(text)
    assert repr(text) in str(err.value)
    assert ACCEPTED_FORMS in str(err.value)


def test_port_out_of_range():
    with pytest.raises(ConnectionStringError, match="out of range"):
        parse_endpoint("udpin:0.0.0.0:70000")


def test_bad_baud():
    with pytest.raises(ConnectionStringError, match="baud"):
        parse_endpoint("/dev/ttyUSB0,fast")

"""The Veg dialect: custom messages round-trip, ids are free, C and Python agree."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from companion.link import dialect
from companion.link.framing import Codec, FrameScanner

C_DIR = dialect.C_OUT_DIR


def _custom_messages(mav):
    return {
        msg_id: cls for msg_id, cls in mav.mavlink_map.items() if msg_id in dialect.VEG_MESSAGE_IDS
    }


def _sample_values(cls):
    """Distinct, non-trivial values for every field of a message class."""
    values = []
    # array_lengths is in wire order; fieldnames/fieldtypes are in definition order
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    for i, (name, ftype) in enumerate(zip(cls.fieldnames, cls.fieldtypes, strict=True)):
        length = lengths[name]
        if ftype == "char":
            values.append(f"n{i}_{name}"[: max(length, 1)].encode())
        elif ftype in ("float", "double"):
            v = 0.25 * (i + 1) - 1.5
            values.append([v + k for k in range(length)] if length else v)
        else:
            bits = int(re.sub(r"\D", "", ftype) or 8)
            signed = ftype.startswith("int")
            v = (i * 37 + 5) % (2 ** (bits - 1) if signed else 2**bits)
            v = -v if signed and i % 2 else v
            values.append([v + k for k in range(length)] if length else v)
    return values


def test_dialect_defines_detection_face_and_fdi(mav):
    names = {cls.msgname for cls in _custom_messages(mav).values()}
    assert {"VEG_DETECTION", "VEG_FACE_MATCH", "VEG_FDI_STATUS"} <= names
    assert mav.VEG_CMD_DO_MOTOR_LOSS in dialect.VEG_MESSAGE_IDS


def test_veg_ids_unused_by_every_bundled_dialect(mav):
    used = dialect.used_message_ids_in_bundled_dialects()
    clashes = {i: used[i] for i in _custom_messages(mav) if i in used}
    assert clashes == {}


@pytest.mark.parametrize("name", ["VEG_DETECTION", "VEG_FACE_MATCH", "VEG_FDI_STATUS"])
def test_custom_message_round_trips_through_bytes(mav, name):
    cls = next(c for c in _custom_messages(mav).values() if c.msgname == name)
    values = _sample_values(cls)
    msg = cls(*values)
    frame = Codec(1, 191).pack(msg)
    assert frame[0] == 0xFD  # MAVLink 2
    (decoded,) = FrameScanner(Codec(255, 190)).feed(frame)
    assert decoded.get_type() == name
    assert decoded.get_srcSystem() == 1 and decoded.get_srcComponent() == 191
    for field, want in zip(cls.fieldnames, values, strict=True):
        got = getattr(decoded, field)
        if isinstance(want, bytes):
            assert got == want.decode() or got == want
        elif isinstance(want, list):
            assert got == pytest.approx(want, rel=1e-6)
        elif isinstance(want, float):
            assert math.isclose(got, want, rel_tol=1e-6)
        else:
            assert got == want


def test_generated_output_is_fresh():
    problems = dialect.check()
    assert problems == [], "\n".join(problems)


def _c_crc_extras() -> dict[int, int]:
    text = ""
    for header in (C_DIR / "veg").glob("mavlink_msg_*.h"):
        text += header.read_text()
    ids = dict(re.findall(r"#define MAVLINK_MSG_ID_(\w+) (\d+)\n", text))
    crcs = dict(re.findall(r"#define MAVLINK_MSG_ID_(\w+)_CRC (\d+)\n", text))
    return {int(ids[name]): int(crc) for name, crc in crcs.items() if name in ids}


def test_crc_extra_matches_between_python_and_c(mav):
    c = _c_crc_extras()
    custom = _custom_messages(mav)
    assert set(custom) <= set(c)
    for msg_id, cls in custom.items():
        assert c[msg_id] == cls.crc_extra, cls.msgname


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
def test_c_packed_detection_decodes_in_python(mav, tmp_path: Path):
    """A frame packed by the generated C code decodes in Python with the same values."""
    src = tmp_path / "pack.c"
    src.write_text(
        """
#include <stdio.h>
#include "veg/mavlink.h"
int main(void) {
    mavlink_message_t msg;
    uint8_t buf[MAVLINK_MAX_PACKET_LEN];
    mavlink_msg_veg_detection_pack(1, 100, &msg, 123456789ULL, 42u, VEG_OBJECT_CLASS_BACKPACK,
                                   7u, 0.875f, 0.1f, 0.2f, 0.3f, 0.4f, 1.5f, -2.5f, -0.75f);
    uint16_t n = mavlink_msg_to_send_buffer(buf, &msg);
    fwrite(buf, 1, n, stdout);
    return 0;
}
"""
    )
    exe = tmp_path / "pack"
    subprocess.run(
        ["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-Wno-address-of-packed-member",
         f"-I{C_DIR}", str(src), "-o", str(exe)],
        check=True,
    )
    frame = subprocess.run([str(exe)], check=True, capture_output=True).stdout
    (msg,) = FrameScanner().feed(frame)
    assert msg.get_type() == "VEG_DETECTION"
    assert (msg.time_usec, msg.frame_number, msg.object_class, msg.track_id) == (
        123456789, 42, mav.VEG_OBJECT_CLASS_BACKPACK, 7)
    assert msg.confidence == pytest.approx(0.875)
    assert (msg.x, msg.y, msg.z) == pytest.approx((1.5, -2.5, -0.75))
    assert msg.get_srcComponent() == 100


def test_the_day_mavgen_ran_does_not_make_the_tree_stale(tmp_path):
    from companion.link.dialect import _tree_bytes

    a, b = tmp_path / "a", tmp_path / "b"
    for d, day in ((a, "Sun Dec 13 2026"), (b, "Mon Dec 14 2026")):
        d.mkdir()
        (d / "version.h").write_text(f'#define MAVLINK_BUILD_DATE "{day}"\n#define X 1\n')
    assert _tree_bytes(a) == _tree_bytes(b)
    (b / "version.h").write_text('#define MAVLINK_BUILD_DATE "x"\n#define X 2\n')
    assert _tree_bytes(a) != _tree_bytes(b)  # anything else still counts

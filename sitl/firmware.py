"""The real flight-controller firmware, as the host shared library, driven from Python.

``fc_firmware/hal/host`` compiles the same C core that runs on the ATmega328P into
``libvegfc.so``; this module loads it with ctypes (Crazyflie style: tests and the simulator
drive the real controller, not a re-implementation). Struct layouts mirror ``fc.h`` and
``fc_host.h`` and are checked against the library's own ``sizeof`` at load time.
"""

from __future__ import annotations

import ctypes as C  # noqa: N812 - the conventional short name
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from companion.errors import VegError

REPO = Path(__file__).resolve().parent.parent
FW_DIR = REPO / "fc_firmware"
LIB_PATH = FW_DIR / "build" / "host" / "libvegfc.so"
ABI_VERSION = 4
TX_CAP = 8192

MODES = (
    "STABILIZED", "ALTCTL", "POSCTL", "OFFBOARD", "MISSION", "HOLD", "TAKEOFF", "LAND", "RTL",
    "MOTOR_LOSS",
)
FS_COMPANION_LOST, FS_VISION_LOST, FS_BATTERY_LOW, FS_MOTOR_LOSS, FS_IMU_LOST = 1, 2, 4, 8, 16


class FcInputs(C.Structure):
    """``fc_inputs_t``."""

    _fields_ = [
        ("t_us", C.c_uint32),  # fc_time_t: microseconds, wraps after 71.6 min
        ("gyro_rad_s", C.c_float * 3),
        ("accel_m_s2", C.c_float * 3),
        ("baro_pa", C.c_float),
        ("battery_v", C.c_float),
        ("battery_a", C.c_float),
        ("esc_rpm", C.c_float * 4),
        ("imu_ok", C.c_uint8),
        ("baro_ok", C.c_uint8),
        ("battery_ok", C.c_uint8),
        ("esc_ok", C.c_uint8),
    ]


class FcOutputs(C.Structure):
    """``fc_outputs_t``."""

    _fields_ = [
        ("motor", C.c_float * 4),
        ("pwm_us", C.c_uint16 * 4),
        ("armed", C.c_uint8),
        ("params_dirty", C.c_uint8),
    ]


class FcDebug(C.Structure):
    """``vfc_debug_t``: internals for tests and logs."""

    _fields_ = [
        ("mode", C.c_uint8),
        ("armed", C.c_uint8),
        ("landed", C.c_uint8),
        ("failsafe", C.c_uint8),
        ("att_ok", C.c_uint8),
        ("mixer_saturated", C.c_uint8),
        ("lost_motor", C.c_int8),
        ("vision_ok", C.c_uint8),
        ("q", C.c_float * 4),
        ("rate", C.c_float * 3),
        ("pos", C.c_float * 3),
        ("vel", C.c_float * 3),
        ("acc_bias", C.c_float * 3),
        ("gyro_bias", C.c_float * 3),
        ("q_sp", C.c_float * 4),
        ("thrust_sp_n", C.c_float),
        ("torque_cmd", C.c_float * 3),
        ("torque_out", C.c_float * 3),
        ("tau_est", C.c_float * 3),
        ("motor_u", C.c_float * 4),
        ("motor_thrust_n", C.c_float * 4),
        ("target_pos", C.c_float * 3),
        ("target_vel", C.c_float * 3),
        ("rx_msgs", C.c_uint32),
        ("rx_errors", C.c_uint32),
        ("rx_unhandled", C.c_uint32),
        ("tx_overflow", C.c_uint32),
        ("bad_targets", C.c_uint32),
        ("bad_vision", C.c_uint32),
        ("cmd_refused", C.c_uint32),
        ("sat_steps", C.c_uint32),
        ("lift_lp_m_s2", C.c_float),
        ("landed_steps", C.c_uint16),
    ]

    @property
    def mode_name(self) -> str:
        """The flight mode as a name."""
        return MODES[self.mode] if self.mode < len(MODES) else f"mode{self.mode}"


def build_host_library(quiet: bool = True) -> Path:
    """Build ``libvegfc.so`` with make (generating the MAVLink headers first if needed)."""
    from companion.fw import gains
    from companion.link import dialect

    if not dialect.is_fresh(dialect.C_OUT_DIR):
        dialect.generate(c_output=True)
    if not gains.GAINS_HEADER.is_file():
        gains.generate()
    proc = subprocess.run(
        ["make", "-C", str(FW_DIR), "host"], capture_output=quiet, text=True, check=False
    )
    if proc.returncode != 0:
        raise VegError(
            "building the firmware host library failed (make -C fc_firmware host):\n"
            + (proc.stderr or "")[-2000:]
        )
    return LIB_PATH


_lib: C.CDLL | None = None


def load_library(build: bool = True) -> C.CDLL:
    """Load (building when needed) the firmware host library and check its ABI."""
    global _lib
    if _lib is not None:
        return _lib
    if build:
        build_host_library()
    if not LIB_PATH.is_file():
        raise VegError(f"{LIB_PATH} is missing: run `make -C fc_firmware host`")
    lib = C.CDLL(str(LIB_PATH))
    lib.vfc_abi_version.restype = C.c_int
    for fn in ("vfc_size", "vfc_inputs_size", "vfc_debug_size"):
        getattr(lib, fn).restype = C.c_size_t
    if lib.vfc_abi_version() != ABI_VERSION:
        raise VegError(f"{LIB_PATH}: ABI {lib.vfc_abi_version()}, expected {ABI_VERSION}; rebuild")
    if lib.vfc_inputs_size() != C.sizeof(FcInputs) or lib.vfc_debug_size() != C.sizeof(FcDebug):
        raise VegError(f"{LIB_PATH}: struct layout differs from sitl/firmware.py; rebuild")
    lib.vfc_init.argtypes = [C.c_void_p, C.c_char_p]
    lib.vfc_init.restype = C.c_int
    lib.vfc_step.argtypes = [
        C.c_void_p, C.POINTER(FcInputs), C.c_char_p, C.c_size_t, C.POINTER(FcOutputs),
        C.c_void_p, C.c_size_t,
    ]
    lib.vfc_step.restype = C.c_size_t
    lib.vfc_debug.argtypes = [C.c_void_p, C.POINTER(FcDebug)]
    lib.vfc_param_get.argtypes = [C.c_void_p, C.c_char_p, C.POINTER(C.c_float)]
    lib.vfc_param_get.restype = C.c_int
    lib.vfc_param_set.argtypes = [C.c_void_p, C.c_char_p, C.c_float]
    lib.vfc_param_set.restype = C.c_int
    lib.vfc_param_count.restype = C.c_int
    lib.vfc_lqr_axis.argtypes = [C.c_int, C.c_int, C.c_float, C.c_float, C.c_float]
    lib.vfc_lqr_axis.restype = C.c_float
    lib.vfc_lqr_gains.argtypes = [C.c_int, C.c_int, C.POINTER(C.c_float)]
    f4 = C.POINTER(C.c_float)
    lib.vfc_attitude_probe.argtypes = [C.c_void_p, f4, f4, f4, C.c_float, C.c_float, f4]
    _lib = lib
    return lib


@dataclass
class SensorSample:
    """One step's sensor readings as the AVR would see them (SI units, FRD body)."""

    t_us: int
    gyro_rad_s: np.ndarray
    accel_m_s2: np.ndarray
    baro_pa: float = 101325.0
    battery_v: float = 12.3
    battery_a: float = 0.0
    esc_rpm: np.ndarray | None = None
    imu_ok: bool = True
    baro_ok: bool = True
    battery_ok: bool = True


class Firmware:
    """One instance of the flight-controller core.

    Parameters
    ----------
    param_path
        File that stands in for the EEPROM (None: parameters are not persisted).
    """

    def __init__(self, param_path: str | Path | None = None) -> None:
        self.lib = load_library()
        self._mem = C.create_string_buffer(self.lib.vfc_size())
        path = str(param_path).encode() if param_path else None
        self.params_loaded = bool(self.lib.vfc_init(self._mem, path))
        self._in = FcInputs()
        self._out = FcOutputs()
        self._tx = C.create_string_buffer(TX_CAP)
        self._dbg = FcDebug()

    def step(self, s: SensorSample, rx: bytes = b"") -> tuple[np.ndarray, bytes]:
        """Run one control step; return (motor commands 0..1, UART bytes the FC sent)."""
        i = self._in
        i.t_us = int(s.t_us) & 0xFFFFFFFF
        for k in range(3):
            i.gyro_rad_s[k] = float(s.gyro_rad_s[k])
            i.accel_m_s2[k] = float(s.accel_m_s2[k])
        i.baro_pa = s.baro_pa
        i.battery_v, i.battery_a = s.battery_v, s.battery_a
        if s.esc_rpm is not None:
            for k in range(4):
                i.esc_rpm[k] = float(s.esc_rpm[k])
        i.imu_ok, i.baro_ok, i.battery_ok = int(s.imu_ok), int(s.baro_ok), int(s.battery_ok)
        i.esc_ok = int(s.esc_rpm is not None)
        n = self.lib.vfc_step(
            self._mem, C.byref(i), rx, len(rx), C.byref(self._out), self._tx, TX_CAP
        )
        motors = np.frombuffer(bytes(self._out.motor), dtype=np.float32).astype(float)
        return motors, self._tx.raw[:n]

    @property
    def outputs(self) -> FcOutputs:
        """Outputs of the last step."""
        return self._out

    def debug(self) -> FcDebug:
        """A snapshot of the firmware's internals."""
        self.lib.vfc_debug(self._mem, C.byref(self._dbg))
        return self._dbg

    def param(self, name: str) -> float:
        """Read a parameter directly (tests use MAVLink; this is for setup and checks)."""
        v = C.c_float()
        if self.lib.vfc_param_get(self._mem, name.encode(), C.byref(v)) != 0:
            raise VegError(f"firmware has no parameter {name!r}")
        return float(v.value)

    def set_param(self, name: str, value: float) -> None:
        """Set a parameter directly; raises when the firmware refuses it."""
        r = self.lib.vfc_param_set(self._mem, name.encode(), float(value))
        if r != 0:
            raise VegError(f"firmware refused {name}={value} (unknown or out of range)")


class AttitudeProbe:
    """The firmware's attitude controller + mixer + observer on a given attitude (the
    controller study steps it against a model): the compiled code, not a re-implementation.
    Parameters (ATT_CTRL, gains) are the firmware's, set with :meth:`set_param`."""

    def __init__(self, params: dict[str, float] | None = None) -> None:
        self.fw = Firmware()
        for name, value in (params or {}).items():
            self.fw.set_param(name, value)
        self._out = (C.c_float * 11)()

    def set_param(self, name: str, value: float) -> None:
        """Set a firmware parameter."""
        self.fw.set_param(name, value)

    def step(self, q, rate, q_sp, thrust_n: float, dt: float) -> dict[str, np.ndarray | bool]:
        """One attitude-loop period; torques in N m, motor commands 0..1."""
        arr = C.c_float * 4
        r3 = (C.c_float * 3)(*[float(x) for x in rate])
        self.fw.lib.vfc_attitude_probe(self.fw._mem, arr(*map(float, q)), r3,
                                       arr(*map(float, q_sp)), float(thrust_n), float(dt),
                                       self._out)
        o = np.frombuffer(bytes(self._out), dtype=np.float32).astype(float)
        return {"torque_cmd": o[0:3], "torque_out": o[3:6], "motor_u": o[6:10],
                "saturated": bool(o[10] > 0.5)}


def lqr_gains(preset: int, axis: int) -> np.ndarray:
    """The LQR row compiled into the firmware (preset 0 veg, 1 paper; axis 0 roll .. 2 yaw)."""
    lib = load_library()
    k = (C.c_float * 3)()
    lib.vfc_lqr_gains(preset, axis, k)
    return np.array(list(k), dtype=float)

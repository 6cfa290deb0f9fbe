"""Lockstep simulation of the vehicle around the real firmware.

Physics at 1 kHz, the firmware (host build of fc_firmware) at its loop rate fed with the
sensor samples the AVR would see, its motor commands driving the rotors, its UART carried as
MAVLink bytes both ways. Deterministic for a seed. Tests are written as flights (PX4 style):
wait healthy, arm, take off, go to, land, each step with a simulated-time timeout.

The physics backend is pluggable; :class:`ReferenceVehicle` (NumPy rigid body + rotor model)
is the default here. ``sitl.vehicle`` puts the same rotors on a pybullet body with worlds
and a camera.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.airframe import Airframe, load_airframe
from companion.errors import VegError
from companion.link import dialect
from companion.link.framing import Codec, FrameScanner
from sitl.faults import FaultInjector
from sitl.firmware import MODES, Firmware, SensorSample
from sitl.rigid_body import BodyState, RigidBody, quat_to_euler
from sitl.rotors import Rotors
from sitl.sensors import Baro, Battery, Imu
from sitl.wind import DrydenWind

PHYSICS_HZ = 1000
FW_HZ = 100  # the firmware's FC_LOOP_HZ
BARO_HZ = 50
MOTOR_EFFICIENCY = 0.7  # electrical -> shaft power (assumed)


class ReferenceVehicle:
    """NumPy rigid body with the rotor model: the default physics backend."""

    def __init__(self, af: Airframe, state: BodyState | None = None) -> None:
        self.af = af
        self.body = RigidBody(af, state)
        self.rotors = Rotors(af)
        self.ext_force_w = np.zeros(3)
        self.ext_torque_b = np.zeros(3)

    @property
    def wind_ned(self) -> np.ndarray:
        """Wind velocity (NED)."""
        return self.body.wind_ned

    @wind_ned.setter
    def wind_ned(self, v) -> None:
        self.body.wind_ned = np.asarray(v, dtype=float)

    @property
    def state(self) -> BodyState:
        """Ground truth."""
        return self.body.s

    @property
    def hard_contacts(self) -> int:
        """Touchdowns faster than 0.5 m/s."""
        return self.body.contact_impulses

    collisions = 0  # a flat ground only: nothing to collide with
    collision_log: tuple = ()

    def step(self, u: np.ndarray, dt: float) -> None:
        """Advance the rotors and the body by ``dt`` under motor commands ``u``."""
        self.rotors.step(u, dt)
        f, tau = self.rotors.body_wrench()
        self.body.step(f, tau + self.ext_torque_b, dt, self.ext_force_w)

    def specific_force_body(self) -> np.ndarray:
        """Ideal accelerometer reading."""
        return self.body.specific_force_body()

    imu_specific_force_body = specific_force_body  # flat ground, landing by clamping: no impulses

    def electrical_current_a(self, voltage_v: float) -> float:
        """Battery current drawn by the motors: sum(km w^3) / (eta V)."""
        r = self.rotors
        return float((r.km * r.w**3).sum() / (MOTOR_EFFICIENCY * max(voltage_v, 1.0)))


BACKENDS = ("reference", "pybullet")


def make_vehicle(cfg: LockstepConfig, af: Airframe):
    """The physics backend a config names."""
    if cfg.backend == "reference":
        return ReferenceVehicle(af, cfg.initial_state)
    if cfg.backend == "pybullet":
        from sitl.vehicle import PybulletVehicle

        world = None
        start = cfg.initial_state.pos_m if cfg.initial_state is not None else (0.0, 0.0, 0.0)
        yaw = 0.0
        if cfg.world is not None:
            from sitl.worlds import make_world

            world = make_world(cfg.world, cfg.seed)
            start, yaw = (world.start[0], world.start[1], 0.0), world.start[2]
        return PybulletVehicle(af, start, yaw, gui=cfg.gui, world=world)
    raise VegError(f"unknown physics backend {cfg.backend!r}; valid: {', '.join(BACKENDS)}")


@dataclass
class Sample:
    """One logged step of ground truth and firmware state."""

    t_s: float
    pos: np.ndarray
    vel: np.ndarray
    euler: np.ndarray
    rate: np.ndarray
    motor_u: np.ndarray
    mode: str
    armed: bool
    est_pos: np.ndarray


@dataclass
class LockstepConfig:
    """What to simulate."""

    seed: int = 0
    airframe: str = "veg_quad"
    mocap: bool = True  # feed ground-truth VISION_POSITION_ESTIMATE
    mocap_hz: float = 30.0
    mocap_latency_s: float = 0.0
    heartbeat: bool = True  # send companion heartbeats at 1 Hz
    sensor_noise: bool = True
    esc_telemetry: bool = True
    param_path: str | None = None
    log_every: int = 50  # physics steps between log samples (20 Hz)
    initial_state: BodyState | None = None
    params: dict[str, float] = field(default_factory=dict)
    backend: str = "reference"  # "reference" (NumPy) or "pybullet"
    gui: bool = False
    wind_m_s: float = 0.0  # steady wind (plus Dryden turbulence when > 0)
    wind_dir_rad: float = 0.0  # direction the wind blows towards, from north
    turbulence: bool = True
    faults: list = field(default_factory=list)  # sitl.faults.Fault
    world: str | None = None  # sitl.worlds name (pybullet backend); None: a flat ground
    decode_fc_output: bool = True  # parse what the FC sends (tests); off for pure speed


class Lockstep:
    """Firmware + physics + sensors, stepped together on the simulation clock."""

    def __init__(self, config: LockstepConfig | None = None, vehicle: Any = None) -> None:
        self.cfg = config or LockstepConfig()
        self.rng = np.random.default_rng(self.cfg.seed)
        self.af = load_airframe(self.cfg.airframe)
        self.vehicle = vehicle or make_vehicle(self.cfg, self.af)
        self.fw = Firmware(self.cfg.param_path)
        for name, value in self.cfg.params.items():
            self.fw.set_param(name, value)
        self.imu = Imu(self.rng, FW_HZ, noise=self.cfg.sensor_noise)
        self.baro = Baro(self.rng, noise=self.cfg.sensor_noise)
        self.battery = Battery()
        self.mav = dialect.load()
        self.codec = Codec(1, 191)  # the companion's nav component
        self.vio_codec = Codec(1, 197)
        self.scanner = FrameScanner()
        self.t_us = 0
        self.step_count = 0
        self.u = np.zeros(4)
        self.rx_pending = bytearray()
        self.messages: list[Any] = []
        self.log: list[Sample] = []
        self.imu_ok = True
        self.baro_ok = True
        self.vision_enabled = True
        # added to the mocap position the FC is sent [m, NED]: a test's stand-in for a VIO
        # estimate that drifts
        self.vision_offset_m = np.zeros(3)
        self.heartbeat_enabled = self.cfg.heartbeat
        self.voltage_v = 12.6
        self.current_a = 0.0
        self._last_baro_pa = self.baro.read(0.0)
        self._next_mocap_us = 0
        self._next_hb_us = 0
        self._mocap_queue: list[tuple[int, bytes]] = []
        self.ticks_hook: list[Callable[[Lockstep], None]] = []
        # (t_us, bytes to the FC, bytes from it) at every firmware step: a tlog of the UART
        self.uart_tap: Callable[[int, bytes, bytes], None] | None = None
        # a router between the companion side (send, messages) and the UART: to_fc(bytes)
        # -> bytes the FC receives, from_fc(bytes) -> messages for the companion side
        self.uart_bridge: Any = None
        self.esc_telemetry_enabled = self.cfg.esc_telemetry
        self.wind = DrydenWind(np.random.default_rng(self.cfg.seed + 7919), self.cfg.wind_m_s,
                               self.cfg.wind_dir_rad, dt_s=1.0 / FW_HZ,
                               turbulence=self.cfg.turbulence)
        self.faults = FaultInjector(list(self.cfg.faults))
        if self.cfg.faults:
            self.ticks_hook.append(self.faults)

    # ---- time ----
    @property
    def t_s(self) -> float:
        """Simulation time [s]."""
        return self.t_us * 1e-6

    def send(self, msg: Any, codec: Codec | None = None) -> None:
        """Send a MAVLink message to the FC's UART (packed, delivered on the next FC step)."""
        self.rx_pending += (codec or self.codec).pack(msg)

    def send_at(self, msg: Any, deliver_us: int, codec: Codec | None = None) -> None:
        """Send ``msg`` to the FC's UART once the simulation reaches ``deliver_us`` (a
        companion output that took that long to compute: VIO)."""
        self._mocap_queue.append((int(deliver_us), (codec or self.vio_codec).pack(msg)))
        self._mocap_queue.sort(key=lambda item: item[0])

    def step(self) -> None:
        """One firmware period: the FC steps once, then the physics runs 1000/FW_HZ steps of
        1 ms under the motor commands it produced (as the real ESCs hold them)."""
        dt = 1.0 / PHYSICS_HZ
        n = PHYSICS_HZ // FW_HZ
        self._firmware_step()
        if self.cfg.wind_m_s > 0:
            self.vehicle.wind_ned = self.wind.step()
        vehicle, u = self.vehicle, self.u
        for _ in range(n):
            vehicle.step(u, dt)
        v, a = self.battery.step(self.vehicle.electrical_current_a(self.voltage_v), n * dt)
        self.voltage_v, self.current_a = v, a
        self.step_count += n
        self.t_us = self.step_count * (1_000_000 // PHYSICS_HZ)
        if self.step_count % self.cfg.log_every == 0:
            self._log()
        for hook in self.ticks_hook:
            hook(self)

    def _firmware_step(self) -> None:
        s = self.vehicle.state
        imu = self.imu.read(s.rate_rad_s, self.vehicle.imu_specific_force_body())
        if self.step_count % (PHYSICS_HZ // BARO_HZ) == 0:
            self._last_baro_pa = self.baro.read(float(s.pos_m[2]))
            baro_new = True
        else:
            baro_new = False
        self._companion_traffic()
        sample = SensorSample(
            t_us=self.t_us,
            gyro_rad_s=imu.gyro_rad_s,
            accel_m_s2=imu.accel_m_s2,
            baro_pa=self._last_baro_pa,
            battery_v=self.voltage_v,
            battery_a=self.current_a,
            esc_rpm=self.vehicle.rotors.rpm() if self.esc_telemetry_enabled else None,
            imu_ok=self.imu_ok,
            baro_ok=self.baro_ok and baro_new,
            battery_ok=True,
        )
        rx = bytes(self.rx_pending)
        self.rx_pending.clear()
        if self.uart_bridge is not None:  # the companion's router between them (demo)
            rx = self.uart_bridge.to_fc(rx)
        self.u, tx = self.fw.step(sample, rx)
        if self.uart_tap is not None:
            self.uart_tap(self.t_us, rx, tx)
        if tx:
            self.fc_tx(tx)
        if self.uart_bridge is not None:
            self.messages.extend(self.uart_bridge.from_fc(tx))

    def fc_tx(self, data: bytes) -> None:
        """What the FC's UART sent this step (the bridge overrides this to forward it)."""
        if self.cfg.decode_fc_output and self.uart_bridge is None:
            self.messages.extend(self.scanner.feed(data))

    def _companion_traffic(self) -> None:
        mav = self.mav
        if self.heartbeat_enabled and self.t_us >= self._next_hb_us:
            self.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_ONBOARD_CONTROLLER,
                                                     mav.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))
            self._next_hb_us += 1_000_000
        if self.cfg.mocap and self.vision_enabled and self.t_us >= self._next_mocap_us:
            s = self.vehicle.state
            roll, pitch, yaw = quat_to_euler(s.q)
            cov = [float("nan")] * 21
            cov[0] = cov[6] = cov[11] = 1e-4
            msg = mav.MAVLink_vision_position_estimate_message(
                self.t_us, *map(float, s.pos_m + self.vision_offset_m), float(roll), float(pitch),
                float(yaw), cov, 0
            )
            deliver_us = self.t_us + int(self.cfg.mocap_latency_s * 1e6)
            self._mocap_queue.append((deliver_us, self.vio_codec.pack(msg)))
            self._next_mocap_us += int(1e6 / self.cfg.mocap_hz)
        while self._mocap_queue and self._mocap_queue[0][0] <= self.t_us:
            self.rx_pending += self._mocap_queue.pop(0)[1]

    def _log(self) -> None:
        s = self.vehicle.state
        d = self.fw.debug()
        self.log.append(
            Sample(self.t_s, s.pos_m.copy(), s.vel_m_s.copy(), quat_to_euler(s.q),
                   s.rate_rad_s.copy(), self.u.copy(), d.mode_name, bool(d.armed),
                   np.array(list(d.pos)))
        )

    # ---- flight-test helpers ----
    def run(self, seconds: float) -> None:
        """Advance the simulation by ``seconds`` (in firmware periods)."""
        for _ in range(round(seconds * FW_HZ)):
            self.step()

    def run_until(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        """Step until ``pred()`` holds (checked every FC step) or the timeout; return pred()."""
        end = self.step_count + int(timeout_s * PHYSICS_HZ)
        while self.step_count < end:
            self.step()
            if pred():
                return True
        return pred()

    def command(self, command: int, *params: float, timeout_s: float = 1.0) -> int:
        """COMMAND_LONG to the FC; returns the COMMAND_ACK result (-1 when none arrives)."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        start = len(self.messages)
        self.send(self.mav.MAVLink_command_long_message(1, 1, command, 0, *p))
        result: list[int] = []

        def acked() -> bool:
            for m in self.messages[start:]:
                if m.get_type() == "COMMAND_ACK" and m.command == command:
                    result.append(m.result)
                    return True
            return False

        self.run_until(acked, timeout_s)
        return result[0] if result else -1

    def set_mode(self, name: str) -> int:
        """DO_SET_MODE with the PX4 encoding the firmware uses."""
        main, sub = PX4_MODES[name]
        return self.command(self.mav.MAV_CMD_DO_SET_MODE, 1, main, sub)

    def arm(self, force: bool = False) -> int:
        """Arm through MAVLink."""
        return self.command(self.mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196 if force else 0)

    def goto(self, north: float, east: float, down: float, yaw: float = 0.0,
             vel: tuple[float, float, float] | None = None) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED (position + yaw, and velocity feed-forward)."""
        mask = 0b0000_1001_1111_1000  # use x, y, z and yaw only
        v = (0.0, 0.0, 0.0)
        if vel is not None:
            mask = 0b0000_1001_1100_0000  # position, velocity and yaw
            v = vel
        self.send(self.mav.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, self.mav.MAV_FRAME_LOCAL_NED, mask, north, east, down, *v, 0, 0, 0,
            yaw, 0))

    def stream_target(self, north: float, east: float, down: float, seconds: float,
                      yaw: float = 0.0, hz: float = 20.0) -> None:
        """Stream a position target at ``hz`` for ``seconds`` (as the executor does)."""
        for _ in range(int(seconds * hz)):
            self.goto(north, east, down, yaw)
            self.run(1.0 / hz)

    def mode(self) -> str:
        """Current firmware mode name."""
        return self.fw.debug().mode_name

    def wait_healthy(self, timeout_s: float = 5.0) -> bool:
        """Attitude settled and (with mocap) a fresh position estimate."""
        def healthy() -> bool:
            d = self.fw.debug()
            return bool(d.att_ok) and (not self.cfg.mocap or bool(d.vision_ok))

        return self.run_until(healthy, timeout_s)

    def truth_euler_deg(self) -> np.ndarray:
        """Ground-truth roll, pitch, yaw in degrees."""
        return np.degrees(quat_to_euler(self.vehicle.state.q))


#: Veg mode name -> PX4 (main mode, sub mode), as the firmware encodes them.
PX4_MODES = {
    "STABILIZED": (7, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "OFFBOARD": (6, 0),
    "MISSION": (4, 4), "HOLD": (4, 3), "TAKEOFF": (4, 2), "LAND": (4, 6), "RTL": (4, 5),
}
assert set(PX4_MODES) | {"MOTOR_LOSS"} == set(MODES)

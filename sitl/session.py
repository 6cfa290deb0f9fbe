"""``veg sim``: the simulator as a running vehicle, with the FC's UART on a real socket.

The lockstep simulation (physics + the real firmware) runs on the simulation clock, paced
to the wall clock by ``speed`` (1 = real time, N times faster, or as fast as the CPU allows).
The FC's UART is exposed like ArduPilot SITL's, on TCP 5760 by default, so the companion,
MAVProxy or a pymavlink script connect to it as to a real flight controller. Ground truth
(pose, velocity, rotor speeds, mode, faults) is appended to ``groundtruth.csv`` once per
simulated second, so a crash keeps what was written.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from companion.airframe import load_airframe
from companion.errors import VegError
from companion.link.framing import Codec
from companion.link.transports import Transport, open_transport, register_inproc
from sitl.faults import Fault
from sitl.lockstep import FW_HZ, Lockstep, LockstepConfig
from sitl.rigid_body import quat_to_euler

GT_COLUMNS = ["t_s", "n_m", "e_m", "d_m", "vn_m_s", "ve_m_s", "vd_m_s", "roll_rad", "pitch_rad",
              "yaw_rad", "p_rad_s", "q_rad_s", "r_rad_s", "w0_rad_s", "w1_rad_s", "w2_rad_s",
              "w3_rad_s", "mode", "armed", "faults"]


#: Source component of the simulator's SYSTEM_TIME (MAV_COMP_ID_SYSTEM_CONTROL).
SIM_CLOCK_COMP_ID = 250


class SimError(VegError):
    """The simulation cannot go on (firmware failure, non-finite state)."""


@dataclass
class SessionConfig:
    """What ``veg sim`` runs."""

    world: str = "maze"
    seed: int = 0
    mocap: bool = False
    wind_m_s: float = 0.0
    faults: list[Fault] = field(default_factory=list)
    speed: float = 1.0  # math.inf: as fast as possible
    fc: str = "tcpin:0.0.0.0:5760"
    gui: bool = False
    out_dir: Path = Path("results/sim/run")
    duration_s: float = math.inf
    airframe: str = "veg_quad"


class GroundTruthWriter:
    """Appends ground truth rows; flushes so that a killed run keeps its data."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._f = path.open("w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(GT_COLUMNS)
        self.rows = 0

    def write(self, sim: Lockstep) -> None:
        """Append the current state."""
        s = sim.vehicle.state
        d = sim.fw.debug()
        active = "|".join(f.describe() for f in sim.faults.active)
        self._w.writerow([f"{sim.t_s:.3f}", *np.round(s.pos_m, 4), *np.round(s.vel_m_s, 4),
                          *np.round(quat_to_euler(s.q), 5), *np.round(s.rate_rad_s, 4),
                          *np.round(sim.vehicle.rotors.w, 2), d.mode_name, int(d.armed), active])
        self.rows += 1

    def flush(self) -> None:
        """Push buffered rows to disk."""
        self._f.flush()

    def close(self) -> None:
        """Flush and close."""
        if not self._f.closed:
            self._f.close()


class SimSession:
    """A running simulated vehicle behind a MAVLink endpoint."""

    def __init__(self, cfg: SessionConfig) -> None:
        self.cfg = cfg
        from sitl.worlds import make_world

        make_world(cfg.world, cfg.seed)  # validates the name before anything starts
        load_airframe(cfg.airframe)
        if cfg.fc.startswith("inproc:"):
            # the companion in this process opens the same name and gets the other end
            self.link: Transport = register_inproc(cfg.fc.split(":", 1)[1])
        else:
            self.link = open_transport(cfg.fc)
        self.sim = Lockstep(LockstepConfig(
            seed=cfg.seed, backend="pybullet", world=cfg.world, gui=cfg.gui, mocap=cfg.mocap,
            heartbeat=False, wind_m_s=cfg.wind_m_s, faults=list(cfg.faults),
            decode_fc_output=False, airframe=cfg.airframe,
        ))
        self.sim.fc_tx = self.link.write  # the FC's UART goes straight out on the socket
        self._clock_codec = Codec(1, SIM_CLOCK_COMP_ID)
        self._next_clock_s = 0.0
        self.gt = GroundTruthWriter(cfg.out_dir / "groundtruth.csv")
        self.wall_s = 0.0

    def _check(self) -> None:
        s = self.sim.vehicle.state
        if not (np.all(np.isfinite(s.pos_m)) and np.all(np.isfinite(s.q))):
            raise SimError(f"simulation state became non-finite at t={self.sim.t_s:.3f} s")

    def run(self, stop=None) -> dict:
        """Run until the duration, ``stop()`` or Ctrl-C; return a summary."""
        sim, cfg = self.sim, self.cfg
        t0 = time.monotonic()
        steps_per_gt = FW_HZ // 10  # ground truth at 10 Hz, flushed every second
        n = 0
        try:
            while sim.t_s < cfg.duration_s and not (stop and stop()):
                data = self.link.read()
                if data:
                    sim.rx_pending += data
                try:
                    sim.step()
                except VegError:
                    raise
                except Exception as err:  # the firmware library or physics failed
                    raise SimError(f"simulation failed at t={sim.t_s:.3f} s: {err}") from err
                self._check()
                self._publish_clock()
                n += 1
                if n % steps_per_gt == 0:
                    self.gt.write(sim)
                if n % FW_HZ == 0:
                    self.gt.flush()
                if math.isfinite(cfg.speed):
                    ahead = sim.t_s / cfg.speed - (time.monotonic() - t0)
                    if ahead > 0.002:
                        time.sleep(ahead)
        except KeyboardInterrupt:
            pass
        finally:
            self.wall_s = time.monotonic() - t0
            self.gt.close()
        return self.summary()

    def _publish_clock(self) -> None:
        """SYSTEM_TIME at 1 Hz with the simulation clock (the FC's TIMESYNC answers in it too)."""
        if self.sim.t_s < self._next_clock_s:
            return
        self._next_clock_s += 1.0
        msg = self.sim.mav.MAVLink_system_time_message(0, int(self.sim.t_s * 1000))
        self.link.write(self._clock_codec.pack(msg))

    def summary(self) -> dict:
        """What ran: times, real-time factor, final pose, faults, ground-truth file."""
        s = self.sim.vehicle.state
        return {
            "sim_s": round(self.sim.t_s, 3), "wall_s": round(self.wall_s, 3),
            "rtf": round(self.sim.t_s / self.wall_s, 2) if self.wall_s > 0 else math.nan,
            "final_ned_m": [round(float(v), 3) for v in s.pos_m],
            "mode": self.sim.fw.debug().mode_name, "faults": self.sim.faults.log,
            "groundtruth": str(self.gt.path), "rows": self.gt.rows,
        }

    def close(self) -> None:
        """Release the socket and the physics."""
        self.link.close()
        close = getattr(self.sim.vehicle, "close", None)
        if close:
            close()

"""Record a SITL flight for VIO: camera frames, the FC's HIGHRES_IMU stream and ground truth.

The vehicle flies a world's survey mission (maze, hall, field) through the companion's
executor on the real firmware (position from mocap, as the FC needs one to fly); the camera
renders at its frame rate from the true pose; the IMU samples are the FC's HIGHRES_IMU
messages (FC clock, the mean over each 10 ms, as the companion receives them over the
UART). VIO then runs on the recording, so it can be developed and benchmarked before it
closes the loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class VioRecording:
    """What VIO gets, and the truth to judge it by."""

    calibration: dict
    frames_t: list[float] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)  # grey uint8
    imu_t: list[float] = field(default_factory=list)
    imu_gyro: list[np.ndarray] = field(default_factory=list)  # FRD rad/s
    imu_accel: list[np.ndarray] = field(default_factory=list)  # FRD m/s^2 (specific force)
    gt_t: list[float] = field(default_factory=list)
    gt_pos: list[np.ndarray] = field(default_factory=list)  # NED m
    gt_q: list[np.ndarray] = field(default_factory=list)  # w x y z, NED <- FRD

    def arrays(self) -> dict[str, np.ndarray]:
        """Everything as arrays (for np.savez)."""
        return {"frames_t": np.array(self.frames_t), "frames": np.array(self.frames),
                "imu_t": np.array(self.imu_t), "imu_gyro": np.array(self.imu_gyro),
                "imu_accel": np.array(self.imu_accel), "gt_t": np.array(self.gt_t),
                "gt_pos": np.array(self.gt_pos), "gt_q": np.array(self.gt_q)}


def record_flight(seed: int = 0, width: int = 640, height: int = 480, workers: int = 2,
                  max_s: float = 60.0, hover_s: float = 2.0, world: str = "maze",
                  speed_m_s: float | None = None) -> VioRecording:
    """Fly the world's survey mission (``missions/<world>_survey.yaml``) in the seeded world
    and record it (see the module notes).

    Parameters
    ----------
    seed
        World and noise seed.
    width, height
        Camera image size [px].
    workers
        Render processes.
    max_s
        The flight is recorded for at most this long after take-off is commanded [s].
    hover_s
        Time on the ground, still, before the mission starts [s].
    world
        ``maze``, ``hall`` or ``field``.
    speed_m_s
        Cruise speed instead of the mission file's.
    """
    from companion.demo import mission_file
    from companion.mapping.navigator import Navigator
    from companion.mission.convert import mission_items
    from companion.mission.executor import MissionExecutor
    from companion.mission.protocol import MissionStore
    from companion.mission.schema import load_mission
    from companion.missionrun import MappedFlight, world_grid
    from sitl.camera import CameraModel, CameraPool
    from sitl.lockstep import Lockstep, LockstepConfig

    model = CameraModel(width, height)
    rec = VioRecording(calibration=model.calibration())
    sim = Lockstep(LockstepConfig(seed=seed, backend="pybullet", world=world))
    pool = CameraPool(world, seed, model, workers=workers)
    period = 1.0 / model.fps
    state = {"next_frame": 0.0, "imu_seen": 0}

    def on_tick(s) -> None:
        v = s.vehicle.state
        rec.gt_t.append(s.t_s)
        rec.gt_pos.append(v.pos_m.copy())
        rec.gt_q.append(np.asarray(v.q, dtype=float).copy())
        for m in s.messages[state["imu_seen"]:]:
            if m.get_type() == "HIGHRES_IMU":
                rec.imu_t.append(m.time_usec * 1e-6)
                rec.imu_gyro.append(np.array([m.xgyro, m.ygyro, m.zgyro]))
                rec.imu_accel.append(np.array([m.xacc, m.yacc, m.zacc]))
        state["imu_seen"] = len(s.messages)
        if s.t_s >= state["next_frame"]:
            state["next_frame"] += period
            while not pool.request(s.t_s, v.pos_m.copy(), np.asarray(v.q, float)):
                got = pool.frame(30.0)
                if got is not None:
                    rec.frames_t.append(got[0])
                    rec.frames.append(_grey(got[1]))

    try:
        sim.ticks_hook.append(on_tick)
        sim.wait_healthy(5)
        sim.run(hover_s)  # on the ground, still: the IMU's view of gravity and its biases
        mission = load_mission(mission_file(world))
        if speed_m_s is not None:
            mission = mission.model_copy(update={"speed_m_s": float(speed_m_s)})
        nav = Navigator(world_grid(sim.vehicle.world), v_max_m_s=mission.speed_m_s)
        ex = MissionExecutor(MissionStore(mission=mission_items(mission)), mission.origin,
                             mission.speed_m_s, navigator=nav)
        MappedFlight(sim, ex, nav, seed).fly(timeout_s=max_s)
        while pool.in_flight:
            got = pool.frame(30.0)
            if got is None:
                break
            rec.frames_t.append(got[0])
            rec.frames.append(_grey(got[1]))
    finally:
        pool.close()
        sim.vehicle.close()
    order = np.argsort(rec.frames_t)
    rec.frames_t = [rec.frames_t[i] for i in order]
    rec.frames = [rec.frames[i] for i in order]
    return rec


def _grey(rgb: np.ndarray) -> np.ndarray:
    from companion.vio.sources import to_grey

    return to_grey(rgb)

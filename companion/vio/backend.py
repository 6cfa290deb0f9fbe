"""VIO back end: a fixed-lag smoother over keyframes with preintegrated IMU factors and
visual landmark factors (GTSAM).

Variables per keyframe k: X(k) the body pose (world <- FRD body), V(k) the velocity, B(k)
the IMU biases. World = NED at the start: z along gravity, x along the body's first
heading. Factors:

* IMU: ``ImuFactor`` on the IMU samples between keyframes, preintegrated on the manifold
  (Forster, Carlone, Dellaert & Scaramuzza, TRO 2017), gravity +z (``MakeSharedD``); bias
  random walk as ``BetweenFactorConstantBias`` scaled by sqrt(dt).
* Vision: a landmark L(j) per track once triangulated (``triangulatePoint3`` from the
  estimated camera poses, accepted when in front of every camera and within 2 px), then a
  ``GenericProjectionFactorCal3_S2`` per observation through the camera-IMU extrinsics,
  with a Huber loss against the outliers the front end missed. After each update a landmark
  whose newest observation is more than ``outlier_px`` from its projection, or that the
  newest camera has behind it or within ``min_depth_m``, is rejected: its factors are
  removed with the next update and its track is not used again (ORB-SLAM's and VINS-Mono's
  outlier rejection after optimisation). Huber bounds a bad observation's pull but not its
  Jacobian: a KLT track that slid along a wall's edge dragged its landmark to 8 cm before
  the camera, and the next Gauss-Newton step threw the pose 2 m (recorded maze flight).
* Initialisation: the vehicle starts at rest (on the ground), and VIO waits for a still
  window (``rest_window`` IMU samples with small spread: a vehicle settling on its legs
  after boot rotates slowly, and averaging that in is a gyro-bias error): its mean
  accelerometer gives roll and pitch (gravity direction), its mean gyro the gyro bias;
  position 0, velocity 0, yaw 0 as priors. Metric scale comes from the IMU: the landmarks
  are triangulated from poses the IMU factors hold in metres. (An in-flight initialisation
  from a moving start, VINS-Mono's visual-inertial alignment, is not built.)

The smoother is ``IncrementalFixedLagSmoother`` (iSAM2, Kaess et al., IJRR 2012: what is
older than ``lag_s`` marginalised, relinearised at every update); ``BatchFixedLagSmoother``
(Levenberg-Marquardt over the whole window at each keyframe) is the option. Recorded
640x480 flights, seed 0 (ATE after SE3 alignment, ms per frame on one core of this 2-core
VM): maze 0.5 m/s 0.057 m / 21 ms against batch 0.075 m / 47 ms; maze 1.0 m/s 0.028 / 28
against 0.027 / 57; hall 0.110 / 16 against 0.096 / 30; open field 0.430 / 14 against
0.323 / 18. Between keyframes the state is predicted from the preintegrated IMU,
so a pose comes out at the camera rate. A failed update (indeterminate system) resets the
estimator from the last good state and counts a reset (``reset_counter``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, L, V, X

from companion.vio.calibration import CameraCalibration
from companion.vio.frontend import TrackedFrame

G_M_S2 = 9.81


@dataclass(frozen=True)
class VioConfig:
    """Noise models and window (defaults: MPU-9250 densities, inflated for the 100 Hz
    averaged HIGHRES_IMU stream and model errors)."""

    gyro_noise_density: float = 1e-3  # rad/s/sqrt(Hz)
    accel_noise_density: float = 1e-2  # m/s^2/sqrt(Hz)
    gyro_bias_walk: float = 1e-4  # rad/s^2/sqrt(Hz)
    accel_bias_walk: float = 1e-3  # m/s^3/sqrt(Hz)
    pixel_sigma: float = 2.0  # KLT + rendering noise; 1 px made the 640 px runs diverge
    lag_s: float = 2.5  # the window [s]: 3.0 cost 7 % more time a frame on the recorded
    # 1 m/s maze, and its ATE was no better there or on the 0.5 m/s maze and the hall (SE3
    # 0.024 / 0.035 / 0.078 m, 0.025 / 0.031 / 0.062 with 2.5; 2.0: 0.027 / 0.033 / 0.059)
    extra_iterations: int = 0  # more iSAM2 updates per keyframe (one Gauss-Newton step
    # each): 1 cost 3-6 ms a frame and gained nothing on recorded maze and hall flights
    # (ATE 0.031 / 0.070 / 0.116 m with it, 0.031 / 0.060 / 0.115 without)
    smoother: str = "incremental"  # IncrementalFixedLagSmoother (iSAM2) or "batch"
    # (BatchFixedLagSmoother: Levenberg-Marquardt over the whole window each keyframe, 2x
    # the time per frame; module notes)
    isam_relinearize_skip: int = 1  # iSAM2 relinearises every update (GTSAM's default, 10,
    # left stale linearisation points in the window: 1.4 m ATE through a camera blackout)
    isam_relinearize_threshold: float = 0.01
    batch_iterations: int = 10
    lm_relative_tol: float = 1e-2  # Levenberg-Marquardt stops when an iteration lowers the
    # error by less than this fraction: on recorded maze and hall flights 1e-2 gave the same
    # ATE as GTSAM's default 1e-5 (to the millimetre) in 40 % less time per frame
    min_obs_triangulate: int = 3
    max_reproj_px: float = 2.0
    outlier_px: float = 10.0  # a landmark whose newest observation lies this far (5 pixel
    # sigmas) from its projection after an update, or that is behind or within min_depth_m
    # of the newest camera, is an outlier: its factors are removed (module notes)
    min_depth_m: float = 0.2
    max_depth_m: float = 30.0
    min_ray_angle_deg: float = 1.5  # triangulation baseline: rays this far apart at least
    zupt_parallax_px: float = 0.5  # image still and ...
    zupt_gyro_rad_s: float = 0.05  # ... rates this small since the last keyframe: at rest
    zupt_min_tracks: int = 20  # "image still" needs tracks to be evidence: a black frame
    # has no parallax because it has no tracks, and a ZUPT on one pinned a vehicle flying at
    # 0.8 m/s to zero velocity (a 0.5 s blackout ended in a 70 m error)
    landmark_prior_m: float = 5.0  # weak prior at the triangulated point: keeps a landmark
    # whose poses left the window well-posed (no indeterminate system), barely biases it
    # static initialisation: the last rest_window IMU samples must be still
    rest_window: int = 50  # 0.5 s at 100 Hz
    rest_gyro_std_rad_s: float = 0.005  # the vehicle settling on its legs at boot rotates
    rest_accel_std_m_s2: float = 0.05  # at ~0.03 rad/s: averaged in, that is a gyro-bias
    # error that tilts the estimate ~1.7 deg/s and flies it away on the ground


@dataclass
class VioState:
    """One estimate."""

    t_s: float
    pos: np.ndarray  # world NED [m]
    q: np.ndarray  # w x y z, world <- body
    vel: np.ndarray
    keyframe: bool
    landmarks: int
    reset_counter: int
    tracking: str = "ok"  # "init" | "ok" | "degraded" (few landmarks: IMU carries) | "lost"
    features: int = 0  # tracks in the frame


#: Fewer landmarks in view than this and the estimate leans on the IMU: "degraded".
MIN_LANDMARKS_OK = 20
LOST_AFTER_RESET_S = 1.0  # "lost" for this long after a reset


@dataclass
class _Track:
    obs: list[tuple[int, np.ndarray]] = field(default_factory=list)  # (keyframe, pixel)
    key: int | None = None  # landmark symbol once triangulated


@dataclass(frozen=True)
class _Camera:
    """A keyframe's camera: its gtsam pose and, for numpy, its rotation and centre."""

    pose: gtsam.Pose3  # world <- camera
    rot: np.ndarray  # (3, 3)
    centre: np.ndarray  # (3,) world [m]

    @staticmethod
    def of(body_pose: gtsam.Pose3, body_P_cam: gtsam.Pose3) -> _Camera:
        cam = body_pose.compose(body_P_cam)
        return _Camera(cam, np.asarray(cam.rotation().matrix()), np.asarray(cam.translation()))


def depth_sigma_m(point: np.ndarray, centres, ray_sigma_rad: float) -> float:
    """Depth uncertainty [m] of a point seen from camera ``centres`` (oldest first), along
    the ray of the last: ``d sigma / sin theta``, theta the widest angle between its rays and
    sigma the angular noise of one ray (two-view triangulation; the stereo rule sigma_Z =
    Z^2 sigma_px / (f B) with B = Z theta). Seen along the direction of flight a point has
    almost no parallax and its depth is anywhere on the ray: in the map such a point is a
    wall in the middle of a corridor. inf with fewer than two views."""
    if len(centres) < 2:
        return math.inf
    rays = np.asarray(point, float) - np.asarray(centres, float)
    dist = np.linalg.norm(rays, axis=1)
    rays /= np.maximum(dist[:, None], 1e-9)
    cos_min = float(np.clip((rays @ rays.T).min(), -1.0, 1.0))
    sin_widest = math.sqrt(max(0.0, 1.0 - cos_min * cos_min))
    return float(dist[-1]) * ray_sigma_rad / max(sin_widest, 1e-9)


def _widest_deg(rays: np.ndarray) -> np.ndarray:
    """The widest angle [deg] between any two of each set's unit rays (m, n, 3): the arccos
    of their smallest cosine."""
    cos_min = np.einsum("mid,mjd->mij", rays, rays).min(axis=(1, 2))
    return np.degrees(np.arccos(np.clip(cos_min, -1.0, 1.0)))


class VioBackend:
    """Feed IMU samples and tracked frames in time order; read states out."""

    def __init__(self, calib: CameraCalibration, config: VioConfig | None = None,
                 origin_ned: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 origin_yaw_rad: float = 0.0) -> None:
        self.calib = calib
        self.origin = np.asarray(origin_ned, dtype=float)  # where the vehicle starts (home)
        self.origin_yaw = float(origin_yaw_rad)
        self.cfg = config or VioConfig()
        c = self.cfg
        p = gtsam.PreintegrationParams.MakeSharedD(G_M_S2)
        p.setGyroscopeCovariance(c.gyro_noise_density ** 2 * np.eye(3))
        p.setAccelerometerCovariance(c.accel_noise_density ** 2 * np.eye(3))
        p.setIntegrationCovariance(1e-8 * np.eye(3))
        self.pre_params = p
        self.K = gtsam.Cal3_S2(calib.fx, calib.fy, 0.0, calib.cx, calib.cy)
        self.body_P_cam = gtsam.Pose3(gtsam.Rot3(calib.r_body_cam), calib.t_body_cam)
        self.pix_noise = gtsam.noiseModel.Robust.Create(
            gtsam.noiseModel.mEstimator.Huber.Create(1.345),
            gtsam.noiseModel.Isotropic.Sigma(2, c.pixel_sigma))
        self.reset_counter = 0
        self._rest_acc: list[np.ndarray] = []
        self._rest_gyro: list[np.ndarray] = []
        self._started = False
        self._k = -1
        self._t_last_imu: float | None = None
        self._last_sample: tuple[np.ndarray, np.ndarray] | None = None
        self._max_rate = 0.0  # largest bias-corrected rate since the last keyframe
        self.zupts = 0
        self._reset_t = -np.inf
        self._tracks: dict[int, _Track] = {}
        self._rejected: set[int] = set()  # outlier tracks: never used again
        self._remove_keys: set[int] = set()  # their landmarks: factors go at the next update
        self.outliers = 0  # landmarks rejected
        self._next_landmark = 0
        self.states: list[VioState] = []

    # ---- setup ----
    def _start(self, t_s: float) -> None:
        acc = np.mean(self._rest_acc[-self.cfg.rest_window:], axis=0)
        gyro = np.mean(self._rest_gyro[-self.cfg.rest_window:], axis=0)
        # at rest the specific force is -g in body axes: roll/pitch from its direction
        roll = math.atan2(-acc[1], -acc[2])
        pitch = math.atan2(acc[0], math.hypot(acc[1], acc[2]))
        r0 = gtsam.Rot3.RzRyRx(roll, pitch, self.origin_yaw)
        self._bias = gtsam.imuBias.ConstantBias(np.zeros(3), gyro)
        self._state = gtsam.NavState(gtsam.Pose3(r0, self.origin), np.zeros(3))
        self._new_smoother()
        self._k = 0
        g = gtsam.NonlinearFactorGraph()
        g.add(gtsam.PriorFactorPose3(X(0), self._state.pose(), gtsam.noiseModel.Diagonal.Sigmas(
            np.array([0.01, 0.01, 1e-3, 1e-3, 1e-3, 1e-3]))))  # yaw/position: the gauge
        g.add(gtsam.PriorFactorVector(V(0), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, 0.01)))
        g.add(gtsam.PriorFactorConstantBias(B(0), self._bias, gtsam.noiseModel.Diagonal.Sigmas(
            np.array([0.1, 0.1, 0.1, 5e-3, 5e-3, 5e-3]))))
        v = gtsam.Values()
        v.insert(X(0), self._state.pose())
        v.insert(V(0), self._state.velocity())
        v.insert(B(0), self._bias)
        self._update(g, v, {X(0): t_s, V(0): t_s, B(0): t_s})
        self._pim = gtsam.PreintegratedImuMeasurements(self.pre_params, self._bias)
        self._t_kf = t_s
        self._t_last_imu = max(self._t_last_imu or t_s, t_s)
        self._started = True

    def _new_smoother(self) -> None:
        if self.cfg.smoother == "batch":  # Levenberg-Marquardt over the whole window
            lm = gtsam.LevenbergMarquardtParams()
            lm.setMaxIterations(self.cfg.batch_iterations)
            lm.setRelativeErrorTol(self.cfg.lm_relative_tol)
            self.smoother = gtsam.BatchFixedLagSmoother(self.cfg.lag_s, lm)
        else:
            params = gtsam.ISAM2Params()
            params.setRelinearizeThreshold(self.cfg.isam_relinearize_threshold)
            params.relinearizeSkip = self.cfg.isam_relinearize_skip
            self.smoother = gtsam.IncrementalFixedLagSmoother(self.cfg.lag_s, params)
        self.estimate = gtsam.Values()
        self._remove_keys = set()  # factors of the smoother before, if any

    def _update(self, graph, values, stamps: dict[int, float]) -> None:
        ts = gtsam.FixedLagSmootherKeyTimestampMap()
        for key, t in stamps.items():
            ts.insert((key, t))
        self.smoother.update(graph, values, ts, self._factors_of(self._remove_keys))
        self._remove_keys = set()
        for _ in range(self.cfg.extra_iterations if self.cfg.smoother != "batch" else 0):
            self.smoother.update()  # iSAM2 takes one Gauss-Newton step per update
        self.estimate = self.smoother.calculateEstimate()

    def _factors_of(self, keys: set[int]) -> list[int]:
        """The smoother's indices of the projection factors on any of ``keys``. The
        landmark keeps its prior (it stays well-posed until it is marginalised) and what
        marginalisation made of its older factors: that linear factor holds poses and
        velocities too, and removing it unanchored the window (ATE 0.08 -> 0.44 m)."""
        if not keys:
            return []
        factors = self.smoother.getFactors()
        out = []
        for i in range(factors.size()):
            f = factors.at(i)
            if isinstance(f, gtsam.GenericProjectionFactorCal3_S2) and f.keys()[1] in keys:
                out.append(i)
        return out

    def _reject_outliers(self, k: int) -> None:
        """Mark the landmarks observed in keyframe ``k`` that its estimate contradicts
        (see ``outlier_px``): their factors go with the next update."""
        c = self.cfg
        seen = [(tid, tr) for tid, tr in self._tracks.items()
                if tr.key is not None and tr.obs and tr.obs[-1][0] == k
                and self.estimate.exists(tr.key)]
        if not seen:
            return
        cam = self.estimate.atPose3(X(k)).compose(self.body_P_cam)
        rot, centre = cam.rotation().matrix(), np.asarray(cam.translation(), float)
        pts = np.array([self.estimate.atPoint3(tr.key) for _, tr in seen])
        pc = (pts - centre) @ rot  # p_c = R^T (p_w - t), row-wise
        px = np.array([tr.obs[-1][1] for _, tr in seen])
        depth = pc[:, 2]
        uv = self._pixels(np.column_stack([pc[:, :2], np.where(depth > 1e-9, depth, 1.0)]))
        bad = (depth < c.min_depth_m) | (np.linalg.norm(uv - px, axis=1) > c.outlier_px)
        for (tid, tr), b in zip(seen, bad, strict=True):
            if b:
                self._remove_keys.add(tr.key)
                self._rejected.add(tid)
                del self._tracks[tid]
                self.outliers += 1

    def _pixels(self, pc: np.ndarray) -> np.ndarray:
        """Pinhole projection (Cal3_S2, no skew: what PinholeCameraCal3_S2.project gives) of
        points in camera axes (n, 3), all at once."""
        return np.column_stack([self.calib.fx * pc[:, 0] / pc[:, 2] + self.calib.cx,
                                self.calib.fy * pc[:, 1] / pc[:, 2] + self.calib.cy])

    def _gyro_bias(self) -> np.ndarray:
        return np.asarray(self._bias.gyroscope(), float) if self._started else np.zeros(3)

    # ---- inputs ----
    def add_imu(self, t_s: float, gyro: np.ndarray, accel: np.ndarray) -> None:
        """One IMU sample (FRD, specific force), taken as the rate at its stamp: between two
        samples the mean of the two is integrated (the midpoint rule, as VINS-Mono's
        preintegration), and a frame between two samples is reached with the latest one held
        (zero-order hold), so that every keyframe pose is the state at its image's time.
        (Holding each sample forward from its stamp instead put the IMU half a period, 5 ms,
        behind the camera: 0.65 m of error in one keyframe at a maze corner where the
        vehicle pitched 8.6 deg in 0.1 s. The FC's HIGHRES_IMU matches the true rate best
        at its stamp, checked against the SITL truth.)"""
        gyro, accel = np.asarray(gyro, float), np.asarray(accel, float)
        self._max_rate = max(self._max_rate, float(np.linalg.norm(gyro - self._gyro_bias())))
        if not self._started:
            self._rest_acc.append(accel)
            self._rest_gyro.append(gyro)
            del self._rest_acc[:-self.cfg.rest_window], self._rest_gyro[:-self.cfg.rest_window]
        elif self._last_sample is not None:
            held = self._last_sample
            self._last_sample = (0.5 * (held[0] + gyro), 0.5 * (held[1] + accel))
            self._integrate_to(t_s)
        self._last_sample = (gyro, accel)
        self._t_last_imu = t_s

    def _integrate_to(self, t_s: float) -> None:
        if self._t_last_imu is None or self._last_sample is None:
            return
        dt = t_s - self._t_last_imu
        if dt > 1e-9:
            gyro, accel = self._last_sample
            self._pim.integrateMeasurement(accel, gyro, dt)
            self._t_last_imu = t_s

    def _still(self) -> bool:
        """The last ``rest_window`` IMU samples are at rest (static initialisation, as
        OpenVINS's: gravity and the gyro bias are only observable from a still window)."""
        c = self.cfg
        if len(self._rest_acc) < c.rest_window:
            return False
        acc = np.asarray(self._rest_acc[-c.rest_window:])
        gyro = np.asarray(self._rest_gyro[-c.rest_window:])
        return bool(np.max(np.std(gyro, axis=0)) < c.rest_gyro_std_rad_s
                    and np.max(np.std(acc, axis=0)) < c.rest_accel_std_m_s2)

    def add_frame(self, tf: TrackedFrame) -> VioState | None:
        """A tracked frame; returns the estimate at its time (None before the start: until
        the IMU has been still for ``rest_window`` samples)."""
        if not self._started:
            if self._still():
                self._start(tf.t_s)
                return self._emit(tf, True)
            return None
        self._integrate_to(tf.t_s)
        if not tf.keyframe:
            pred = self._pim.predict(self._state, self._bias)
            return self._emit(tf, False, pred)
        try:
            self._add_keyframe(tf)
        except RuntimeError:  # gtsam's IndeterminantLinearSystemException and relatives
            self._reset(tf.t_s)
            self._reset_t = tf.t_s
        return self._emit(tf, True)

    # ---- keyframes ----
    def _add_keyframe(self, tf: TrackedFrame) -> None:
        c = self.cfg
        k = self._k + 1
        g = gtsam.NonlinearFactorGraph()
        vals = gtsam.Values()
        dt = max(tf.t_s - self._t_kf, 1e-3)
        g.add(gtsam.ImuFactor(X(k - 1), V(k - 1), X(k), V(k), B(k - 1), self._pim))
        sig = np.concatenate([np.full(3, c.accel_bias_walk), np.full(3, c.gyro_bias_walk)])
        g.add(gtsam.BetweenFactorConstantBias(B(k - 1), B(k), gtsam.imuBias.ConstantBias(),
                                              gtsam.noiseModel.Diagonal.Sigmas(
                                                  sig * math.sqrt(dt))))
        pred = self._pim.predict(self._state, self._bias)
        vals.insert(X(k), pred.pose())
        vals.insert(V(k), pred.velocity())
        vals.insert(B(k), self._bias)
        stamps = {X(k): tf.t_s, V(k): tf.t_s, B(k): tf.t_s}
        if (tf.parallax_px < c.zupt_parallax_px and self._max_rate < c.zupt_gyro_rad_s
                and tf.n_tracked >= c.zupt_min_tracks):
            # zero-velocity update: on the ground (or holding still) the image does not move
            # and the gyro reads its bias; without it the IMU alone drifts while no landmark
            # can be triangulated (no baseline), and the takeoff starts from a wrong state
            g.add(gtsam.PriorFactorVector(V(k), np.zeros(3),
                                          gtsam.noiseModel.Isotropic.Sigma(3, 0.01)))
            g.add(gtsam.BetweenFactorPose3(X(k - 1), X(k), gtsam.Pose3(),
                                           gtsam.noiseModel.Isotropic.Sigma(6, 0.005)))
            self.zupts += 1
        self._max_rate = 0.0
        poses = {k: pred.pose()}
        for key in range(max(0, k - 60), k):
            if self.estimate.exists(X(key)):
                poses[key] = self.estimate.atPose3(X(key))
        cams = {kk: _Camera.of(pose, self.body_P_cam) for kk, pose in poses.items()}
        seen = set()
        # the tracks in order: those with a landmark get this keyframe's factor, the others
        # with enough views are triangulated, all together (_triangulate_many), and their
        # factors then go into the graph in the same order
        order: list[tuple[_Track, np.ndarray | int]] = []  # (track, pixel or candidate)
        candidates: list[list] = []  # the usable observations of each track to triangulate
        for tid, px in zip(tf.ids.tolist(), tf.px, strict=True):
            if tid in self._rejected:
                continue
            seen.add(tid)
            tr = self._tracks.setdefault(tid, _Track())
            tr.obs.append((k, np.asarray(px, float)))
            if tr.key is not None and not self.estimate.exists(tr.key):
                tr.key = None  # marginalised: start the landmark again from the window
                tr.obs = [o for o in tr.obs if o[0] in poses]
            if tr.key is not None:
                order.append((tr, px))
                continue
            usable = [o for o in tr.obs if o[0] in poses]
            if len(usable) >= c.min_obs_triangulate:
                order.append((tr, len(candidates)))
                candidates.append(usable)
        points = self._triangulate_many(candidates, cams)
        for tr, px in order:
            if not isinstance(px, int):
                g.add(gtsam.GenericProjectionFactorCal3_S2(
                    gtsam.Point2(*px), self.pix_noise, X(k), tr.key, self.K, self.body_P_cam))
                stamps[tr.key] = tf.t_s
                continue
            usable, pt = candidates[px], points[px]
            if pt is None:
                continue
            tr.key = L(self._next_landmark)
            self._next_landmark += 1
            vals.insert(tr.key, pt)
            g.add(gtsam.PriorFactorPoint3(tr.key, pt, gtsam.noiseModel.Isotropic.Sigma(
                3, c.landmark_prior_m)))
            stamps[tr.key] = tf.t_s
            for kk, pp in usable:
                g.add(gtsam.GenericProjectionFactorCal3_S2(
                    gtsam.Point2(*pp), self.pix_noise, X(kk), tr.key, self.K, self.body_P_cam))
        for tid in [t for t in self._tracks if t not in seen]:
            del self._tracks[tid]  # lost tracks: their factors stay, no new ones
        if len(tf.ids):  # a lost track's id never comes back (frontend): forget it
            self._rejected.intersection_update(tf.ids.tolist())
        self._update(g, vals, stamps)
        self._k = k
        self._t_kf = tf.t_s
        self._take_estimate()
        self._reject_outliers(k)

    def _triangulate_many(self, tracks: list[list], cams: dict) -> list[np.ndarray | None]:
        """Landmarks from tracks' observations ``(keyframe, pixel)``, each None when its
        views do not fix it: too little baseline, behind or too near a camera, or a view
        that does not see it where it was tracked. ``cams`` maps each keyframe to its camera
        (``_Camera``). The checks run on all the tracks with as many views at once (one
        track at a time, numpy's call overhead was most of the cost: ~20 tracks a keyframe).
        """
        c = self.cfg
        out: list[np.ndarray | None] = [None] * len(tracks)
        by_views: dict[int, list[int]] = {}
        for i, obs in enumerate(tracks):
            by_views.setdefault(len(obs), []).append(i)
        slack_deg = 2.0 * math.degrees(c.max_reproj_px / min(self.calib.fx, self.calib.fy))
        for idx in by_views.values():
            views = [[cams[kk] for kk, _ in tracks[i]] for i in idx]
            px = np.array([[pp for _, pp in tracks[i]] for i in idx])  # (m, n, 2)
            rot = np.array([[v.rot for v in vs] for vs in views])  # (m, n, 3, 3)
            centres = np.array([[v.centre for v in vs] for vs in views])  # (m, n, 3)
            # The observed bearings first: a triangulated point that passes the reprojection
            # test below sees each ray within max_reproj_px / f of its bearing, so bearings
            # closer than min_ray_angle_deg less twice that cannot pass the baseline test.
            # Most failures are those (recorded 1 m/s maze flight: 1,800 of 2,160 calls,
            # and no success), and the check costs a tenth of gtsam's triangulation.
            bearing = np.stack([(px[..., 0] - self.calib.cx) / self.calib.fx,
                                (px[..., 1] - self.calib.cy) / self.calib.fy,
                                np.ones(px.shape[:2])], axis=-1)
            bearing = np.einsum("mnij,mnj->mni", rot, bearing)
            bearing /= np.linalg.norm(bearing, axis=2, keepdims=True)
            passed = _widest_deg(bearing) >= c.min_ray_angle_deg - slack_deg
            pts = np.full((len(idx), 3), np.nan)
            for j in np.flatnonzero(passed):
                meas = gtsam.Point2Vector([gtsam.Point2(*pp) for pp in px[j]])
                try:
                    pts[j] = gtsam.triangulatePoint3(
                        gtsam.Pose3Vector([v.pose for v in views[j]]), self.K, meas, 1e-9, True)
                except RuntimeError:
                    passed[j] = False
            if not passed.any():
                continue
            pts_s, rot_s, centres_s, px_s = pts[passed], rot[passed], centres[passed], px[passed]
            rays = pts_s[:, None, :] - centres_s
            rays /= np.maximum(np.linalg.norm(rays, axis=2, keepdims=True), 1e-9)
            ok = _widest_deg(rays) >= c.min_ray_angle_deg  # else the depth is not determined
            # the point in each camera's frame, p_c = R^T (p_w - t), and its pixels
            pc = np.einsum("mnji,mnj->mni", rot_s, pts_s[:, None, :] - centres_s)
            ok &= np.all((pc[..., 2] > c.min_depth_m) & (pc[..., 2] < c.max_depth_m), axis=1)
            uv = self._pixels(pc.reshape(-1, 3)).reshape(px_s.shape)
            ok &= np.all(np.linalg.norm(uv - px_s, axis=2) <= c.max_reproj_px, axis=1)
            for j, good in zip(np.flatnonzero(passed), ok, strict=True):
                if good:
                    out[idx[j]] = pts[j]
        return out

    def _restart(self, t_s: float, pose, pose_sigmas: np.ndarray, vel,
                 vel_sigma_m_s: float):
        """A new smoother from one state: a new keyframe index with priors on its pose,
        velocity and bias (kept). Returns the graph, values and stamps to add to and
        update with."""
        self.reset_counter += 1
        self._new_smoother()
        self._tracks.clear()
        self._k += 1
        k = self._k
        g = gtsam.NonlinearFactorGraph()
        g.add(gtsam.PriorFactorPose3(X(k), pose, gtsam.noiseModel.Diagonal.Sigmas(pose_sigmas)))
        g.add(gtsam.PriorFactorVector(V(k), vel, gtsam.noiseModel.Isotropic.Sigma(
            3, vel_sigma_m_s)))
        g.add(gtsam.PriorFactorConstantBias(B(k), self._bias,
                                            gtsam.noiseModel.Isotropic.Sigma(6, 0.05)))
        v = gtsam.Values()
        v.insert(X(k), pose)
        v.insert(V(k), vel)
        v.insert(B(k), self._bias)
        self._pim.resetIntegrationAndSetBias(self._bias)
        self._t_kf = t_s
        return g, v, {X(k): t_s, V(k): t_s, B(k): t_s}

    def _seed(self, g, v, stamps: dict, t_s: float, seeds, sigma_m: float) -> None:
        """Map points seen again as landmarks of keyframe ``self._k``: each seed (track id or
        -1, pixel, stored world point) a landmark with a prior of ``sigma_m`` at its stored
        position and a projection factor; a seed that is a track goes on being observed in
        the keyframes that follow (one already a landmark of this window is left alone)."""
        for tid, px, pt in seeds:
            tr = self._tracks.get(int(tid)) if tid >= 0 else None
            if tr is not None and tr.key is not None:
                continue
            key = L(self._next_landmark)
            self._next_landmark += 1
            if tid >= 0:
                if tr is None:
                    tr = self._tracks[int(tid)] = _Track([(self._k, np.asarray(px, float))])
                tr.key = key
            v.insert(key, np.asarray(pt, float))
            g.add(gtsam.PriorFactorPoint3(key, np.asarray(pt, float),
                                          gtsam.noiseModel.Isotropic.Sigma(3, sigma_m)))
            g.add(gtsam.GenericProjectionFactorCal3_S2(
                gtsam.Point2(*px), self.pix_noise, X(self._k), key, self.K, self.body_P_cam))
            stamps[key] = t_s

    def _take_estimate(self) -> None:
        """The newest keyframe's smoothed state and bias become the prediction's start."""
        k = self._k
        self._state = gtsam.NavState(self.estimate.atPose3(X(k)), self.estimate.atVector(V(k)))
        self._bias = self.estimate.atConstantBias(B(k))
        self._pim.resetIntegrationAndSetBias(self._bias)

    def _replace_state(self, tf: TrackedFrame, sent: bool = False) -> VioState:
        """The state for ``tf`` after a change to the estimate. ``sent``: the one emitted
        for it has gone out already and stays the record (``states``: what was sent); the
        next frame's state carries the change."""
        if not sent and self.states and self.states[-1].t_s == tf.t_s:
            self.states.pop()
        s = self._emit(tf, True)
        if sent:
            self.states.pop()
        return s

    def _reset(self, t_s: float) -> None:
        """Start a new estimator from the last good state (a new reset_counter)."""
        g, v, stamps = self._restart(t_s, self._state.pose(), np.full(6, 0.05),
                                     self._state.velocity(), 0.2)
        self._update(g, v, stamps)

    def relocalise(self, tf: TrackedFrame, r_world_body: np.ndarray, pos_ned_m: np.ndarray,
                   seeds=(), pose_sigma: tuple[float, float] = (0.05, 0.3),
                   seed_sigma_m: float = 0.1, sent: bool = False) -> VioState:
        """Start a new estimator at a pose found by relocalisation (a new reset_counter),
        for the keyframe ``tf`` just added; ``seeds`` (track id, pixel, world point) are map
        points seen again: they become landmarks at once, with a prior of ``seed_sigma_m``
        at their stored position, so the new window starts anchored to the old map.
        ``pose_sigma``: rotation [rad], position [m] of the pose prior (loose: a PnP pose
        from distant points is off by decimetres; the seeds refine it). Returns the state
        that replaces the one emitted for ``tf`` (``sent``: see ``_replace_state``)."""
        pose = gtsam.Pose3(gtsam.Rot3(np.asarray(r_world_body, float)),
                           np.asarray(pos_ned_m, float))
        # the velocity is the IMU's (relocalisation gives none), loosely held: the IMU that
        # drifted this far got its velocity wrong too; the seeded landmarks in the frames
        # that follow give it again
        g, v, stamps = self._restart(tf.t_s, pose, np.array([pose_sigma[0]] * 3
                                                            + [pose_sigma[1]] * 3),
                                     self._state.velocity(), 1.0)
        self._seed(g, v, stamps, tf.t_s, seeds, seed_sigma_m)
        self._update(g, v, stamps)
        self._take_estimate()
        self._reset_t = -np.inf  # found, not lost
        return self._replace_state(tf, sent)

    def attach_map(self, tf: TrackedFrame, seeds, seed_sigma_m: float = 0.1,
                   sent: bool = False) -> VioState:
        """Map points seen again in the keyframe ``tf`` just added, as landmarks
        (:meth:`_seed`). The smoother weighs them against the IMU: the estimate moves back
        onto the map as far as they support it (no reset). Returns the state that replaces
        the one emitted for ``tf`` (``sent``: see ``_replace_state``)."""
        g, v, stamps = gtsam.NonlinearFactorGraph(), gtsam.Values(), {}
        self._seed(g, v, stamps, tf.t_s, seeds, seed_sigma_m)
        if stamps:
            self._update(g, v, stamps)
            self._take_estimate()
        return self._replace_state(tf, sent)

    def landmarks(self, ids=None, min_obs: int = 1) -> np.ndarray:
        """(k, 3) world positions of the estimated landmarks (those of ``ids`` if given,
        seen in at least ``min_obs`` keyframes)."""
        return self.landmarks_with_ids(ids, min_obs)[0]

    def rejected(self, tid: int) -> bool:
        """Was track ``tid`` rejected as an outlier (and is no longer used)?"""
        return tid in self._rejected

    def landmarks_with_ids(self, ids=None, min_obs: int = 1) -> tuple[np.ndarray, list[int]]:
        """Like :meth:`landmarks`, with the track id of each point."""
        out, tids = [], []
        for tid, tr in self._tracks.items():
            if tr.key is None or (ids is not None and tid not in ids) or len(tr.obs) < min_obs:
                continue
            if self.estimate.exists(tr.key):
                out.append(np.asarray(self.estimate.atPoint3(tr.key), float))
                tids.append(tid)
        return np.asarray(out, dtype=float).reshape(-1, 3), tids

    def depth_sigmas_m(self, tids, points: np.ndarray, ray_sigma_px: float = 1.0) -> np.ndarray:
        """Depth uncertainty [m] of each track's landmark at ``points`` along the ray of its
        latest view (:meth:`_depth_sigma_m`; inf for a track not held)."""
        return np.array([self._depth_sigma_m(self._tracks[t], np.asarray(p, float), ray_sigma_px)
                         if t in self._tracks else math.inf
                         for t, p in zip(tids, points, strict=True)], dtype=float)

    def _depth_sigma_m(self, tr: _Track, pt: np.ndarray, ray_sigma_px: float) -> float:
        """:func:`depth_sigma_m` of a landmark from the keyframes of its track still held."""
        centres = [np.asarray(self.estimate.atPose3(X(k)).compose(self.body_P_cam)
                              .translation(), float)
                   for k, _ in tr.obs if self.estimate.exists(X(k))]
        return depth_sigma_m(pt, centres, ray_sigma_px / self.K.fx())

    def observations(self, tids) -> np.ndarray:
        """Keyframes each of these tracks' landmarks was seen in (0 for a track not held)."""
        return np.array([len(self._tracks[t].obs) if t in self._tracks else 0 for t in tids],
                        dtype=int)

    def _emit(self, tf: TrackedFrame, keyframe: bool, nav=None) -> VioState:
        t_s = tf.t_s
        nav = nav or self._state
        pose = nav.pose()
        q = pose.rotation().toQuaternion()
        # landmarks in this frame: none when the frame has no tracks (black or frozen), even
        # if the last keyframe had them
        n_lm = sum(1 for t in self._tracks.values() if t.key is not None) if len(tf.ids) else 0
        if t_s - self._reset_t < LOST_AFTER_RESET_S:
            tracking = "lost"
        elif self._next_landmark == 0:
            tracking = "init"  # no landmark yet: the IMU and the at-rest priors only
        else:
            tracking = "ok" if n_lm >= MIN_LANDMARKS_OK else "degraded"
        s = VioState(t_s, np.asarray(pose.translation(), float),
                     np.array([q.w(), q.x(), q.y(), q.z()]), np.asarray(nav.velocity(), float),
                     keyframe, n_lm, self.reset_counter, tracking, len(tf.ids))
        self.states.append(s)
        return s

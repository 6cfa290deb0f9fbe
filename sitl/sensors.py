"""Sensor models with datasheet noise, seeded (DESIGN.md §7).

* IMU, InvenSense MPU-9250 (datasheet PS-MPU-9250A-01 rev 1.1, table 1/2): gyro rate noise
  density 0.01 deg/s/sqrt(Hz), accel noise density 300 ug/sqrt(Hz); initial bias within
  +-5 deg/s (gyro, typically far less after calibration: we draw 0.5 deg/s 1-sigma) and
  +-60 mg (accel, before calibration; what is left after the usual six-position accel
  calibration is drawn, 3 mg 1-sigma, assumed); bias random walk assumed 1e-4 rad/s/sqrt(s).
* Barometer, Bosch BMP280 (datasheet BST-BMP280-DS001 rev 1.14, table 2): RMS noise 1.3 Pa
  in standard resolution; pressure from the ISA barometric formula.
* Battery: 3S LiPo, 12.6 V full, internal resistance 30 mOhm (assumed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GYRO_NOISE_DENSITY = math.radians(0.01)  # rad/s/sqrt(Hz)
ACCEL_NOISE_DENSITY = 300e-6 * 9.80665  # m/s^2/sqrt(Hz)
GYRO_BIAS_SIGMA = math.radians(0.5)
ACCEL_BIAS_SIGMA = 0.003 * 9.80665  # residual after calibration
GYRO_BIAS_WALK = 1e-4  # rad/s/sqrt(s)
BARO_NOISE_PA = 1.3
SEA_LEVEL_PA = 101325.0


def isa_pressure_pa(alt_m: float) -> float:
    """International Standard Atmosphere pressure at altitude (troposphere)."""
    return SEA_LEVEL_PA * (1.0 - 2.25577e-5 * alt_m) ** 5.25588


@dataclass
class ImuReading:
    """One IMU sample (FRD)."""

    gyro_rad_s: np.ndarray
    accel_m_s2: np.ndarray


class Imu:
    """MPU-9250 model: white noise at the sample rate, constant bias plus a slow walk."""

    def __init__(self, rng: np.random.Generator, rate_hz: float, noise: bool = True) -> None:
        self.rng = rng
        self.rate_hz = rate_hz
        self.noise = noise
        bw = rate_hz / 2  # noise bandwidth of the sampled signal
        self.gyro_sigma = GYRO_NOISE_DENSITY * math.sqrt(bw) if noise else 0.0
        self.accel_sigma = ACCEL_NOISE_DENSITY * math.sqrt(bw) if noise else 0.0
        self.gyro_bias = rng.normal(0, GYRO_BIAS_SIGMA, 3) if noise else np.zeros(3)
        self.accel_bias = rng.normal(0, ACCEL_BIAS_SIGMA, 3) if noise else np.zeros(3)

    def read(self, rate_rad_s: np.ndarray, specific_force_m_s2: np.ndarray) -> ImuReading:
        """A sample given the true body rate and specific force."""
        if self.noise:
            self.gyro_bias += self.rng.normal(0, GYRO_BIAS_WALK / math.sqrt(self.rate_hz), 3)
        gyro = rate_rad_s + self.gyro_bias + self.rng.normal(0, 1, 3) * self.gyro_sigma
        acc = specific_force_m_s2 + self.accel_bias + self.rng.normal(0, 1, 3) * self.accel_sigma
        return ImuReading(gyro, acc)


class Baro:
    """BMP280 model."""

    def __init__(self, rng: np.random.Generator, noise: bool = True, ground_alt_m: float = 0.0):
        self.rng = rng
        self.noise = noise
        self.ground_alt_m = ground_alt_m

    def read(self, z_ned_m: float) -> float:
        """Pressure [Pa] at NED height z (up is -z)."""
        p = isa_pressure_pa(self.ground_alt_m - z_ned_m)
        return p + (self.rng.normal(0, BARO_NOISE_PA) if self.noise else 0.0)


class Battery:
    """A 3S LiPo: open-circuit voltage falling with charge used, sag by internal resistance."""

    def __init__(self, capacity_mah: float = 2200.0, cells: int = 3, r_int_ohm: float = 0.03):
        self.capacity_ah = capacity_mah / 1000.0
        self.cells = cells
        self.r_int = r_int_ohm
        self.used_ah = 0.0
        self.voltage_offset_v = 0.0  # fault injection: a sagging pack

    def step(self, current_a: float, dt: float) -> tuple[float, float]:
        """Draw ``current_a`` for ``dt``; return (voltage, current)."""
        self.used_ah += current_a * dt / 3600.0
        soc = max(0.0, 1.0 - self.used_ah / self.capacity_ah)
        v_cell = 3.5 + 0.7 * soc  # linearised LiPo discharge curve (4.2 V full, 3.5 V empty)
        v = self.cells * v_cell - self.r_int * current_a + self.voltage_offset_v
        return v, current_a

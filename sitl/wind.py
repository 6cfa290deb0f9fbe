"""Wind: a steady component plus Dryden turbulence (MIL-F-8785C), seeded.

Low-altitude model (h < 1000 ft), MIL-F-8785C / MIL-HDBK-1797: with h in feet and the wind
speed at 20 ft ``W20`` in ft/s, ``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w /
(0.177 + 0.000823 h)^0.4``, scale lengths ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823
h)^1.2``. Each component is white noise through the Dryden form filter, discretised here as
first-order (u) and the second-order (v, w) transfer functions by their exact-ZOH state-space
forms. Turbulence axes are taken aligned with the mean wind; the result is NED.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal

FT = 0.3048


class DrydenWind:
    """Steady wind plus Dryden gusts.

    Parameters
    ----------
    rng
        Seeded generator.
    mean_speed_m_s
        Steady wind speed (also used as W20 for the turbulence intensity).
    direction_rad
        Direction the wind blows *towards*, from north, clockwise.
    dt_s
        Update period.
    turbulence
        Enable the Dryden part.
    """

    def __init__(self, rng: np.random.Generator, mean_speed_m_s: float = 0.0,
                 direction_rad: float = 0.0, dt_s: float = 0.01, turbulence: bool = True,
                 altitude_m: float = 2.0, airspeed_m_s: float | None = None) -> None:
        self.rng = rng
        self.dt = dt_s
        self.mean = mean_speed_m_s * np.array(
            [math.cos(direction_rad), math.sin(direction_rad), 0.0]
        )
        self.turbulence = turbulence and mean_speed_m_s > 0
        self.direction = direction_rad
        self._filters = []
        if self.turbulence:
            h = max(altitude_m / FT, 10.0)
            w20 = mean_speed_m_s / FT
            sw = 0.1 * w20
            su = sw / (0.177 + 0.000823 * h) ** 0.4
            lu = h / (0.177 + 0.000823 * h) ** 1.2
            lw = h
            # a hovering vehicle sees the wind itself as its airspeed
            v = max(airspeed_m_s if airspeed_m_s is not None else mean_speed_m_s, 0.5) / FT
            self._filters = [
                self._design(su, lu, v, order=1),
                self._design(su, lu, v, order=2),
                self._design(sw, lw, v, order=2),
            ]
            self._states = [np.zeros(f[0].shape[0]) for f in self._filters]

    def _design(self, sigma: float, length: float, v: float, order: int):
        # The MIL-F-8785C spectra are one-sided, Phi(w) = |H(jw)|^2 with the 1/pi inside H;
        # driven by white noise of unit two-sided PSD the output variance is (1/pi) of the
        # integral of Phi, so H is scaled by sqrt(pi) to give the specified sigma.
        t = length / v
        if order == 1:  # H_u(s) = sigma sqrt(2 L / V) / (1 + (L/V) s)
            num = [sigma * math.sqrt(2 * t)]
            den = [t, 1.0]
        else:  # H_v,w(s) = sigma sqrt(L / V) (1 + sqrt(3) (L/V) s) / (1 + (L/V) s)^2
            k = sigma * math.sqrt(t)
            num = [k * math.sqrt(3) * t, k]
            den = [t * t, 2 * t, 1.0]
        a, b, c, d = scipy.signal.tf2ss(num, den)
        ad, bd, cd, dd, _ = scipy.signal.cont2discrete((a, b, c, d), self.dt, method="zoh")
        # white noise of unit PSD sampled at dt has variance 1/dt
        root_dt = math.sqrt(self.dt)
        return ad, bd.ravel() / root_dt, cd.ravel(), float(dd.ravel()[0]) / root_dt

    def step(self) -> np.ndarray:
        """Advance by dt; return the wind velocity (NED, m/s)."""
        if not self.turbulence:
            return self.mean.copy()
        gust = np.zeros(3)
        for i, (ad, bd, cd, dd) in enumerate(self._filters):
            n = self.rng.standard_normal()
            x = self._states[i]
            gust[i] = (cd @ x + dd * n) * FT
            self._states[i] = ad @ x + bd * n
        c, s = math.cos(self.direction), math.sin(self.direction)
        along, cross, down = gust
        return self.mean + np.array([c * along - s * cross, s * along + c * cross, down])

"""Fault specs and Dryden wind."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.errors import VegError
from sitl.faults import VALID_FORMS, parse_fault, parse_faults
from sitl.wind import DrydenWind


def test_fault_specs():
    f = parse_fault("motor=2,at=20")
    assert (f.kind, f.motor, f.at_s, f.thrust) == ("motor", 2, 20.0, 0.0)
    assert parse_fault("motor=1,at=3,thrust=0.6").thrust == 0.6
    s = parse_fault("motor=3,at=1,stuck=0.7")
    assert s.stuck_u == 0.7 and s.thrust == 1.0
    d = parse_fault("imu=off,at=10,for=0.5")
    assert (d.kind, d.duration_s) == ("imu", 0.5)
    assert len(parse_faults("motor=0,at=1; baro=off,at=2")) == 2
    assert "loss of rotor 2" in f.describe()


@pytest.mark.parametrize("bad", ["", "motor=5,at=1", "motor=1,at=x", "wing=1,at=2",
                                 "motor=1,at=2,thrust=2", "imu=on,at=1", "motor=1,at=-1",
                                 "motor=1,at=1,colour=red", "motor=1,at=1,thrust=0.5,stuck=0.2"])
def test_bad_fault_specs_name_the_problem_and_the_valid_forms(bad):
    with pytest.raises(VegError) as err:
        parse_fault(bad)
    assert repr(bad) in str(err.value) and VALID_FORMS in str(err.value)


def test_steady_wind_without_turbulence():
    w = DrydenWind(np.random.default_rng(0), 3.0, math.pi / 2, turbulence=False)
    assert np.allclose(w.step(), [0, 3, 0], atol=1e-12)


def test_dryden_turbulence_statistics_and_seed():
    def series(seed):
        w = DrydenWind(np.random.default_rng(seed), 5.0, 0.0, dt_s=0.01)
        return np.array([w.step() for _ in range(60000)])

    a, b = series(1), series(1)
    assert np.array_equal(a, b)  # seeded: repeatable
    gust = a - [5, 0, 0]
    h_ft = 2.0 / 0.3048
    sigma_w = 0.1 * 5.0
    sigma_u = sigma_w / (0.177 + 0.000823 * h_ft) ** 0.4
    assert np.std(gust[:, 2]) == pytest.approx(sigma_w, rel=0.3)
    assert np.std(gust[:, 0]) == pytest.approx(sigma_u, rel=0.3)
    assert abs(np.mean(gust[:, 0])) < 0.5 * sigma_u

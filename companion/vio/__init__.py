"""Monocular-inertial VIO: camera sources, calibration, front end (tracking), back end."""

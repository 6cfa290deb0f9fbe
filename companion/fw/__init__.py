"""Firmware tooling: generated gains, builds, flashing, cycle counts."""

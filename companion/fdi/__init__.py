"""Rotor fault detection and identification (issue 8): model, collation, detectors."""

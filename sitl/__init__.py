"""Veg software-in-the-loop simulator (pybullet physics around the real firmware).

The simulator is built under issue 4; this package holds it as it lands.
"""

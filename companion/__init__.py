"""Veg companion computer software (runs on the Raspberry Pi 4, and beside the SITL)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("veg")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

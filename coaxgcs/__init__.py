"""coaxgcs: MAVLink ground station and flight-test tool for coaxial-helicopter attitude control."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("coaxgcs")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = ["__version__"]

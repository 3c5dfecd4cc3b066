"""hapticli: tactile shape exploration with an IMU-on-a-spring fingertip sensor."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("hapticli")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

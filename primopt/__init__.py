"""primopt: human-like reaching from energy-optimal movement primitives."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("primopt")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

"""The package version, from the installed distribution's metadata (core: imports nothing).

Modules below the facade import ``__version__`` from here rather than from ``pipeline``, whose
``__init__`` is the facade (docs/developing.md, Layers).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("exocompat")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"

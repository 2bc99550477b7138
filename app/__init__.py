"""formation-designer's app layer: REST API (FastAPI), browser designer (Viser), command line.

Only this package knows about HTTP and browsers; the numbers come from ``quadcore``.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("formation-designer")  # the one version: pyproject.toml's
except PackageNotFoundError:  # pragma: no cover - a source tree that was never installed
    __version__ = "0+unknown"

"""posetrack: data-driven hybrid full-body pose tracking from a single depth camera.

Implements Baak, Müller, Bharaj, Seidel, Theobalt, "A Data-Driven Approach for
Real-Time Full Body Pose Reconstruction from a Depth Camera" (ICCV 2011).

Importing the package imports nothing else: ``__version__`` is read from the installed
package's metadata when it is first asked for (:mod:`importlib.metadata` alone takes
tens of milliseconds, which ``posetrack --help`` does not need).
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

__all__ = ["__version__"]

if TYPE_CHECKING:
    __version__: str


@functools.cache
def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("posetrack")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "0.0.0+unknown"


def __getattr__(name: str) -> str:
    if name == "__version__":
        return _version()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

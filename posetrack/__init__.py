"""posetrack: data-driven hybrid full-body pose tracking from a single depth camera.

Implements Baak, Müller, Bharaj, Seidel, Theobalt, "A Data-Driven Approach for
Real-Time Full Body Pose Reconstruction from a Depth Camera" (ICCV 2011).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("posetrack")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]

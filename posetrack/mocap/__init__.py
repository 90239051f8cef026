"""Motion-capture readers: ASF/AMC and BVH files mapped onto posetrack's 20 joints."""

from posetrack.mocap.motion import SourceMotion
from posetrack.mocap.readers import read_source

__all__ = ["SourceMotion", "read_source"]

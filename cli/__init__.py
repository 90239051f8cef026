"""The click layer of posetrack (installed as the package ``posetrack_cli``)."""

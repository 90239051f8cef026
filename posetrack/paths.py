"""Where posetrack finds its external data.

The CMU motion-capture files are never copied into the repository.  They are found in
the folder named by the environment variable ``POSETRACK_DATA`` (which holds
``cmu-mocap/``), else in ``../shared/datasets`` next to the working directory or next to
the source tree.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "POSETRACK_DATA"

__all__ = ["ENV_VAR", "cmu_root", "data_root"]


def _candidates() -> list[Path]:
    out: list[Path] = []
    env = os.environ.get(ENV_VAR)
    if env:
        out.append(Path(env))
    out.append(Path.cwd() / ".." / "shared" / "datasets")
    out.append(Path(__file__).resolve().parents[1] / ".." / "shared" / "datasets")
    return out


def data_root() -> Path | None:
    """The data folder, or ``None`` when there is none.

    ``POSETRACK_DATA`` wins when it is set (even if the folder does not exist, so that a
    wrong setting is noticed rather than silently replaced).
    """
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env).resolve()
    for c in _candidates():
        if c.is_dir():
            return c.resolve()
    return None


def cmu_root() -> Path | None:
    """The ``cmu-mocap`` folder inside :func:`data_root`, or ``None``."""
    root = data_root()
    if root is None:
        return None
    p = root / "cmu-mocap"
    return p if p.is_dir() else None

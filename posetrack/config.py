"""Parameters: one frozen dataclass per stage, and the TOML file that can set them.

A configuration file has one table per stage (``[model]``, ``[database]`` ...); each key
is a field of that stage's dataclass.  Unknown tables, unknown keys and values of the
wrong type are errors that name the file and the key.  Command-line flags beat the file,
the file beats the defaults (the command-line layer applies the flags,
:mod:`posetrack_cli.options`).  The resolved configuration is recorded with every output.

This module sits at the top of the library: it imports every stage's dataclass, and no
module under ``posetrack/`` imports it.  Stage functions take their own typed parameters
(``build_database(paths, params=DatabaseParams(...), shape=..., ik=...)``), which the
callers above (the command line, benchmarks, tests) take from a :class:`Config`.
:class:`~posetrack.database.build.DatabaseParams` and
:func:`~posetrack.params.params_from_mapping` live below and are re-exported here.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from posetrack.body.ik import IKParams
from posetrack.body.skeleton import BodyShape
from posetrack.database.build import DatabaseParams
from posetrack.errors import ConfigError
from posetrack.params import params_from_mapping
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams
from posetrack.synth.synthesize import SynthParams
from posetrack.tracking.extrema import ExtremaParams
from posetrack.tracking.localopt import LocalOptParams
from posetrack.tracking.lookup import LookupParams
from posetrack.tracking.prepare import PrepParams
from posetrack.tracking.tracker import TrackerLoopParams, TrackerParams
from posetrack.tracking.viewdir import ViewDirParams

__all__ = [
    "Config",
    "DatabaseParams",
    "load_config",
    "params_from_mapping",
    "to_dict",
]


@dataclass(frozen=True)
class Config:
    """All stages' parameters.

    ``sensor`` holds overrides of the camera's sensor profile (field name → value), since
    the defaults depend on the camera; ``synth_keys`` names the ``[synth]`` keys the file
    gave, so that a suite keeps its per-sequence settings for the others.
    """

    model: BodyShape = field(default_factory=BodyShape)
    ik: IKParams = field(default_factory=IKParams)
    database: DatabaseParams = field(default_factory=DatabaseParams)
    synth: SynthParams = field(default_factory=SynthParams)
    scene: SceneParams = field(default_factory=SceneParams)
    sensor: dict[str, Any] = field(default_factory=dict)
    synth_keys: tuple[str, ...] = ()
    tracker: TrackerLoopParams = field(default_factory=TrackerLoopParams)
    prep: PrepParams = field(default_factory=PrepParams)
    viewdir: ViewDirParams = field(default_factory=ViewDirParams)
    extrema: ExtremaParams = field(default_factory=ExtremaParams)
    lookup: LookupParams = field(default_factory=LookupParams)
    localopt: LocalOptParams = field(default_factory=LocalOptParams)

    @property
    def tracker_params(self) -> TrackerParams:
        """The tracker's parameters with every stage's."""
        return TrackerParams(
            loop=self.tracker,
            prep=self.prep,
            viewdir=self.viewdir,
            extrema=self.extrema,
            lookup=self.lookup,
            localopt=self.localopt,
        )


def load_config(path: str | Path | None) -> Config:
    """Read a TOML configuration file (``None``: all defaults)."""
    if path is None:
        return Config()
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ConfigError(f"{p}: no such configuration file") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
    sections = {f.name: f for f in fields(Config) if f.name != "synth_keys"}
    unknown = sorted(set(data) - set(sections))
    if unknown:
        raise ConfigError(
            f"{p}: unknown table(s) {', '.join(unknown)} (known: {', '.join(sorted(sections))})"
        )
    kwargs: dict[str, Any] = {}
    for name in sections:
        if name in data:
            sub = data[name]
            if not isinstance(sub, dict):
                raise ConfigError(f"{p}: [{name}] must be a table")
            if name == "sensor":
                # validated against the sensor model now, applied to the camera's profile
                params_from_mapping(SensorParams, sub, where=f"{p} [sensor]")
                kwargs[name] = dict(sub)
                continue
            typ = typing.get_type_hints(Config)[name]
            kwargs[name] = params_from_mapping(typ, sub, where=f"{p} [{name}]")
    if "synth" in data:
        kwargs["synth_keys"] = tuple(sorted(data["synth"]))
    return Config(**kwargs)


def to_dict(obj: Any) -> dict[str, Any]:
    """A parameter dataclass (or :class:`Config`) as a plain, JSON-serialisable dict."""
    out: dict[str, Any] = dataclasses.asdict(obj)
    return out

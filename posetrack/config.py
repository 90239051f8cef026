"""Parameters: one frozen dataclass per stage, and the TOML file that can set them.

A configuration file has one table per stage (``[model]``, ``[database]`` ...); each key
is a field of that stage's dataclass.  Unknown tables, unknown keys and values of the
wrong type are errors that name the file and the key.  Command-line flags beat the file,
the file beats the defaults.  The resolved configuration is recorded with every output.
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, TypeVar

from posetrack.body.ik import IKParams
from posetrack.body.skeleton import BodyShape
from posetrack.errors import ConfigError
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

T = TypeVar("T")


@dataclass(frozen=True)
class DatabaseParams:
    """Parameters of the pose database (paper §2, "Pose database").

    Attributes
    ----------
    threshold_m : float
        Greedy sampling stops when the largest distance of an input pose to the selected
        set falls below this (mean joint distance, metres; the paper's 1.8 cm).
    start_index : int
        Index (in input order) of the pose the greedy selection starts from.
    frame_step : int
        Use every ``frame_step``-th frame of each input motion (1 = all frames).
    mirror : bool
        Add the left–right mirrored pose of every input pose to the input set before the
        greedy selection (:mod:`posetrack.body.mirror`; a step beyond the paper, on by
        default; ``False`` is the paper's database).
    """

    threshold_m: float = 0.018
    start_index: int = 0
    frame_step: int = 1
    mirror: bool = True

    def __post_init__(self) -> None:
        if not self.threshold_m > 0:
            raise ConfigError(f"database.threshold_m must be > 0, got {self.threshold_m}")
        if self.frame_step < 1:
            raise ConfigError(f"database.frame_step must be >= 1, got {self.frame_step}")
        if self.start_index < 0:
            raise ConfigError(f"database.start_index must be >= 0, got {self.start_index}")
        if not isinstance(self.mirror, bool):
            raise ConfigError(f"database.mirror must be true or false, got {self.mirror!r}")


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
            **self.tracker.as_kwargs(),
            prep=self.prep,
            viewdir=self.viewdir,
            extrema=self.extrema,
            lookup=self.lookup,
            localopt=self.localopt,
        )


def _field_types(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in fields(cls)}


def _check_type(value: Any, typ: Any) -> bool:
    if typ is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if typ is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if typ is bool:
        return isinstance(value, bool)
    if typ is str:
        return isinstance(value, str)
    origin = typing.get_origin(typ)
    if origin in (typing.Union, types.UnionType):
        return any(_check_type(value, a) for a in typing.get_args(typ))
    if typ is type(None):
        return value is None
    return True


def params_from_mapping(
    cls: type[T], mapping: Mapping[str, Any], *, where: str, base: T | None = None
) -> T:
    """Build a parameter dataclass from a mapping, rejecting unknown keys and bad types.

    Parameters
    ----------
    cls : dataclass type
    mapping : mapping
        Keys are field names.
    where : str
        Used in error messages (e.g. ``"config.toml [database]"``).
    base : instance of cls, optional
        Values not in ``mapping`` come from here (default: the dataclass defaults).
    """
    types_ = _field_types(cls)
    unknown = sorted(set(mapping) - set(types_))
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(types_))})"
        )
    for k, v in mapping.items():
        if not _check_type(v, types_[k]):
            raise ConfigError(f"{where}: {k} = {v!r} is not of type {types_[k]}")
    start = base if base is not None else cls()
    try:
        values = {
            k: (float(v) if types_[k] is float else tuple(v) if isinstance(v, list) else v)
            for k, v in mapping.items()
        }
        return dataclasses.replace(start, **values)  # type: ignore[type-var]
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: {exc}") from exc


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

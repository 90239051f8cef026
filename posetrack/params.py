"""Parameter dataclasses from plain mappings, with the checks a configuration file gets.

Every stage's parameters are a frozen dataclass that lives with the stage.  This module
builds one from a mapping of field names to values (a TOML table, a dict of overrides),
rejecting unknown keys and values of the wrong type with one line that says where they
came from.  It sits below every stage and imports none: :mod:`posetrack.config` (the
TOML file, at the top) and the stages that apply overrides (the sensor model of
:mod:`posetrack.synth.run`) both use it.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from dataclasses import fields
from typing import Any, TypeVar

from posetrack.errors import ConfigError

__all__ = ["params_from_mapping"]

T = TypeVar("T")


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
        Keys are field names.  Integers are accepted for ``float`` fields (and stored as
        floats), lists for tuple fields (stored as tuples).
    where : str
        Used in error messages (e.g. ``"config.toml [database]"``).
    base : instance of cls, optional
        Values not in ``mapping`` come from here (default: the dataclass defaults).

    Returns
    -------
    instance of cls

    Raises
    ------
    ConfigError
        An unknown key, a value of the wrong type, or one the dataclass rejects; the
        message starts with ``where``.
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
    except (ValueError, TypeError, ConfigError) as exc:
        # the dataclass's own check names the field and the value: add the place
        raise ConfigError(f"{where}: {exc}") from exc

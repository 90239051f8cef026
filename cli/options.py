"""Options shared by the subcommands, declared once (as pip-tools' ``scripts/options.py``).

Precedence
----------
A parameter that a configuration file can also set is declared with
:func:`config_field_option`: its default is the stage dataclass's default (shown by
``--help``), ``--config FILE`` (:func:`config_option`, an eager option read before the
others) puts the file's values into click's ``default_map``, and a flag given on the
command line beats both: **dataclass default < config file < flag**.  The command gets
the file's :class:`~posetrack.config.Config` as its ``config`` argument and applies its
flags with :func:`config_with_flags`, so no command repeats "if the flag was given,
replace the field".

Defaults that live in the library (a dataclass field, a keyword argument of the function
the option is passed to) are read from there (:func:`field_default`,
:func:`keyword_default`), never written twice.

Outputs
-------
``--out`` is declared by :func:`out_option`; its parameter is named after what it
names: ``out_path`` (a file), ``out_dir`` (a folder) or ``out`` (either), the names
:data:`posetrack_cli.interrupt.OUTPUT_PARAMS` looks for after Ctrl-C.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import shlex
import types
import typing
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TypeVar

import click
from click.core import ParameterSource

from posetrack.batch import BatchParams

if TYPE_CHECKING:
    from posetrack.config import Config

F = TypeVar("F", bound=Callable[..., Any])

__all__ = [
    "ConfigOption",
    "batch_options",
    "batch_params",
    "command_line",
    "config_field_option",
    "config_option",
    "config_with_flags",
    "db_option",
    "field_default",
    "flags_given",
    "keyword_default",
    "out_option",
    "quiet_option",
    "resolution_option",
    "sequence_dirs_option",
]


@functools.cache
def _tables() -> dict[str, type]:
    """The dataclass of each table of a configuration file that options can set.

    :mod:`posetrack.config` imports every stage, so it is imported here only by the
    commands that read a configuration (the others start faster).
    """
    from posetrack.config import Config

    return {
        name: typ
        for name, typ in typing.get_type_hints(Config).items()
        if isinstance(typ, type) and dataclasses.is_dataclass(typ)
    }


#: Where a flag's value comes from when it was given (not a default, not the file).
_GIVEN = (ParameterSource.COMMANDLINE, ParameterSource.ENVIRONMENT, ParameterSource.PROMPT)


# ---------------------------------------------------------------------------------------
# library defaults


def field_default(cls: type, name: str) -> Any:
    """The default of field ``name`` of dataclass ``cls``.

    Parameters
    ----------
    cls : dataclass type
    name : str

    Returns
    -------
    The field's default (or its default factory's value).

    Raises
    ------
    TypeError
        ``name`` is not a field of ``cls`` or has no default.
    """
    for f in dataclasses.fields(cls):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
            raise TypeError(f"{cls.__name__}.{name} has no default")
    raise TypeError(f"{cls.__name__} has no field {name!r}")


def keyword_default(func: Callable[..., Any], name: str) -> Any:
    """The default of parameter ``name`` of ``func``.

    Raises
    ------
    TypeError
        ``func`` has no such parameter, or it has no default.
    """
    param = inspect.signature(func).parameters.get(name)
    if param is None or param.default is inspect.Parameter.empty:
        raise TypeError(f"{func.__qualname__} has no parameter {name!r} with a default")
    return param.default


# ---------------------------------------------------------------------------------------
# configuration file and the options it can set


class ConfigOption(click.Option):
    """An option that sets field ``field`` of table ``section`` of the configuration.

    Parameters
    ----------
    *args, **kwargs
        As for :class:`click.Option`.
    config_field : (str, str)
        The table (a field of :class:`~posetrack.config.Config`) and its field.
    """

    def __init__(self, *args: Any, config_field: tuple[str, str], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.section, self.field = config_field


def _click_type(typ: Any) -> Any:
    """The click type of a dataclass field's type (``None``: let click infer it)."""
    if typing.get_origin(typ) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(typ) if a is not type(None)]
        if len(args) == 1:
            typ = args[0]
    if typing.get_origin(typ) is Literal:
        return click.Choice([str(a) for a in typing.get_args(typ)])
    if typ is bool:
        return None  # a flag: "--name/--no-name"
    if typ in (int, float, str):
        return typ
    raise TypeError(f"no command-line type for {typ!r}")


def config_field_option(key: str, *param_decls: str, **attrs: Any) -> Callable[[F], F]:
    """An option that sets one configuration field (``"database.threshold_m"``).

    Its default is the field's dataclass default, shown by ``--help``; a ``--config``
    file's value replaces it; a flag given beats both.  The click type comes from the
    field's type (a ``Literal`` becomes a choice) unless ``type`` is given.

    Parameters
    ----------
    key : str
        ``"<table>.<field>"``: a table of the configuration file and one of its fields.
    *param_decls : str
        The option's names, as for :func:`click.option` (``"--threshold-m"``,
        ``"--mirror/--no-mirror"``).
    **attrs
        Further :func:`click.option` arguments (``help`` ...).
    """
    section, name = key.split(".")
    cls = _tables()[section]
    default = field_default(cls, name)
    typ = _click_type(typing.get_type_hints(cls)[name])
    if typ is not None:
        attrs.setdefault("type", typ)
    attrs.setdefault("show_default", default is not None)
    return click.option(
        *param_decls, cls=ConfigOption, config_field=(section, name), default=default, **attrs
    )


def _read_config(ctx: click.Context, param: click.Parameter, value: Path | None) -> Config:
    """``--config``'s callback: the file's values become the defaults of the command's
    :class:`ConfigOption` s (read before them: the option is eager)."""
    from posetrack.config import load_config

    config = load_config(value)
    if value is not None:
        defaults = dict(ctx.default_map or {})
        for p in ctx.command.params:
            if isinstance(p, ConfigOption) and p.name is not None:
                defaults[p.name] = getattr(getattr(config, p.section), p.field)
        ctx.default_map = defaults
    return config


def config_option(f: F) -> F:
    """``--config FILE``: a TOML file of stage parameters; the command gets ``config``.

    The file is read before the other options (an eager option), its values are the
    defaults of the command's :func:`config_field_option` s, and the command's ``config``
    argument is the :class:`~posetrack.config.Config` it holds (the defaults without a
    file).  A bad file is one line, exit 2 (:class:`~posetrack.errors.ConfigError`).
    """
    return click.option(
        "--config",
        "config",
        type=click.Path(dir_okay=False, path_type=Path),
        default=None,
        is_eager=True,
        callback=_read_config,
        help="TOML file of stage parameters; command-line flags take precedence.",
    )(f)


def flags_given(ctx: click.Context | None = None) -> dict[tuple[str, str], Any]:
    """The configuration fields set by flags given to the running command.

    Returns
    -------
    dict
        ``(table, field)`` → the flag's value, for each :class:`ConfigOption` given on
        the command line (not those left at their default or the file's value).
    """
    ctx = ctx if ctx is not None else click.get_current_context()
    given: dict[tuple[str, str], Any] = {}
    for p in ctx.command.params:
        source = ctx.get_parameter_source(p.name) if p.name is not None else None
        if isinstance(p, ConfigOption) and p.name is not None and source in _GIVEN:
            given[(p.section, p.field)] = ctx.params[p.name]
    return given


def config_with_flags(config: Config, ctx: click.Context | None = None) -> Config:
    """``config`` (the ``--config`` file's) with the flags given to the running command.

    Parameters
    ----------
    config : Config
    ctx : click.Context, optional
        Default: the current one.

    Returns
    -------
    Config
        Each table a flag was given for is replaced, and so validated again: a value out
        of range is a :class:`~posetrack.errors.ConfigError` naming the field.
    """
    tables: dict[str, dict[str, Any]] = {}
    for (section, name), value in flags_given(ctx).items():
        tables.setdefault(section, {})[name] = value
    changed = {s: dataclasses.replace(getattr(config, s), **v) for s, v in tables.items()}
    return dataclasses.replace(config, **changed) if changed else config


# ---------------------------------------------------------------------------------------
# options of several commands


def out_option(kind: Literal["file", "folder", "any"], help: str) -> Callable[[F], F]:
    """``--out``, required: the file (``out_path``), folder (``out_dir``) or either
    (``out``) the command writes."""
    if kind == "file":
        name, typ = "out_path", click.Path(dir_okay=False, path_type=Path)
    elif kind == "folder":
        name, typ = "out_dir", click.Path(file_okay=False, path_type=Path)
    else:
        name, typ = "out", click.Path(path_type=Path)
    return click.option("--out", name, required=True, type=typ, help=help)


def db_option(f: F) -> F:
    """``--db FILE``, required: the pose database a command tracks with (``db_path``)."""
    return click.option(
        "--db",
        "db_path",
        required=True,
        type=click.Path(exists=True, dir_okay=False, path_type=Path),
        help="The pose database (posetrack build-db).",
    )(f)


def quiet_option(f: F) -> F:
    """``--quiet``: no progress bars."""
    return click.option("--quiet", "-q", is_flag=True, help="Do not show progress bars.")(f)


def resolution_option(f: F) -> F:
    """``--resolution``: the tracker's ``[tracker] resolution``."""
    return config_field_option(
        "tracker.resolution",
        "--resolution",
        help="Work on the depth image as it is (full) or at half resolution.",
    )(f)


def sequence_dirs_option(f: F) -> F:
    """``--sequences DIR``, repeatable: folders to look for tracked sequences in first."""
    return click.option(
        "--sequences",
        "sequence_dirs",
        multiple=True,
        type=click.Path(exists=True, file_okay=False, path_type=Path),
        help="A folder to look for the tracked sequences in first (moved sequences are found "
        "by name or by SHA-256); repeatable.",
    )(f)


def batch_options(f: F) -> F:
    """``--jobs N`` and ``--scheduler ADDRESS`` (:class:`posetrack.batch.BatchParams`)."""
    f = click.option(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="Run the tasks on a running Dask scheduler (e.g. tcp://10.0.0.5:8786); its "
        "workers must see the same paths.",
    )(f)
    return click.option(
        "--jobs",
        "-j",
        type=click.IntRange(min=1),
        default=1,
        show_default=True,
        help="Worker processes on this machine (one task per sequence); 1 runs in this process.",
    )(f)


def batch_params(jobs: int, scheduler: str | None) -> BatchParams:
    """The :class:`~posetrack.batch.BatchParams` of ``--jobs`` and ``--scheduler``."""
    return BatchParams(jobs=jobs, scheduler=scheduler)


def command_line() -> str:
    """The command line of the running invocation, for provenance records."""
    ctx = click.get_current_context()
    root = ctx.find_root()
    argv = root.meta.get("posetrack.argv", [])
    return shlex.join(["posetrack", *argv])

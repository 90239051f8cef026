"""Options and helpers shared by several subcommands."""

from __future__ import annotations

import shlex
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import click

from posetrack.config import Config, load_config

F = TypeVar("F", bound=Callable[..., Any])

__all__ = ["command_line", "config_option", "load_cli_config", "quiet_option"]


def config_option(f: F) -> F:
    """``--config FILE``: a TOML file of stage parameters (flags beat it)."""
    return click.option(
        "--config",
        "config_path",
        type=click.Path(dir_okay=False, path_type=Path),
        default=None,
        help="TOML file of stage parameters; command-line flags take precedence.",
    )(f)


def quiet_option(f: F) -> F:
    """``--quiet``: no progress bars."""
    return click.option("--quiet", "-q", is_flag=True, help="Do not show progress bars.")(f)


def load_cli_config(path: Path | None) -> Config:
    """The configuration of ``--config`` (defaults when not given)."""
    return load_config(path)


def command_line() -> str:
    """The command line of the running invocation, for provenance records."""
    ctx = click.get_current_context()
    root = ctx.find_root()
    argv = root.meta.get("posetrack.argv", [])
    return shlex.join(["posetrack", *argv])

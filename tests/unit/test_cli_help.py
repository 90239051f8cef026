"""The command line's help: fast to list, one line per command, examples and option help
for every command, defaults shown by click (``show_default``) in one format."""

from __future__ import annotations

import importlib
import importlib.util
import re
import shlex
import subprocess
import sys

import click
import pytest
from click.testing import CliRunner
from posetrack_cli import main as cli_main
from posetrack_cli.main import _COMMANDS, cli

#: Libraries that take most of a second to import; listing the commands needs none.
HEAVY = ("numba", "matplotlib", "scipy", "h5py", "pandas", "dask", "distributed")

WIDTH = 80

#: click's "no default" (click >= 8.3; None before)
_UNSET = getattr(click.core, "UNSET", None)


def _module_exists(name: str) -> bool:
    return importlib.util.find_spec(f"posetrack_cli.{_COMMANDS[name].module}") is not None


def _command(name: str) -> click.Command:
    """The command ``name`` of the table; skips while its module is not written yet."""
    if not _module_exists(name):
        pytest.skip(f"posetrack_cli.{_COMMANDS[name].module} does not exist yet")
    entry = _COMMANDS[name]
    cmd = getattr(importlib.import_module(f"posetrack_cli.{entry.module}"), entry.attr)
    assert isinstance(cmd, click.Command)
    return cmd


def _tree(prefix: str, cmd: click.Command) -> list[tuple[str, click.Command]]:
    """``(path, command)`` of ``cmd`` and, for a group, of every command under it."""
    out = [(prefix, cmd)]
    if isinstance(cmd, click.Group):
        ctx = click.Context(cmd)
        for sub in cmd.list_commands(ctx):
            subcmd = cmd.get_command(ctx, sub)
            assert subcmd is not None
            out.extend(_tree(f"{prefix} {sub}", subcmd))
    return out


def _commands_under(name: str) -> list[tuple[str, click.Command]]:
    return _tree(name, _command(name))


def _help(runner: CliRunner, *args: str) -> str:
    r = runner.invoke(cli, [*args, "--help"], terminal_width=WIDTH)
    assert r.exit_code == 0, r.output
    return r.output


NAMES = sorted(_COMMANDS)


# ---------------------------------------------------------------------------------------
# posetrack --help is fast: it imports no command


@pytest.mark.parametrize("args", [["--help"], ["--version"], []])
def test_listing_the_commands_imports_no_command_and_no_heavy_library(args: list[str]) -> None:
    code = (
        "import sys\n"
        "from posetrack_cli.main import main\n"
        "try:\n"
        f"    main({args!r})\n"
        "except SystemExit:\n"
        "    pass\n"
        "print(repr(sorted(sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    modules = eval(out.stdout.strip().splitlines()[-1])  # the repr of a list of str
    assert "posetrack_cli.main" in modules and len(modules) > 50  # the probe sees modules
    heavy = sorted(m for m in modules if m.split(".")[0] in HEAVY)
    assert heavy == []
    commands = {f"posetrack_cli.{e.module}" for e in _COMMANDS.values()}
    assert sorted(commands & set(modules)) == []
    if args != ["--version"]:  # the help (on standard error without arguments)
        text = out.stdout + out.stderr
        assert "Commands:" in text
        assert all(f"  {name} " in text for name in _COMMANDS)


@pytest.mark.parametrize(
    ("command", "absent"),
    [("evaluate", HEAVY), ("sweep", HEAVY), ("model", ("matplotlib",))],
)
def test_a_commands_help_imports_its_libraries_only_when_it_runs(
    command: str, absent: tuple[str, ...]
) -> None:
    """Commands whose options need no library default import the library in their body."""
    code = (
        "import sys\n"
        "from posetrack_cli.main import main\n"
        "try:\n"
        f"    main([{command!r}, '--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        "print(repr(sorted(sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "Examples:" in out.stdout
    modules = eval(out.stdout.strip().splitlines()[-1])  # the repr of a list of str
    assert f"posetrack_cli.{_COMMANDS[command].module}" in modules
    assert sorted(m for m in modules if m.split(".")[0] in absent) == []


def test_the_version_is_the_packages() -> None:
    from importlib.metadata import version

    r = CliRunner().invoke(cli, ["--version"])
    assert r.exit_code == 0
    assert r.output == f"posetrack, version {version('posetrack')}\n"


def test_importing_posetrack_imports_nothing_else() -> None:
    """``import posetrack`` (which every library module does) reads the version from the
    package metadata only when asked for."""
    code = (
        "import sys\n"
        "before = set(sys.modules)\n"
        "import posetrack\n"
        "print(repr(sorted(set(sys.modules) - before)))\n"
        "print(posetrack.__version__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    new, version = out.stdout.strip().splitlines()
    imported = eval(new)  # the repr of a list of str
    assert "posetrack" in imported
    assert [m for m in imported if m.startswith(("importlib.metadata", "email", "numpy"))] == []
    assert re.fullmatch(r"\d+\.\d+\.\d+\S*", version)


# ---------------------------------------------------------------------------------------
# the table's short help is each command's own, and fits on one line


def _limit() -> int:
    """The width click gives a short help in an 80-column terminal: the formatter's
    width (78), less the indentation, the widest name and the gap (6)."""
    return WIDTH - 2 - 6 - max(len(name) for name in _COMMANDS)


@pytest.mark.parametrize("name", NAMES)
def test_the_tables_short_help_is_the_commands_own(name: str) -> None:
    cmd = _command(name)
    assert cmd.name == name
    own = cmd.get_short_help_str(limit=10_000)
    assert own == _COMMANDS[name].short_help
    assert len(own) <= _limit(), f"{name}: {len(own)} characters, {_limit()} fit"
    assert own.endswith(".") and not own.endswith("..")


def test_the_list_of_commands_is_one_untruncated_line_each(runner: CliRunner) -> None:
    out = _help(runner)
    assert max(len(line) for line in out.splitlines()) <= WIDTH
    listed = out.split("Commands:\n", 1)[1]
    assert "…" not in listed and "..." not in listed
    for name, entry in _COMMANDS.items():
        assert re.search(rf"^  {re.escape(name)} +{re.escape(entry.short_help)}$", listed, re.M)
    assert _limit() >= 45  # room for a sentence


# ---------------------------------------------------------------------------------------
# every command: examples, help for every option, defaults from click


def _example_lines(text: str) -> list[str]:
    """The command lines of the help's "Examples:" block."""
    block = text.split("Examples:\n", 1)[1].split("\n\n", 2)
    lines = block[0] if block[0].strip() else block[1]
    return [line.strip() for line in lines.splitlines() if line.strip()]


def _option_names(cmd: click.Command) -> set[str]:
    ctx = click.Context(cmd)
    names: set[str] = set()
    for p in cmd.get_params(ctx):
        if isinstance(p, click.Option):
            names.update(p.opts, p.secondary_opts)
    return names


@pytest.mark.parametrize("name", NAMES)
def test_every_command_shows_examples_of_itself(runner: CliRunner, name: str) -> None:
    for path, cmd in _commands_under(name):
        out = _help(runner, *path.split())
        assert "Examples:" in out, path
        examples = _example_lines(out)
        assert 1 <= len(examples) <= 3, (path, examples)
        mine = [e for e in examples if e.startswith(f"posetrack {path} ")]
        assert mine, (path, examples)
        # as printed: indented, unwrapped (the "\b" line), within 80 columns
        for line in out.splitlines():
            if line.strip() in examples:
                assert line.startswith("    posetrack "), (path, line)
                assert len(line) <= WIDTH, (path, line)
        # each example of the command itself uses only options the command has
        for example in mine:
            args = shlex.split(example)[len(path.split()) + 1 :]
            flags = {a.split("=", 1)[0] for a in args if a.startswith("-")}
            assert flags <= _option_names(cmd), (path, example, flags - _option_names(cmd))


def _options(name: str) -> list[tuple[str, click.Command, click.Option]]:
    return [
        (path, cmd, p)
        for path, cmd in _commands_under(name)
        for p in cmd.get_params(click.Context(cmd))
        if isinstance(p, click.Option)
    ]


@pytest.mark.parametrize("name", NAMES)
def test_every_option_has_help(name: str) -> None:
    missing = [f"{path} {p.opts[0]}" for path, _, p in _options(name) if not (p.help or "").strip()]
    assert missing == []


def test_the_group_options_have_help() -> None:
    ctx = click.Context(cli)
    params = [p for p in cli.get_params(ctx) if isinstance(p, click.Option)]
    assert {o for p in params for o in p.opts} == {"--version", "-h", "--help"}
    assert all((p.help or "").strip() for p in params)


@pytest.mark.parametrize("name", NAMES)
def test_defaults_are_shown_by_click_in_one_format(name: str) -> None:
    for path, cmd, p in _options(name):
        where = f"{path} {p.opts[0]}"
        # no default written into the help text by hand ("[default: all]", "(default: ...)")
        assert "default:" not in (p.help or ""), where
        with click.Context(cli, show_default=True) as parent:
            ctx = click.Context(cmd, parent=parent, info_name=path)
            record = p.get_help_record(ctx)
        assert record is not None, where
        shown = re.search(r"\[(?:[^\[\]]*; )?default: ([^\]]*?)(?:; [^\]]*)?\]$", record[1])
        value = p.get_default(ctx, call=False)
        if isinstance(p.show_default, str):
            assert shown is not None and shown.group(1) == f"({p.show_default})", where
        elif (p.is_flag and not p.secondary_opts) or p.show_default is False:
            assert shown is None, where  # a plain flag is off unless given
        elif value is None or value is _UNSET or value == ():
            assert shown is None, where
        else:
            assert shown is not None, where
            want = str(value) if not p.is_flag else p.opts[0] if value else p.secondary_opts[0]
            assert shown.group(1) == want.lstrip("-"), where


def test_show_default_reaches_every_command_through_the_group(runner: CliRunner) -> None:
    """``show_default`` is set once, on the group: an option without its own
    ``show_default`` shows the library's default (make-motions' --seconds: 4.0 s)."""
    from posetrack.mocap.procedural import ProceduralParams

    seconds = next(p for p in _command("make-motions").params if p.name == "seconds")
    assert seconds.show_default is None
    r = runner.invoke(cli, ["make-motions", "--help"], terminal_width=400)
    assert r.exit_code == 0, r.output
    assert f"Length of each motion, seconds.  [default: {ProceduralParams().seconds}; " in r.output
    assert cli.context_settings["show_default"] is True
    assert cli_main.cli is cli

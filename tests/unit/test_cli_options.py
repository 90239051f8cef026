"""Shared options (``posetrack_cli.options``): defaults from the library, and the
precedence dataclass default < ``--config`` file < flag."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path
from typing import Any

import click
import pytest
from click.testing import CliRunner
from posetrack_cli import main as cli_main
from posetrack_cli.main import cli
from posetrack_cli.options import (
    ConfigOption,
    config_field_option,
    config_option,
    config_with_flags,
    field_default,
    flags_given,
    keyword_default,
)

from posetrack.config import Config
from posetrack.database.build import DatabaseParams
from posetrack.synth.synthesize import SynthParams
from posetrack.tracking.tracker import TrackerLoopParams


def _commands() -> dict[str, click.Command]:
    ctx = click.Context(cli)
    out = {}
    for name in cli.list_commands(ctx):
        cmd = cli.get_command(ctx, name)
        assert cmd is not None
        if isinstance(cmd, click.Group):
            for sub in cmd.list_commands(ctx):
                subcmd = cmd.get_command(ctx, sub)
                assert subcmd is not None
                out[f"{name} {sub}"] = subcmd
        else:
            out[name] = cmd
    return out


COMMANDS = _commands()


def test_every_command_is_listed() -> None:
    assert set(cli_main._COMMANDS) - {"datasets"} <= set(COMMANDS)
    assert "datasets fetch" in COMMANDS


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_config_options_default_to_the_dataclass_defaults(name: str) -> None:
    for p in COMMANDS[name].params:
        if isinstance(p, ConfigOption):
            table = getattr(Config(), p.section)
            assert p.default == getattr(table, p.field), (name, p.name)
            if p.default is None:  # nothing, or what None means ("the whole motion")
                assert p.show_default is False or isinstance(p.show_default, str), (name, p.name)
            else:
                assert p.show_default is True, (name, p.name)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_help_shows_defaults_in_one_format(runner: CliRunner, name: str) -> None:
    r = runner.invoke(cli, [*name.split(), "--help"], terminal_width=400)
    assert r.exit_code == 0, r.output
    # no hand-written defaults: "[default 0.018]", "[1.05]", "[hybrid]"
    assert "[default " not in r.output
    for p in COMMANDS[name].params:
        if isinstance(p, ConfigOption) and p.default is not None and not p.is_flag:
            assert f"[default: {p.default}]" in r.output, (name, p.name)


def test_help_shows_the_defaults_of_the_library(runner: CliRunner) -> None:
    def help_of(*args: str) -> str:
        r = runner.invoke(cli, [*args, "--help"], terminal_width=400)
        assert r.exit_code == 0, r.output
        return r.output

    db = help_of("build-db")
    assert f"[default: {DatabaseParams().threshold_m}]" in db
    assert "[default: mirror]" in db
    synth = help_of("synth")
    assert f"[default: {SynthParams().actor_height_scale}]" in synth
    assert f"[default: {SynthParams().seed}]" in synth
    track = help_of("track")
    assert f"[default: {TrackerLoopParams().mode}]" in track
    assert f"[default: {TrackerLoopParams().resolution}]" in track


def test_help_after_config_shows_the_files_values(runner: CliRunner, tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text('[database]\nthreshold_m = 0.05\nmirror = false\n[tracker]\nmode = "local"\n')
    r = runner.invoke(cli, ["build-db", "--config", str(cfg), "--help"], terminal_width=400)
    assert r.exit_code == 0, r.output
    assert "[default: 0.05]" in r.output and "[default: no-mirror]" in r.output
    r = runner.invoke(cli, ["track", "--config", str(cfg), "--help"], terminal_width=400)
    assert "[default: local]" in r.output


def test_library_defaults() -> None:
    assert field_default(DatabaseParams, "threshold_m") == 0.018
    assert field_default(Config, "database") == DatabaseParams()
    with pytest.raises(TypeError, match="no field"):
        field_default(DatabaseParams, "threshold")

    def f(a: int, *, b: float = 2.5) -> None: ...

    assert keyword_default(f, "b") == 2.5
    with pytest.raises(TypeError):
        keyword_default(f, "a")


# ---------------------------------------------------------------------------------------
# precedence, on a command that only reports what it got


@click.command()
@config_field_option("database.threshold_m", "--threshold-m")
@config_field_option("database.mirror", "--mirror/--no-mirror")
@config_field_option("tracker.mode", "--mode")
@config_option
def _probe(threshold_m: float, mirror: bool, mode: str, config: Config) -> None:
    cfg = config_with_flags(config)
    given = flags_given()
    click.echo(repr((threshold_m, mirror, mode)))
    click.echo(repr((cfg.database.threshold_m, cfg.database.mirror, cfg.tracker.mode)))
    click.echo(repr(sorted(given)))


def _probe_run(runner: CliRunner, *args: str) -> list[Any]:
    r = runner.invoke(_probe, list(args))
    assert r.exit_code == 0, r.output
    return [ast.literal_eval(line) for line in r.output.splitlines()]


def test_defaults_without_a_file(runner: CliRunner) -> None:
    values, cfg, given = _probe_run(runner)
    assert values == cfg == (0.018, True, "hybrid")
    assert given == []


def test_file_beats_defaults_and_flag_beats_file(runner: CliRunner, tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text('[database]\nthreshold_m = 0.05\nmirror = false\n[tracker]\nmode = "db"\n')
    values, cfg, given = _probe_run(runner, "--config", str(f))
    assert values == cfg == (0.05, False, "db")
    assert given == []  # the file's values are not flags
    # flags beat the file, on either side of --config (it is read first)
    for args in (
        ["--threshold-m", "0.02", "--config", str(f), "--mirror"],
        ["--config", str(f), "--threshold-m", "0.02", "--mirror"],
    ):
        values, cfg, given = _probe_run(runner, *args)
        assert values == cfg == (0.02, True, "db")
        assert given == [("database", "mirror"), ("database", "threshold_m")]


def test_a_flag_out_of_range_names_the_field(runner: CliRunner) -> None:
    r = runner.invoke(_probe, ["--threshold-m", "-1"])
    assert r.exit_code != 0
    assert "database.threshold_m must be > 0" in str(r.exception)


def test_unchanged_config_is_returned_as_it_is() -> None:
    with click.Context(_probe) as ctx:
        ctx.params = {"threshold_m": 0.018, "mirror": True, "mode": "hybrid"}
        config = Config()
        assert config_with_flags(config, ctx) is config


# ---------------------------------------------------------------------------------------
# the commands


def test_model_reads_the_model_table(runner: CliRunner, tmp_path: Path) -> None:
    from posetrack.body.mesh import build_mesh
    from posetrack.body.skeleton import BodyShape, default_skeleton
    from posetrack.io.obj import read_obj

    cfg = tmp_path / "c.toml"
    cfg.write_text("[model]\nheight_scale = 1.1\ngirth_scale = 0.9\n")
    obj = tmp_path / "m.obj"
    r = runner.invoke(
        cli, ["model", "--out", str(obj), "--config", str(cfg), "--girth-scale", "1.2"]
    )
    assert r.exit_code == 0, r.output
    v, _ = read_obj(obj)
    want = build_mesh(default_skeleton(BodyShape(height_scale=1.1, girth_scale=1.2)))
    assert v.shape == want.rest_vertices_m.shape
    assert abs(v - want.rest_vertices_m).max() < 1e-6  # OBJ: 6 decimals


def test_synth_suite_keeps_its_settings_but_those_set(
    runner: CliRunner, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A suite's entries keep their own parameters except those the file or a flag set."""
    import posetrack_cli.synth as synth_cmd

    seen: dict[str, Any] = {}

    def fake_render(jobs: list[Any], out_dir: Path, **kwargs: Any) -> list[Path]:
        seen["jobs"] = jobs
        seen["sensor"] = kwargs["sensor_overrides"]
        return []

    monkeypatch.setattr(synth_cmd, "render_jobs", fake_render)
    cfg = tmp_path / "c.toml"
    cfg.write_text("[synth]\nmax_seconds = 0.5\n[sensor]\nnoise_sigma_at_2m_m = 0.0\n")
    out = str(tmp_path / "o")
    base = ["synth", "--suite", "procedural", "--out", out, "-q"]
    r = runner.invoke(
        cli, [*base, "--seed", "3", "--actor-height-scale", "1.2", "--config", str(cfg)]
    )
    assert r.exit_code == 0, r.output
    from posetrack.synth.suites import suite_entries

    entries = suite_entries("procedural", 3)
    assert [j.name for j in seen["jobs"]] == [e.name for e in entries]
    for job, entry in zip(seen["jobs"], entries, strict=True):
        want = dataclasses.replace(entry.params, max_seconds=0.5, actor_height_scale=1.2)
        assert job.params == want
    assert seen["sensor"] == {"noise_sigma_at_2m_m": 0.0}
    # without file or flags: the suite's own parameters
    r = runner.invoke(cli, base)
    assert r.exit_code == 0, r.output
    assert [j.params for j in seen["jobs"]] == [e.params for e in suite_entries("procedural", 0)]

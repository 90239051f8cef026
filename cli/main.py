"""Entry point: the ``posetrack`` command group and its error handling."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import click

from posetrack import __version__
from posetrack.errors import PosetrackError


class PosetrackGroup(click.Group):
    """A group that turns every :class:`PosetrackError` into one line and exit code 2.

    It also keeps the raw arguments, so that outputs can record their command line.
    """

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        ctx.meta["posetrack.argv"] = list(args)
        return super().parse_args(ctx, args)

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except PosetrackError as exc:
            click.echo(f"posetrack: error: {exc}", err=True)
            ctx.exit(2)


@click.group(cls=PosetrackGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="posetrack")
def cli() -> None:
    """Track full-body pose from a depth-camera stream, and evaluate the tracking."""


def _register() -> None:
    # one module per subcommand; imported here so that `posetrack --help` lists them all
    from posetrack_cli import (
        bench_extrema,
        build_db,
        compare,
        datasets,
        evaluate,
        import_cmd,
        make_motions,
        model,
        render,
        synth,
        track,
    )

    cli.add_command(build_db.build_db)
    cli.add_command(build_db.db_info)
    cli.add_command(make_motions.make_motions)
    cli.add_command(model.model)
    cli.add_command(import_cmd.import_depth)
    cli.add_command(synth.synth)
    cli.add_command(track.track)
    cli.add_command(compare.compare)
    cli.add_command(datasets.datasets)
    cli.add_command(render.render)
    cli.add_command(evaluate.evaluate)
    cli.add_command(bench_extrema.bench_extrema)


_register()


def main(argv: Sequence[str] | None = None) -> None:
    """Console-script entry point."""
    cli.main(args=list(argv) if argv is not None else None, prog_name="posetrack")


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1:])

"""``posetrack model``: write the body mesh (rest pose or a mocap frame) as OBJ and PNG."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import click
import numpy as np
from posetrack_cli.options import config_field_option, config_option, out_option

from posetrack.body.mesh import build_mesh
from posetrack.body.skeleton import N_DOF, BodyShape, default_skeleton, forward_kinematics
from posetrack.body.skinning import skin
from posetrack.config import Config
from posetrack.io.atomic import check_output_path, ensure_folder, output_error
from posetrack.io.obj import write_obj

__all__ = ["model"]

_SHAPE_FLAGS = (
    ("height_scale", "--height-scale", "Scale of every bone length and girth"),
    ("girth_scale", "--girth-scale", "Extra scale of every girth"),
    ("arm_length", "--arm-length", "Extra scale of the arm bones"),
    ("leg_length", "--leg-length", "Extra scale of the leg bones"),
    ("torso_length", "--torso-length", "Extra scale of spine, neck and head"),
)


class _BadShape(click.ClickException):
    """A shape value out of range: one line on standard error, exit code 2."""

    exit_code = 2


def _shape(values: dict[str, float]) -> BodyShape:
    for name, flag, _ in _SHAPE_FLAGS:
        try:
            BodyShape(**{name: values[name]})
        except ValueError as exc:
            raise _BadShape(f"{flag} {values[name]:g}: {exc}") from None
    return BodyShape(**values)


def _motion_pose(path: Path, frame: int | None) -> tuple[np.ndarray, int]:
    """θ of one frame of a motion file (by the file's frame number) and that number."""
    from posetrack.mocap.load import load_motion

    motion = load_motion(path)
    numbers = np.asarray(motion.source.frame_numbers)
    if numbers.size == 0:
        raise click.BadParameter(f"{path} holds no frames", param_hint="'--motion'")
    if frame is None:
        frame = int(numbers[0])
    hits = np.flatnonzero(numbers == frame)
    if hits.size == 0:
        raise click.BadParameter(
            f"{path} has frames {int(numbers.min())} to {int(numbers.max())}, not {frame}",
            param_hint="'--frame'",
        )
    theta = np.asarray(motion.theta[int(hits[0])], dtype=np.float64)
    return theta, frame


@contextlib.contextmanager
def _writing(path: Path) -> Iterator[None]:
    """Create ``path``'s folder; an OSError writing it becomes one line naming ``path``."""
    ensure_folder(path.parent)
    try:
        yield
    except OSError as exc:
        raise output_error(path, exc) from None


def _shape_options(f: click.decorators.FC) -> click.decorators.FC:
    """The ``[model]`` fields as options (defaults: BodyShape's, then --config's)."""
    for name, flag, text in reversed(_SHAPE_FLAGS):
        f = config_field_option(f"model.{name}", flag, name, help=f"{text}.")(f)
    return f


@click.command("model")
@out_option("file", help="The Wavefront OBJ file to write.")
@click.option(
    "--png",
    "png_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write a PNG preview (front and side view) to this file.",
)
@click.option(
    "--motion",
    "motion_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Pose the model by a frame of this motion file (AMC or BVH).",
)
@click.option(
    "--frame",
    type=int,
    default=None,
    show_default="the file's first frame",
    help="Frame number of --motion, as the motion file counts it.",
)
@_shape_options
@config_option
def model(
    out_path: Path,
    png_path: Path | None,
    motion_path: Path | None,
    frame: int | None,
    height_scale: float,
    girth_scale: float,
    arm_length: float,
    leg_length: float,
    torso_length: float,
    config: Config,
) -> None:
    """Write the body model's mesh as OBJ (and a PNG preview).

    The mesh is in the rest pose, or posed by a frame of a motion file.  The model is
    the default skeleton reshaped by the shape options (or the [model] table of
    --config; the options beat it); with --motion its pose (θ) is taken from the file,
    not its bone lengths.

    Examples:

    \b
      posetrack model --out body.obj --png body.png
      posetrack model --out walk.obj --motion motions/walk.bvh --frame 100
      posetrack model --out tall.obj --height-scale 1.1 --girth-scale 0.9
    """
    if frame is not None and motion_path is None:
        raise click.UsageError("--frame needs --motion")
    for path in (out_path, png_path):
        if path is not None:
            check_output_path(path)
    shape = _shape(
        {
            "height_scale": height_scale,
            "girth_scale": girth_scale,
            "arm_length": arm_length,
            "leg_length": leg_length,
            "torso_length": torso_length,
        }
    )
    skeleton = default_skeleton(shape)
    mesh = build_mesh(skeleton)
    if motion_path is None:
        theta = np.zeros(N_DOF)
        what = "rest pose"
    else:
        theta, frame = _motion_pose(motion_path, frame)
        what = f"frame {frame} of {motion_path}"
    vertices = skin(theta, skeleton, mesh)
    joints, _ = forward_kinematics(theta, skeleton)
    with _writing(out_path):
        write_obj(
            out_path,
            vertices,
            mesh.faces,
            comment=f"posetrack body model, {what}, {shape}\nunits: metres, Y up",
        )
    written = f"wrote {out_path} ({mesh.n_vertices} vertices, {mesh.n_faces} faces; {what})"
    if png_path is not None:
        from posetrack.body.preview import render_preview  # matplotlib: only when asked for

        with _writing(png_path):
            render_preview(
                vertices, mesh.faces, png_path, joints=joints, title=f"posetrack model: {what}"
            )
        written += f" and {png_path}"
    click.echo(written)

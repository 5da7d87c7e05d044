"""``mm-pin view``: saved runs replayed in meshcat, or written as one self-contained HTML file.

The first run opaque, the others as ghosts, with the traces of F and of the tip and, for
the paper's scenarios, their reference paths (:mod:`mm_pin.viz.replays`).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from mm_pin.cli.common import (
    HOST_HELP,
    output_file,
    positive_float,
    reference_paths,
    replay_robots,
    replayable,
    serve_until_interrupted,
)
from mm_pin.model.robot import MobileManipulator

if TYPE_CHECKING:  # pragma: no cover
    from mm_pin.sim.result import SimResult
    from mm_pin.validation import FloatArray

NAME = "view"
HELP = "replay saved runs in meshcat (or write them as one HTML file)"
DESCRIPTION = (
    "Replay saved runs (.npz) in 3-D: the first opaque, the others as ghosts, with the traces of F "
    "and of the tip and, for the paper's scenarios, their reference paths. Without --html, a meshcat server "
    "is started on 127.0.0.1 and its URL printed; Ctrl-C stops it."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The runs, and ``--html`` or the server's ``--host``."""
    parser.add_argument("runs", nargs="+", metavar="RUN.npz", help="run files written by simulate -o or compare --out")
    parser.add_argument("--html", default=None, metavar="OUT.html", help="write one self-contained HTML file instead")
    parser.add_argument("--speed", type=positive_float, default=1.0, help="playback speed factor (default 1)")
    parser.add_argument("--fps", type=positive_float, default=30.0, help="playback frame rate (default 30)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --html file")
    parser.add_argument(
        "--no-meshes",
        action="store_true",
        help="draw each link's collision shape (or a small sphere) instead of its mesh; a mesh that is not "
        "found is drawn so anyway, with a warning",
    )
    parser.add_argument(
        "--package-path",
        action="append",
        default=[],
        metavar="DIR",
        help="a folder holding ROS packages, searched for package:// meshes before ROS_PACKAGE_PATH and "
        "AMENT_PREFIX_PATH; repeatable (with --urdf: a run's stored robot reads no mesh files)",
    )
    parser.add_argument("--host", default="127.0.0.1", metavar="ADDRESS", help=f"without --html: {HOST_HELP}")


def run(args: argparse.Namespace) -> int:
    """``mm-pin view``; returns the exit code."""
    from mm_pin.sim.result import SimResult

    html = output_file(args.html, (".html", ".htm"), args.force, ignore_case=True) if args.html is not None else None
    runs = [replayable(SimResult.load(p), p) for p in args.runs]
    robots = replay_robots(args, runs)
    reference_F, reference_tip = _paper_paths(runs, robots)
    common = {
        "names": _run_names(args.runs),
        "reference_F": reference_F,
        "reference_tip": reference_tip,
        "speed": args.speed,
        "fps": args.fps,
        "meshes": not args.no_meshes,
        "package_path": tuple(args.package_path),
    }
    what = f"{len(runs)} run(s) at speed x{args.speed:g}" + (
        ", with the paper's reference paths" if reference_F is not None else ""
    )
    from mm_pin.viz.replays import export_html, replay
    from mm_pin.viz.viewer import create_viewer, shutdown_viewer

    if html is not None:
        path = export_html(runs, html, robots, overwrite=args.force, **common)
        print(f"saved {path}: {what}; open it in a browser (plays offline)")
        return 0
    viewer = create_viewer(host=args.host)
    try:
        replay(runs, robots, viewer=viewer, **common)
        print(f"meshcat viewer at {viewer.url()}: {what}; press Ctrl-C to stop", flush=True)
        serve_until_interrupted(viewer)
    finally:
        shutdown_viewer(viewer)
    return 0


def _paper_paths(
    runs: Sequence[SimResult], robots: Sequence[MobileManipulator]
) -> tuple[FloatArray | None, FloatArray | None]:
    """The reference paths of F and of the tip (K, 2) over the runs of the paper's scenarios (the first robot's)."""
    from mm_pin.experiments.scenarios import PAPER_SCENARIOS

    ends = [float(r.t[-1]) for r in runs if r.metadata.get("scenario") in PAPER_SCENARIOS]
    if not ends:
        return None, None
    return reference_paths(robots[0], max(ends))


def _run_names(paths: Sequence[str]) -> list[str]:
    stems = [Path(p).stem for p in paths]
    if len(set(stems)) == len(stems):
        return stems
    return [f"{i}_{stem}" for i, stem in enumerate(stems)]

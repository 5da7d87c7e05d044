"""The ``mm-pin`` program: its argument parser, one subcommand per command module, and its entry point.

Each command module (:mod:`~mm_pin.cli.info`, :mod:`~mm_pin.cli.simulate`,
:mod:`~mm_pin.cli.compare`, :mod:`~mm_pin.cli.tune`, :mod:`~mm_pin.cli.margins`,
:mod:`~mm_pin.cli.view`) gives its ``NAME``, ``HELP``, ``DESCRIPTION``, ``add_arguments(parser)``
and ``run(args) -> int``. :func:`main` runs the chosen one and reports every package error,
file system error and interrupt in one line with its exit code, never as a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import sys
import warnings
from collections.abc import Sequence
from typing import Any, NoReturn

from mm_pin.cli import compare, info, margins, simulate, tune, view
from mm_pin.cli.common import add_robot_options, add_urdf
from mm_pin.cli.progress import progress_enabled
from mm_pin.errors import MMPinError, RunWarning, URDFWarning, one_line, user_frame

#: The commands, in the order ``mm-pin --help`` lists them.
COMMANDS = (info, simulate, compare, tune, margins, view)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``mm-pin simulate: error: ...; see --help``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mm-pin``."""
    parser = _Parser(
        prog="mm-pin",
        description="Mobile manipulator on Pinocchio: RAC / AFC / PIAFC.",
        epilog="Every command has --help. Bad input exits with code 2 and one line on stderr.",
    )
    parser.add_argument(
        "--urdf", default=None, help="robot URDF (default: the config's [robot].urdf, or the packaged robot)"
    )
    add_robot_options(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="{info,simulate,compare,margins,view,tune}")
    for command in COMMANDS:
        subparser = sub.add_parser(command.NAME, help=command.HELP, description=command.DESCRIPTION)
        command.add_arguments(subparser)
        subparser.set_defaults(func=command.run)
        add_urdf(subparser)
    return parser


class _Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C (every cleanup runs) but exiting with 128 + 15."""


def _interrupt(signum: int, frame: Any) -> None:
    raise _Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mm-pin``; returns the exit code.

    SIGTERM is handled like Ctrl-C, so that a meshcat server started here is stopped too.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = None
    with contextlib.suppress(ValueError):  # not in the main thread: leave signals alone
        previous = signal.signal(signal.SIGTERM, _interrupt)
    shown = warnings.showwarning

    def show(message: Warning | str, category: type[Warning], *args: Any, **kwargs: Any) -> None:
        """mm_pin's URDF and run warnings as one ``mm-pin: warning:`` line on stderr; others as Python shows them."""
        if issubclass(category, (URDFWarning, RunWarning)):
            print(f"mm-pin: warning: {' '.join(str(message).split())}", file=sys.stderr)
        else:
            shown(message, category, *args, **kwargs)

    warnings.showwarning = show
    # mm_pin's notices (a law being compiled) as ``mm-pin:`` lines on stderr: progress, so as the progress
    # bars, only on a terminal and not with --quiet.
    notices = logging.StreamHandler(sys.stderr)
    notices.setFormatter(logging.Formatter("mm-pin: %(message)s"))
    logger = logging.getLogger("mm_pin")
    level = logger.level
    logger.addHandler(notices)
    logger.setLevel(logging.INFO if progress_enabled(getattr(args, "quiet", False)) else logging.WARNING)
    try:
        code = int(args.func(args))
        sys.stdout.flush()  # so that a closed pipe is reported here, not at exit
        return code
    except MMPinError as exc:
        print(f"mm-pin: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`mm-pin compare --json | head`): stop quietly
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as exc:  # a file system problem: still one line
        print(f"mm-pin: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        frame = user_frame(exc)
        if frame is None:
            raise  # a fault of mm_pin or of a library: its traceback is the report
        print(
            f"mm-pin: error: your code raised {type(exc).__name__}: {one_line(exc)} "
            f"(at {frame.filename}:{frame.lineno}, in {frame.name}); call it from Python to see the traceback",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt as exc:
        terminated = isinstance(exc, _Terminated)
        print(f"mm-pin: {'terminated' if terminated else 'interrupted'}", file=sys.stderr)
        return 143 if terminated else 130
    finally:
        warnings.showwarning = shown
        logger.removeHandler(notices)
        logger.setLevel(level)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)

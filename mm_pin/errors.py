"""The package's exception tree.

Every error raised on purpose by mm_pin derives from :class:`MMPinError`, and also from
the built-in exception it refines, so ``except ValueError`` keeps working for callers who
do not know this package. Messages name the bad value and what was expected.
"""

from __future__ import annotations

import sys
import traceback
from pathlib import Path
from typing import Any


def one_line(exc: BaseException, limit: int = 2000) -> str:
    """An exception's message on one line: line breaks and runs of spaces collapsed, at most ``limit`` characters.

    Messages from parsers (urdfdom, zipfile, json) may hold several lines; a command prints one.
    """
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[:limit] + "..."


def user_frame(exc: BaseException) -> traceback.FrameSummary | None:
    """The innermost frame of ``exc`` in the user's own code (a law file), or None when it is not there.

    Frames of mm_pin itself and of the installed libraries (under ``sys.prefix``,
    ``sys.base_prefix``, the user's site-packages or any of ``sysconfig``'s paths) are not the user's.
    """
    import site
    import sysconfig

    package = Path(__file__).resolve().parent
    places = [sys.prefix, sys.base_prefix, site.getusersitepackages(), *sysconfig.get_paths().values()]
    libraries = {Path(p).resolve() for p in places if p}
    for frame in reversed(traceback.extract_tb(exc.__traceback__)):
        if frame.filename.startswith("<"):
            continue
        path = Path(frame.filename).resolve()
        if path.is_relative_to(package) or any(path.is_relative_to(lib) for lib in libraries):
            continue
        return frame
    return None


class MMPinError(Exception):
    """Base class of every error raised by mm_pin."""


class InvalidInputError(MMPinError, ValueError):
    """An argument has the wrong shape, type or a non-finite or out-of-range value."""


class URDFError(MMPinError, ValueError):
    """The robot description cannot be used: malformed, or missing a required element."""


class URDFNotFoundError(URDFError, FileNotFoundError):
    """The URDF file does not exist."""


class InvalidGainsError(InvalidInputError):
    """Controller gains are malformed (shape, sign or non-finite entries)."""


class NoEquilibriumError(InvalidInputError):
    """A law has no (relative) equilibrium on the task, or none the robot can take (within its joint limits)."""


class ResultFileError(MMPinError, ValueError):
    """A saved result file is missing, corrupt or of an unknown format."""


class ResultExistsError(MMPinError, FileExistsError):
    """Saving would overwrite an existing file and overwriting was not allowed."""


class ViewerServerError(MMPinError, RuntimeError):
    """The meshcat server subprocess did not start (it exited early or never printed its URLs)."""


class LawStepError(MMPinError, RuntimeError):
    """A control law's step raised during a run: the law, the simulated time and the exception's own message.

    The exception the step raised is ``__cause__`` (its traceback is there, for ``--debug``
    and for Python). Made with :meth:`from_exception`.

    Attributes
    ----------
    law : str
        The law's name.
    t : float
        Simulation time in [s] of the control sample whose step raised.
    """

    def __init__(self, message: str, *, law: str, t: float) -> None:
        super().__init__(message)
        self.law = law
        self.t = t

    @classmethod
    def from_exception(cls, law: str, t: float, cause: BaseException) -> LawStepError:
        """The error for ``cause``, raised by law ``law``'s step at ``t``, naming the user's innermost frame."""
        frames = traceback.extract_tb(cause.__traceback__)
        frame = user_frame(cause) or (frames[-1] if frames else None)
        where = f" (at {frame.filename}:{frame.lineno}, in {frame.name})" if frame is not None else ""
        message = f"law {law!r} raised {type(cause).__name__} at t = {t:.6g} s: {cause}{where}"
        return cls(message, law=law, t=t)

    def __reduce__(self) -> tuple[Any, ...]:  # keep picklable across processes
        return (_rebuild_law_step, (str(self), self.law, self.t))


def _rebuild_law_step(message: str, law: str, t: float) -> LawStepError:
    return LawStepError(message, law=law, t=t)


class DesignSolverError(MMPinError, RuntimeError):
    """The design's convex program could not be solved (solver failure, or cvxpy missing): its answer is unknown."""


class SimulationDivergedError(MMPinError, RuntimeError):
    """The simulated state became non-finite or left its admissible bounds.

    Attributes
    ----------
    t : float
        Simulation time in [s] of the last finite, admissible state.
    reason : str
        What left its bound (for example ``"nu[wheel_left] = 1.2e+04 rad/s"``).
    result : SimResult (mm_pin.sim.result)
        The run up to and including the last admissible state.
    """

    def __init__(self, message: str, *, t: float, reason: str, result: Any) -> None:
        super().__init__(message)
        self.t = t
        self.reason = reason
        self.result = result

    def __reduce__(self) -> tuple[Any, ...]:  # keep picklable across processes
        return (_rebuild_diverged, (str(self), self.t, self.reason, self.result))


def _rebuild_diverged(message: str, t: float, reason: str, result: Any) -> SimulationDivergedError:
    return SimulationDivergedError(message, t=t, reason=reason, result=result)


class RunWarning(UserWarning):
    """A run completed with something its numbers do not show by themselves (a law's signal not finite)."""


class URDFWarning(UserWarning):
    """A URDF loaded with an approximation that the message states (a wheel axis a little off, a repaired inertia)."""

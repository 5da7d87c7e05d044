"""The package's exception tree.

Every error raised on purpose by mm_pin derives from :class:`MMPinError`, and also from
the built-in exception it refines, so ``except ValueError`` keeps working for callers who
do not know this package. Messages name the bad value and what was expected.
"""

from __future__ import annotations

from typing import Any


def one_line(exc: BaseException, limit: int = 2000) -> str:
    """An exception's message on one line: line breaks and runs of spaces collapsed, at most ``limit`` characters.

    Messages from parsers (urdfdom, zipfile, json) may hold several lines; a command prints one.
    """
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[:limit] + "..."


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

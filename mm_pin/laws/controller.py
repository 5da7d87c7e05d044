"""The controller interface: state and time in, actuator torques out, with a log.

A controller is called by the simulator once per control period ``Ts`` with the time and
what the sensors report (:class:`~mm_pin.sensors.Measurement`); the torque it returns is
held until the next call (zero-order hold). After each call, :meth:`Controller.signals`
reports internal signals (references, estimates, ...) that the simulator logs.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping

import numpy as np

from mm_pin.sensors import Measurement
from mm_pin.validation import FloatArray


class Controller(ABC):
    """Base class of every controller.

    Subclasses set :attr:`name` and implement :meth:`compute`; controllers with internal
    state (integrators, previous samples) also override :meth:`reset`.
    """

    #: Short identifier used in tables and on the command line (``"rac-piafc"``).
    name: str = "controller"

    def reset(self) -> None:
        """Clear internal state before a new run."""

    @abstractmethod
    def compute(self, t: float, y: Measurement) -> FloatArray:
        """Torques (n,) in [N m], actuator order, to apply from ``t`` until the next call.

        Parameters
        ----------
        t : float
            Time of the control sample in [s].
        y : Measurement
            What the sensors report at ``t``.
        """

    def signals(self) -> Mapping[str, FloatArray]:
        """Internal signals of the last :meth:`compute` call, name to 1-D array (copies)."""
        return {}


class FunctionController(Controller):
    """A controller made of a plain function ``fn(t, y) -> tau``.

    Parameters
    ----------
    fn : callable
        Called as ``fn(t, y)`` with the time in [s] and a Measurement; returns (n,) in [N m].
    name : str, optional
        Identifier for tables.
    """

    def __init__(self, fn: Callable[[float, Measurement], FloatArray], name: str = "function") -> None:
        self._fn = fn
        self.name = name

    def compute(self, t: float, y: Measurement) -> FloatArray:
        return np.asarray(self._fn(t, y), dtype=float)


class ZeroTorque(Controller):
    """Applies no torque: the open-loop, free-rolling robot."""

    name = "zero"

    def compute(self, t: float, y: Measurement) -> FloatArray:
        return np.zeros_like(y.nu)

"""The plant interface: what the one simulator loop needs of a plant, and nothing of a law.

A plant integrates a robot's motion under the actuator torque the loop holds. The loop
(:mod:`mm_pin.sim.simulator`, and its compiled twin) samples the law every ``Ts``, reads
the plant through its sensors, clips the torque to the drives, logs and stops on bounds;
the plant only keeps and advances its state. At every plant step k the loop calls, in order:

1. :meth:`Plant.configuration` and :meth:`Plant.velocity`: the physical ``q`` and ``nu``
   at ``t_k`` (logged, checked against the bounds, given to the callback and the sensors);
2. at a control instant, :meth:`Plant.measured_acceleration` (what an accelerometer reads
   at ``t_k``: the acceleration over the period before it), then :meth:`Plant.command`
   when the law's torque replaces the held one;
3. :meth:`Plant.advance` with the held torque and the disturbance: the acceleration to log
   for step k and the plant's own signals at ``t_k``; unless k is the last step, the
   plant moves to ``t_(k+1)``;
4. :meth:`Plant.finite`, then :meth:`Plant.settle` with the total torque at ``t_(k+1)``.

Each plant also says which signals it logs (:meth:`Plant.signal_sizes`), what its runs
record (:meth:`Plant.metadata`) and how its compiled twin is built (:meth:`Plant.native`):
the same step in C++ (``csrc/closed_loop.cpp``), tested step against step with this one.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from typing import Any

from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import FloatArray

#: A disturbance: time in [s] to torques (n,) in [N m], actuator order.
DisturbanceFn = Callable[[float], FloatArray]


class Plant(ABC):
    """Base class of the plants (module docstring).

    Parameters
    ----------
    robot : MobileManipulator
        The robot whose motion the plant integrates (its layout sizes everything).
    """

    #: ``"rolling"`` or ``"slip"`` (``SimResult.metadata["plant"]``).
    name: str = "plant"

    def __init__(self, robot: MobileManipulator) -> None:
        self.robot = robot

    def check_dt(self, dt: float) -> None:
        """Refuse a plant step the plant cannot integrate (default: any)."""

    def signal_sizes(self) -> Mapping[str, int]:
        """The plant's own logged signals and their sizes (default: none)."""
        return {}

    def metadata(self) -> dict[str, Any]:
        """What a run on this plant records besides the loop's facts."""
        return {"plant": self.name}

    @abstractmethod
    def start(self, q: FloatArray, nu: FloatArray, tau: FloatArray, tau_d: FloatArray, dt: float) -> None:
        """Begin at the physical ``q`` (nq,) and ``nu`` (n,) under the torque ``tau + tau_d``, stepping by ``dt``."""

    @abstractmethod
    def configuration(self) -> list[float]:
        """The physical configuration at the current step (its angles continued, not wrapped)."""

    @abstractmethod
    def velocity(self) -> FloatArray:
        """The actuator speeds ``nu`` (n,) at the current step."""

    @abstractmethod
    def measured_acceleration(self) -> FloatArray:
        """The actuators' acceleration (n,) an accelerometer reads now: over the period before it."""

    def command(self, tau_old: FloatArray, tau_new: FloatArray) -> None:
        """The held torque changes from ``tau_old`` to ``tau_new`` at this step (default: nothing to do)."""

    @abstractmethod
    def advance(
        self, tau: FloatArray, tau_d: FloatArray, t: float, disturbance: DisturbanceFn | None, last: bool
    ) -> tuple[FloatArray, Mapping[str, FloatArray]]:
        """Step k: the acceleration (n,) to log and the plant's signals at ``t``; then move on unless ``last``.

        ``tau`` is the held torque, ``tau_d`` the disturbance at ``t``; ``disturbance``
        (or None) may be evaluated inside the step.
        """

    @abstractmethod
    def finite(self) -> bool:
        """Whether the state reached by the last :meth:`advance` is finite."""

    @abstractmethod
    def settle(self, total: FloatArray) -> None:
        """Make the state reached by the last :meth:`advance` current, under the total torque ``total``."""

    @abstractmethod
    def native(self) -> Any:
        """The plant's compiled twin (an object of the extension ``mm_pin._closed_loop``)."""

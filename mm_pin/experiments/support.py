"""Support loads, tip-over margin and friction use along a run (the physics of :mod:`mm_pin.plants.loads`).

For a slip-plant run they are the loads and slips the plant logged; for a rolling run, the
loads and constraint forces its plant logged at every step (``RollingPlant(robot, loads=True)``,
as :func:`mm_pin.experiments.compare.run_one` runs it, on either loop), else recomputed at each
evaluated sample from its state, torque and disturbance (the reference the logged ones are
tested against).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants.loads import SupportLoads, friction_use
from mm_pin.plants.slip import SlipModel
from mm_pin.sim.result import SimResult
from mm_pin.validation import FloatArray, as_positive

__all__ = ["LoadHistory", "load_history", "logged_loads", "support_loads"]


@dataclass(frozen=True)
class LoadHistory:
    """Support loads along a run.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Time in [s].
    contacts : tuple of str
        Contact names: ``wheel_left``, ``wheel_right``, then the casters.
    N : ndarray, shape (N, n_contacts)
        Normal forces in [N] (negative: that contact would lift off).
    tip_margin : ndarray, shape (N,)
        Distance of the centre of pressure inside the support polygon in [m] (negative: outside).
    friction_use : ndarray, shape (N, 2)
        ``|F_t| / (mu N)`` at the left and right wheel (inf where N <= 0).
    mu : float
        The friction coefficient used.
    """

    t: FloatArray
    contacts: tuple[str, ...]
    N: FloatArray
    tip_margin: FloatArray
    friction_use: FloatArray
    mu: float

    @property
    def supported(self) -> np.ndarray:
        """Per sample: every contact loaded (four-point support holds), shape (N,) bool."""
        return np.all(self.N > 0, axis=1)

    @property
    def rolling(self) -> np.ndarray:
        """Per sample: both wheels within friction (rolling without slip is possible), shape (N,) bool."""
        return np.all(self.friction_use < 1, axis=1)

    @property
    def valid(self) -> np.ndarray:
        """Per sample: support and rolling both hold, shape (N,) bool."""
        return self.supported & self.rolling

    def physical_until(self) -> float:
        """The time [s] of the first sample that is not :attr:`valid`; the last sample's time if every one is.

        Of the samples evaluated (every ``stride``-th of the run: :func:`load_history`), so up
        to ``stride - 1`` steps late, and blind to a violation between two of them.
        """
        bad = np.flatnonzero(~self.valid)
        return float(self.t[bad[0]] if bad.size else self.t[-1])

    def valid_intervals(self) -> list[tuple[float, float]]:
        """The time intervals ``(start, end)`` in [s] over which :attr:`valid` holds, in order."""
        out = []
        ok = self.valid
        k = 0
        while k < len(ok):
            if ok[k]:
                j = k
                while j + 1 < len(ok) and ok[j + 1]:
                    j += 1
                out.append((float(self.t[k]), float(self.t[j])))
                k = j + 1
            else:
                k += 1
        return out


def load_history(loads: SupportLoads, result: SimResult, mu: float = 0.6, stride: int = 1) -> LoadHistory:
    """Loads, tip-over margin and friction use at every ``stride``-th sample of a run of ``loads.robot``."""
    mu = as_positive(mu, "mu")
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise InvalidInputError(f"stride = {stride!r}, expected an integer >= 1")
    if result.metadata.get("plant") == "slip":
        return _slip_history(loads, result, stride)
    if logged_loads(loads, result):
        N = np.asarray(result.signals["N"])[::stride]
        lam = np.asarray(result.signals["lambda"])[::stride]
    else:
        N, lam = _computed_loads(loads, result, range(0, len(result), stride))
    sums = np.column_stack([N.sum(axis=1), N @ loads.positions[:, 0], N @ loads.positions[:, 1]])
    use = np.column_stack(friction_use(lam[:, 1], lam[:, 2], lam[:, 0], N[:, 0], N[:, 1], mu))
    return LoadHistory(result.t[::stride].copy(), loads.contacts, N, loads.margins(sums), use, mu)


def logged_loads(loads: SupportLoads, result: SimResult) -> bool:
    """Whether a run logged its loads at every sample, so that :func:`load_history` reads them.

    A slip-plant run always does; a rolling run when its plant was ``RollingPlant(robot,
    loads=...)`` with the contact stiffness of ``loads`` (others are recomputed, as are the
    loads of a run that did not log them).
    """
    if result.metadata.get("plant") == "slip":
        return True
    signals = result.signals
    return (
        "N" in signals
        and "lambda" in signals
        and np.shape(signals["N"])[1:] == (len(loads.contacts),)
        and result.metadata.get("load_stiffness") == loads.stiffness.tolist()
    )


def _computed_loads(loads: SupportLoads, result: SimResult, rows: range) -> tuple[FloatArray, FloatArray]:
    """The normal loads (k, n_contacts) and constraint forces (k, 3) at the samples ``rows``, recomputed.

    The reference of the loads a rolling plant logs (:class:`mm_pin.plants.rolling.RollingPlant`):
    each sample's acceleration from the forward dynamics under its total torque ``tau + tau_d``.
    """
    robot = loads.robot
    N = np.zeros((len(rows), len(loads.contacts)))
    lam = np.zeros((len(rows), 3))
    for out, k in enumerate(rows):
        q, nu = result.q[k], result.nu[k]
        total_tau = result.tau[k] + result.tau_d[k]
        N[out], lam[out] = loads.rolling_signals(q, nu, robot.forward_dynamics(q, nu, total_tau), total_tau)
    return N, lam


def _slip_history(loads: SupportLoads, result: SimResult, stride: int) -> LoadHistory:
    """The history of a slip-plant run, from the loads and slips it logged (:mod:`mm_pin.plants.slip`).

    Its friction use is ``|F| / (mu N)`` of the run's own friction law, below 1 by construction;
    a wheel counts as sliding (rolling does not hold) where it exceeds 0.99, a slip of about
    7 times the law's regularisation ``mu N / k``.
    """
    law = SlipModel(float(result.metadata["slip_stiffness"]), float(result.metadata["mu"]))
    N = np.asarray(result.signals["N"])[::stride]
    slip = np.asarray(result.signals["slip"])[::stride]
    use = np.zeros((len(N), 2))
    margin = np.zeros(len(N))
    positions = loads.positions
    for k in range(len(N)):
        for wheel in range(2):
            force, _ = law.wheel_force(np.array([slip[k, 1 + wheel], slip[k, 0]]), float(N[k, wheel]))
            use[k, wheel] = np.inf if N[k, wheel] <= 0 else np.hypot(*force) / (law.mu * N[k, wheel])
        sums = np.array([N[k].sum(), positions[:, 0] @ N[k], positions[:, 1] @ N[k]])
        margin[k] = loads.margin(*sums)
    rolling_use = np.where(use > 0.99, np.maximum(use, 1.0), use)  # sliding counts as friction exhausted
    return LoadHistory(result.t[::stride].copy(), loads.contacts, N, margin, rolling_use, law.mu)


def support_loads(
    robot: MobileManipulator, result: SimResult, *, mu: float = 0.6, stride: int = 1, stiffness: ArrayLike | None = None
) -> LoadHistory:
    """:func:`load_history` of a run in one call."""
    return load_history(SupportLoads(robot, stiffness), result, mu=mu, stride=stride)

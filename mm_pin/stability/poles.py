"""Where poles lie: stable, marginal or unstable, with a stated tolerance.

A pole's side of the stability boundary is a real number compared with zero: ``|z| - 1``
in discrete time, ``Re s`` in continuous time. Computed eigenvalues carry round-off, and
the loops of a nonholonomic platform at rest have defective eigenvalues at z = 1 (the
pose integrators form a Jordan block), which LAPACK returns split by up to
``(eps ||A||)^(1/k)`` for a block of size k: on the packaged robot's loops broken at one
actuator the triple pole at z = 1 comes back as ``1 ± 1.9e-9``. A count that compares
``|z|`` with 1 exactly flips on such round-off between two LAPACK builds. So every count
of the package uses :data:`POLE_TOL`: a pole within it of the boundary is *marginal*, and
is neither counted as stable nor as unstable.

``POLE_TOL = 1e-6`` is some 500 times the largest split measured on the packaged robot
(``python analysis/pole_roundoff.py`` measures it: 1.86e-9 with numpy 2.4.6's LAPACK), and
at ``Ts = 1 ms`` it is a rate of 1e-3 rad/s: a time constant of 1000 s, far beyond any
run the package makes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError

#: Tolerance on ``|z| - 1`` (discrete time) or ``Re s`` in [1/s] (continuous time) within which a pole is marginal.
POLE_TOL = 1e-6
#: Distance ``|z - 1|`` within which a discrete pole is *at* z = 1 (structural: a continuum of equilibria).
STRUCTURAL_TOL = 1e-8


@dataclass(frozen=True)
class PoleCount:
    """How many poles lie inside, on (within the tolerance) and outside the stability boundary.

    Attributes
    ----------
    stable : int
        ``|z| < 1 - tol`` (discrete) or ``Re s < -tol`` (continuous).
    marginal : int
        Within ``tol`` of the boundary: round-off may put them on either side.
    unstable : int
        ``|z| > 1 + tol`` or ``Re s > tol``.
    tol : float
        The tolerance used.
    """

    stable: int
    marginal: int
    unstable: int
    tol: float

    @property
    def total(self) -> int:
        return self.stable + self.marginal + self.unstable

    def admits(self, unstable: int) -> bool:
        """Whether a count of unstable poles taken without a tolerance is consistent with this one.

        True when ``unstable`` lies in ``[self.unstable, self.unstable + self.marginal]``:
        each marginal pole may have fallen on either side.
        """
        return self.unstable <= unstable <= self.unstable + self.marginal


def boundary_distance(poles: ArrayLike, *, discrete: bool = True) -> np.ndarray:
    """Signed distance of each pole from the stability boundary: ``|z| - 1`` or ``Re s`` (negative inside)."""
    p = np.asarray(poles, dtype=complex).ravel()
    return np.abs(p) - 1.0 if discrete else p.real


def count_poles(poles: ArrayLike, *, discrete: bool = True, tol: float = POLE_TOL) -> PoleCount:
    """Count ``poles`` as stable, marginal and unstable, with the tolerance ``tol`` on the boundary distance.

    Parameters
    ----------
    poles : array_like of complex
        Poles z (``discrete=True``) or s in [1/s] (``discrete=False``).
    discrete : bool, optional
        Which boundary: the unit circle (default) or the imaginary axis.
    tol : float, optional
        Half-width of the marginal band (default :data:`POLE_TOL`).

    Raises
    ------
    InvalidInputError
        ``tol`` is negative or not finite, or a pole is not finite.
    """
    if not (np.isfinite(tol) and tol >= 0.0):
        raise InvalidInputError(f"tol = {tol!r}, expected a finite number >= 0")
    d = boundary_distance(poles, discrete=discrete)
    if not np.isfinite(d).all():
        raise InvalidInputError(f"poles {np.asarray(poles).ravel()[~np.isfinite(d)]} are not finite")
    return PoleCount(
        stable=int(np.sum(d < -tol)),
        marginal=int(np.sum(np.abs(d) <= tol)),
        unstable=int(np.sum(d > tol)),
        tol=float(tol),
    )


def structural(poles: ArrayLike, tol: float = STRUCTURAL_TOL) -> np.ndarray:
    """Mask of the discrete poles at z = 1 (within ``tol``)."""
    return np.asarray(np.abs(np.asarray(poles, dtype=complex).ravel() - 1.0) < tol)

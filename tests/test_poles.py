"""Pole counts with a tolerance: analytic pole sets, a defective pole that round-off splits, verdicts."""

from __future__ import annotations

import control
import numpy as np
import pytest

from mm_pin.errors import InvalidInputError
from mm_pin.stability.linearise import ClosedLoopModel
from mm_pin.stability.poles import POLE_TOL, count_poles, structural


def test_counts_on_both_sides_of_the_unit_circle_and_on_it() -> None:
    z = [0.5, -0.9 + 0.1j, 1 - POLE_TOL / 2, np.exp(2j), -1 - POLE_TOL / 2, 1 + 2 * POLE_TOL, -1.5, 3j]
    count = count_poles(z)
    assert (count.stable, count.marginal, count.unstable) == (2, 3, 3)
    assert count.total == len(z) and count.tol == POLE_TOL


def test_counts_in_continuous_time_use_the_real_part() -> None:
    s = [-1.0, -1e-9 + 5j, 1e-9, 0.0, 2.0 - 1j, -POLE_TOL * 2]
    count = count_poles(s, discrete=False)
    assert (count.stable, count.marginal, count.unstable) == (2, 3, 1)


def test_a_defective_pole_at_one_is_marginal_however_round_off_splits_it() -> None:
    """A Jordan block at z = 1, as the pose integrators of the platform make, in a rotated basis.

    Its eigenvalues are exactly 1, but LAPACK returns them split by about (eps)^(1/3) times
    the coupling: compared with 1 exactly, some come out 'unstable', and which ones depends
    on the rotation (on the LAPACK build, for the package's loops).
    """
    rng = np.random.default_rng(3)
    exact_counts = set()
    for _ in range(20):
        J = np.eye(3) + np.diag([1e-3, 1e-3], 1)
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        z = np.linalg.eigvals(Q @ J @ Q.T)
        assert np.abs(np.abs(z) - 1.0).max() > 1e-12  # round-off did split it
        exact_counts.add(int(np.sum(np.abs(z) > 1.0)))
        count = count_poles(z)
        assert (count.stable, count.marginal, count.unstable) == (0, 3, 0)
        assert count.admits(int(np.sum(np.abs(z) > 1.0)))
    assert len(exact_counts) > 1  # without a tolerance the count flips


def test_admits_a_count_that_placed_marginal_poles_on_either_side() -> None:
    count = count_poles([1 + POLE_TOL / 3, 1 - POLE_TOL / 3, 2.0])
    assert [count.admits(k) for k in range(5)] == [False, True, True, True, False]


def test_structural_poles_are_those_at_one() -> None:
    mask = structural([1.0, 1 + 1e-10, -1.0, 1 + 1e-6, 0.2])
    assert mask.tolist() == [True, True, False, False, False]


@pytest.mark.parametrize("bad", [-1e-6, np.nan, np.inf])
def test_a_bad_tolerance_is_refused(bad: float) -> None:
    with pytest.raises(InvalidInputError, match=r"tol = .*, expected a finite number >= 0"):
        count_poles([0.5], tol=bad)


def test_non_finite_poles_are_refused() -> None:
    with pytest.raises(InvalidInputError, match="not finite"):
        count_poles([0.5, np.nan])


def _model(poles: list[float]) -> ClosedLoopModel:
    A = np.diag(poles)
    L = control.ss(np.zeros((1, 1)), np.zeros((1, 4)), np.zeros((4, 1)), np.zeros((4, 4)), dt=1e-3)
    return ClosedLoopModel("toy", 1e-3, A, L, tuple(f"x{i}" for i in range(len(poles))), None)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("poles", "verdict"),
    [
        ([0.5, 1.0, 0.999], "stable"),  # the structural pole at z = 1 does not count
        ([0.5, 1.0, -1.0 + POLE_TOL / 2], "marginal"),  # on the circle, away from z = 1
        ([0.5, 1 - POLE_TOL / 2 - 1e-7], "marginal"),  # inside, but closer than POLE_TOL
        ([0.5, -1.0 - 2 * POLE_TOL], "unstable"),
    ],
)
def test_a_closed_loop_within_the_tolerance_is_marginal_not_stable(poles: list[float], verdict: str) -> None:
    model = _model(poles)
    assert model.verdict() == verdict
    assert model.is_stable() == (verdict == "stable")
    assert model.structural_poles() == poles.count(1.0)

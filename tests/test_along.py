"""Margins along a run (frozen-time linearisation) against the LTI model and the held start."""

from __future__ import annotations

import numpy as np
import pytest

import mm_pin as mp
from mm_pin.experiments.margins import margins_table
from mm_pin.stability.along import margins_along


@pytest.fixture(scope="module")
def paper_run(robot: mp.MobileManipulator) -> tuple[mp.RACPIAFC, mp.SimResult]:
    g = mp.TUNED_GAINS
    law = mp.RACPIAFC(robot, mp.paper_reference(), g.rac, g.IN_P, g.IN_I, 1e-3)
    q0, nu0 = mp.paper_initial_state(robot)
    return law, mp.Simulator(robot).run(law, q0, nu0, 40.0)


def test_on_the_settled_circle_it_equals_the_lti_model(robot: mp.MobileManipulator, paper_run) -> None:  # type: ignore[no-untyped-def]
    law, run = paper_run
    (late,) = margins_along(run, law, robot, times=[40.0])
    lti = mp.analyse(mp.linearise(robot, law))
    assert late.drift_nu_dot < 1e-9
    assert late.stable and lti.stable
    assert late.critical_loop == lti.critical_loop.actuator
    for a, b in (
        (late.spectral_radius, lti.spectral_radius),
        (late.disk_margin, lti.disk_margin),
        (late.disk_gain_margin, lti.disk_gain_margin),
        (late.disk_phase_margin_deg, lti.disk_phase_margin_deg),
        (late.gain_interval[0], lti.critical_loop.gain_interval[0]),
        (late.gain_interval[1], lti.critical_loop.gain_interval[1]),
    ):
        assert a == pytest.approx(b, rel=1e-6)


def test_at_the_start_it_is_close_to_the_held_start_model(robot: mp.MobileManipulator, paper_run) -> None:  # type: ignore[no-untyped-def]
    """At t = 0 the run sits at the start configuration, like the held-start model, but the frozen model
    sees the circle's reference (rotating frame, moving target) and the start transient's torque
    (|nu_dot| about 1e3 rad/s^2), where the held model has neither: same arm configuration, so the
    estimator's contraction (the fast poles) is the same; the slow, platform and integrator poles move."""
    law, run = paper_run
    start = margins_along(run, law, robot, times=[0.01])[0]
    held = next(r for r in margins_table(robot, [law], at="start") if r["law"] == "rac-piafc")
    assert start.stable and held["stable"]
    # Measured: held start 0.342, frozen at 10 ms 0.275 (and at t = 0 a pole at |z| = 1 + 1e-6: under the
    # start's 174 N m the configuration dependence of M_r^-1 tau is large). Within 25 %, same critical loop.
    assert start.disk_margin == pytest.approx(held["disk_margin"], rel=0.25)
    assert start.critical_loop == held["critical_loop"]


def test_margins_along_refuses_a_controller_and_times_outside_the_run(robot: mp.MobileManipulator, paper_run) -> None:  # type: ignore[no-untyped-def]
    law, run = paper_run
    with pytest.raises(mp.MMPinError, match="outside the run"):
        margins_along(run, law, robot, times=[50.0])
    with pytest.raises(mp.MMPinError, match="law of the law protocol"):
        margins_along(run, mp.FunctionController(lambda t, y: np.zeros(4)), robot)  # type: ignore[arg-type]


def test_margins_along_a_point_to_point_run_freeze_the_world_frame(robot: mp.MobileManipulator) -> None:
    q0, nu0 = mp.paper_initial_state(robot)
    task = robot.task_position(q0)
    move = mp.PointToPointReference(task, task + np.array([0.3, 0.0, 0.0, 0.3, 0.0]), 2.0)
    law = mp.RACAFC(robot, move, mp.TUNED_GAINS.rac, mp.TUNED_GAINS.IN)
    run = mp.Simulator(robot).run(law, q0, nu0, 1.0)
    rows = margins_along(run, law, robot, times=[0.5, 1.0])
    assert all(r.stable for r in rows) and rows[0].drift_nu_dot > 0


def test_margins_along_a_slip_plant_run_is_refused(robot: mp.MobileManipulator, paper_run) -> None:  # type: ignore[no-untyped-def]
    """The linear model is the rolling plant's: along a run that slips it would describe another robot."""
    from mm_pin.plants.slip import SlipModel, SlipPlant

    law, _ = paper_run
    q0, nu0 = mp.paper_initial_state(robot)
    slipping = mp.Simulator(SlipPlant(robot, SlipModel(1e5)), dt=1e-4, Ts=1e-3).run(law, q0, nu0, 0.002)
    assert slipping.metadata["plant"] == "slip"
    with pytest.raises(mp.MMPinError, match="the run is of the slip plant, and the linear model is the rolling"):
        margins_along(slipping, law, robot)

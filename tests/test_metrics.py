"""Metrics against hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest

from mm_pin.experiments.metrics import compute_metrics, static_normal_forces, track_errors
from mm_pin.model.robot import MobileManipulator
from mm_pin.references import PointToPointReference
from mm_pin.sim.simulator import SimResult


def synthetic_run(q: np.ndarray, n: int = 11, tau: float = 2.0, nu: float = 0.5) -> SimResult:
    t = np.linspace(0.0, 1.0, n)
    return SimResult(
        t=t,
        q=np.tile(q, (n, 1)),
        nu=np.full((n, 4), nu),
        nu_dot=np.zeros((n, 4)),
        tau=np.full((n, 4), tau) * np.where(t > 0.5, -1.5, 1.0)[:, None],
        tau_d=np.zeros((n, 4)),
        metadata={"controller": "hand", "status": "completed"},
    )


def test_track_errors_and_statistics_by_hand(robot: MobileManipulator) -> None:
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -0.9, 1.2])
    task = robot.task_position(q)
    goal = task + np.array([0.003, -0.004, 0.0, 0.0, 0.02])  # F off by 5 mm, tip by 20 mm
    ref = PointToPointReference(goal, goal, 1.0)
    run = synthetic_run(q)
    errors = track_errors(robot, run, ref)
    np.testing.assert_allclose(errors.F, 0.005, atol=1e-12)
    np.testing.assert_allclose(errors.tip, 0.02, atol=1e-12)
    m = compute_metrics(robot, run, ref, settle=0.0)
    assert m.tip_error_mean_m == pytest.approx(0.02) and m.tip_error_rms_m == pytest.approx(0.02)
    assert m.F_error_max_m == pytest.approx(0.005)
    # Energy: tau.nu = 4 * 2 * 0.5 = 4 W for t <= 0.5, -6 W after; trapezoid over 0.1 s steps.
    power = np.where(run.t > 0.5, -6.0, 4.0)
    assert m.energy_J == pytest.approx(np.trapezoid(power, run.t))
    assert m.peak_torque_Nm == pytest.approx(3.0)


def test_normal_forces_carry_the_weight(robot: MobileManipulator) -> None:
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -0.9, 1.2])
    N = static_normal_forces(robot, q)
    total_mass = 40.0 + 2 * 1.0 + 0.5 + 0.35 + 0.1  # platform (with caster), wheels, links, tip
    assert N.sum() == pytest.approx(total_mass * 9.81, rel=1e-9)
    assert np.all(N > 0)
    # The arm reaches to the right (theta_1 < 0): the right wheel carries more.
    assert N[1] > N[0]


def test_a_record_says_what_was_run_and_how_it_was_judged(robot: MobileManipulator) -> None:
    """Two runs that differ only in their limits and start are told apart by their records' conditions."""
    import json

    from mm_pin.experiments.compare import run_one
    from mm_pin.experiments.scenarios import Scenario

    records = []
    for limits, start in ((False, "paper"), (True, "ramped")):
        scenario = Scenario("none", duration=0.2, settle=0.1, limits=limits, start=start, Ts=2e-3)
        records.append(json.loads(json.dumps(run_one(robot, "pd", scenario).metrics.as_dict())))
    unlimited, ramped = (r["conditions"] for r in records)
    assert (unlimited["limits"], unlimited["start"], unlimited["actuator_limits"]) == (False, "paper", None)
    assert (ramped["limits"], ramped["start"]) == (True, "ramped")
    assert ramped["actuator_limits"]["effort"] == robot.effort_limits.tolist()
    for c in (unlimited, ramped):  # the runs logged their loads: judged at every sample
        assert (c["dt"], c["Ts"], c["plant"], c["mu"], c["load_stride"]) == (1e-3, 2e-3, "rolling", 0.6, 1)


def test_the_torque_speed_line_counts_as_drive_limited(robot: MobileManipulator) -> None:
    """The paper's start rides the torque-speed line for milliseconds: effort alone sees one sample of it."""
    from mm_pin.experiments.compare import run_one
    from mm_pin.experiments.scenarios import Scenario

    outcome = run_one(robot, "rac", Scenario("none", duration=0.05, settle=0.02))
    m, r = outcome.metrics, outcome.result
    effort, speed = robot.effort_limits[0], robot.velocity_limits[0]
    # by hand, wheel L: the drive gives effort * (1 - nu / speed) forward at speed nu
    on_line = np.abs(r.tau[:-1, 0] - effort * (1.0 - r.nu[:-1, 0] / speed)) < 1e-9 * effort
    expected = float(np.sum(on_line * np.diff(r.t)))
    assert expected >= 0.004
    assert m.drive_limited_s[0] == pytest.approx(expected, abs=1.5e-3)  # plus the samples at -effort, if any
    assert m.saturation_s[0] < m.drive_limited_s[0]


def test_a_record_names_its_gains_sensors_stiffness_and_robot(robot: MobileManipulator) -> None:
    """The rest of what a run was made under: the gain set, the sensors' specification, the slip plant's stiffness,
    the contact stiffness of its loads and the robot's URDF digest; each as JSON."""
    import hashlib
    import json

    from mm_pin.experiments.compare import run_one
    from mm_pin.experiments.scenarios import Scenario
    from mm_pin.sensors import SensorSpec

    prototype = Scenario("none", duration=0.02, settle=0.01, sensors=SensorSpec.prototype())
    c = json.loads(json.dumps(run_one(robot, "rac-afc", prototype).metrics.as_dict()))["conditions"]
    assert c["gains"] == "tuned"
    assert c["sensor_spec"]["current_range_A"] == 10.0 and c["sensor_spec"]["Ts"] == 1e-3
    assert c["load_stiffness"] == [1.0, 1.0, 1.0, 1.0] and c["slip_stiffness"] is None
    assert c["robot_sha256"] == hashlib.sha256(robot.urdf_xml.encode()).hexdigest()
    slip = Scenario("none", duration=0.002, settle=0.001, dt=1e-4, plant="slip", slip_stiffness=2e5)
    c = run_one(robot, "pd", slip).metrics.conditions
    assert (c["plant"], c["slip_stiffness"], c["sensor_spec"]["current_noise_A"]) == ("slip", 2e5, 0.0)


def test_the_table_never_rounds_an_invalid_run_to_100_and_says_until_when_it_was_physical() -> None:
    """RAC under the paper's impacts, ramped: one invalid sample of 15 001 (friction use 1.0015 at 10.300 s) read
    '100.0' valid; the row now reads 99.9 and physical until 10.3; a valid run reads 100.0 and 'all'."""
    from mm_pin.experiments.compare import ComparisonTable
    from mm_pin.experiments.metrics import RunMetrics

    common = dict(
        controller="rac", diverged=False, settle_s=5.0, tip_error_mean_m=1e-3, tip_error_rms_m=1e-3,
        tip_error_max_m=1e-3, F_error_mean_m=1e-3, F_error_rms_m=1e-3, F_error_max_m=1e-3,
        heading_error_mean_rad=0.0, energy_J=1.0, peak_torque_Nm=5.0, friction_ratio_max=1.0015,
        friction_ratio_settled_max=1.0015, slip=True, contacts=("a", "b", "c"), normal_load_min_N=(80.0, 90.0, 85.0),
        tip_margin_min_m=0.23, saturation_s=(0.0,) * 4,
    )  # fmt: skip
    one_bad = RunMetrics(
        disturbance="impact",
        valid_fraction=1.0 - 1.0 / 15001,
        valid_intervals=((0.0, 10.299), (10.301, 15.0)),
        physical_until_s=10.3,
        **common,  # type: ignore[arg-type]
    )
    valid = RunMetrics(
        disturbance="none", valid_fraction=1.0, valid_intervals=((0.0, 15.0),), physical_until_s=15.0, **common
    )  # type: ignore[arg-type]
    rows = ComparisonTable((one_bad, valid), "tuned").to_markdown().splitlines()[2:4]
    cells = [[c.strip() for c in row.split("|")[1:-1]] for row in rows]
    assert cells[0][12:14] == ["99.9", "10.3"]
    assert cells[1][12:14] == ["100.0", "all"]


def test_the_error_figures_dash_a_run_after_its_first_invalid_sample() -> None:
    """Figs. 7-9: what follows a run's first invalid sample is drawn dashed (the rolling model's continuation)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mm_pin.experiments.metrics import TrackErrors
    from mm_pin.viz.plots import track_error_figure

    t = np.linspace(0.0, 1.0, 11)
    e = TrackErrors(t, np.full(11, 1e-3), np.full(11, 2e-3), np.zeros(11))
    fig = track_error_figure(
        {"paper": e, "ramped": e}, "x", point="tip", physical_until={"paper": t[3], "ramped": t[-1]}
    )
    lines = fig.axes[0].get_lines()
    solid = [ln for ln in lines if ln.get_linestyle() == "-"]
    dashed = [ln for ln in lines if ln.get_linestyle() == "--" and len(ln.get_xdata())]
    assert [len(ln.get_xdata()) for ln in solid] == [4, 11]  # paper through t = 0.3 s, ramped whole
    assert len(dashed) == 1 and dashed[0].get_xdata()[0] == pytest.approx(0.3)
    assert "first invalid sample" in " ".join(text.get_text() for text in fig.axes[0].get_legend().get_texts())
    plt.close(fig)


def test_the_time_on_the_limits_is_given_in_total_and_as_the_longest_stretch() -> None:
    """By hand: on for samples 1-3 and 6-7 of a 0.1 s grid: 0.5 s in total, 0.3 s at the longest."""
    from mm_pin.experiments.metrics import _time_on

    t = np.arange(10) * 0.1
    flags = np.zeros((10, 2), dtype=bool)
    flags[1:4, 0] = True
    flags[6:8, 0] = True
    flags[9, 1] = True  # the last sample counts for nothing: no time follows it
    np.testing.assert_allclose(_time_on(flags, t), [0.5, 0.0], atol=1e-15)
    np.testing.assert_allclose(_time_on(flags, t, longest=True), [0.3, 0.0], atol=1e-15)


def test_a_record_gives_the_longest_stretch_on_the_drives_bound(robot: MobileManipulator) -> None:
    from mm_pin.experiments.compare import run_one
    from mm_pin.experiments.scenarios import Scenario

    m = run_one(robot, "rac", Scenario("none", duration=0.05, settle=0.02)).metrics
    assert len(m.drive_limited_longest_s) == 4 and len(m.saturation_longest_s) == 4
    for longest, total in zip(m.drive_limited_longest_s, m.drive_limited_s, strict=True):
        assert 0.0 <= longest <= total + 1e-15
    assert m.drive_limited_longest_s[0] >= 0.004  # the paper's start rides the torque-speed line for 6 ms


def test_the_load_stride_is_checked_by_its_own_name(robot: MobileManipulator) -> None:
    from mm_pin.errors import InvalidInputError
    from mm_pin.experiments.compare import run_one
    from mm_pin.experiments.metrics import compute_metrics
    from mm_pin.experiments.scenarios import Scenario, scenario_reference

    scenario = Scenario("none", duration=0.02, settle=0.01)
    result = run_one(robot, "pd", scenario).result
    with pytest.raises(InvalidInputError, match=r"load_stride = 0, expected an integer >= 1"):
        compute_metrics(robot, result, scenario_reference(robot, scenario), settle=0.01, load_stride=0)

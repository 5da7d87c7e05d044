"""Sensor models: delay, quantisation, filtering, seeded noise."""

from __future__ import annotations

import numpy as np
import pytest

from mm_pin.errors import InvalidInputError
from mm_pin.sensors import ActuatorSensors, Measurement, SensorSpec


def sample(k: int) -> Measurement:
    return Measurement(1e-3 * k, np.zeros(7), np.zeros(4), np.full(4, float(k)), np.full(4, 0.1 * k))


def test_ideal_spec_passes_truth() -> None:
    s = ActuatorSensors(SensorSpec.ideal(), 1e-3)
    y = s.measure(sample(3))
    np.testing.assert_allclose(y.nu_dot, 3.0)
    np.testing.assert_allclose(y.tau, 0.3)


def test_extra_delay_returns_older_samples() -> None:
    s = ActuatorSensors(SensorSpec(extra_delay_samples=2), 1e-3)
    out = [s.measure(sample(k)).nu_dot[0] for k in range(6)]
    assert out == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0]


def test_current_quantisation_and_noise_are_seeded() -> None:
    spec = SensorSpec(current_lsb_A=0.01, current_noise_A=0.005, seed=7)
    a = [ActuatorSensors(spec, 1e-3).measure(sample(5)).tau for _ in range(2)]
    np.testing.assert_array_equal(a[0], a[1])
    lsb_torque = 0.01 * spec.Ktn * spec.gear_ratio
    np.testing.assert_allclose(np.round(a[0] / lsb_torque) * lsb_torque, a[0], atol=1e-12)


def test_first_order_filter_step_response() -> None:
    """After n samples of a unit step the output is 1 - (1 - alpha)^(n) with alpha = 1 - exp(-2 pi fc Ts)."""
    fc, Ts = 20.0, 1e-3
    s = ActuatorSensors(SensorSpec(filter_cutoff_hz=fc), Ts)
    s.measure(Measurement(0, np.zeros(7), np.zeros(4), np.zeros(4), np.zeros(4)))
    step = Measurement(0, np.zeros(7), np.zeros(4), np.ones(4), np.ones(4))
    out = [s.measure(step).nu_dot[0] for _ in range(10)]
    alpha = 1 - np.exp(-2 * np.pi * fc * Ts)
    np.testing.assert_allclose(out, 1 - (1 - alpha) ** np.arange(1, 11))


def test_encoder_acceleration_is_the_second_difference_of_counts() -> None:
    spec = SensorSpec(acceleration="encoder", encoder_counts_per_rev=1e9)
    s = ActuatorSensors(spec, 1e-3)
    a = 3.0
    out = []
    for k in range(5):
        t = 1e-3 * k
        q = np.zeros(7)
        q[3:] = 0.5 * a * t**2
        out.append(s.measure(Measurement(t, q, np.zeros(4), np.zeros(4), np.zeros(4))).nu_dot[0])
    # quantisation error of a second difference: at most 2 counts / Ts^2 = 0.0126 rad/s^2 here
    assert out[-1] == pytest.approx(a, abs=2 * (2 * np.pi / 1e9) / 1e-6)
    assert out[:2] == [0.0, 0.0]  # two samples are needed before the first difference


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"extra_delay_samples": -1}, "extra_delay_samples = -1"),
        ({"acceleration": "gyro"}, "acceleration = 'gyro'"),
        ({"filter_cutoff_hz": 0.0}, "filter_cutoff_hz = 0.0"),
        ({"Ktn": -0.1}, "Ktn = -0.1"),
    ],
)
def test_bad_sensor_specs_raise(kwargs: dict, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        SensorSpec(**kwargs)


def test_current_sensor_saturates_at_its_range() -> None:
    spec = SensorSpec(current_range_A=10.0)
    s = ActuatorSensors(spec, 1e-3)
    limit = 10.0 * spec.Ktn * spec.gear_ratio  # 62.5 N m
    y = s.measure(Measurement(0.0, np.zeros(7), np.zeros(4), np.zeros(4), np.array([100.0, -100.0, 30.0, -70.0])))
    np.testing.assert_allclose(y.tau, [limit, -limit, 30.0, -limit])
    with pytest.raises(InvalidInputError, match="current_range_A = 0"):
        SensorSpec(current_range_A=0)

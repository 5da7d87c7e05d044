"""What the controller sees: the measurement record and sensor models.

The simulator hands the sensors the true plant sample at each control instant; a sensor
model turns it into what a real controller would read. :class:`IdealSensors` passes the
truth through unchanged; :class:`ActuatorSensors` models the AFC's current-based torque
measurement (``tau = I_t Ktn``, eq. 18b, here with the gear ratio) and its acceleration
measurement (accelerometer or differentiated encoder), with noise, quantisation, a
low-pass filter and extra delay (:class:`SensorSpec`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass

import numpy as np

from mm_pin.errors import InvalidInputError
from mm_pin.validation import FloatArray, as_positive

_concatenate = np.concatenate


@dataclass(frozen=True)
class Measurement:
    """A sample of the robot's state, true or as measured.

    Attributes
    ----------
    t : float
        Time in [s].
    q : ndarray, shape (nq,)
        Physical configuration (x, y, phi, theta_L, theta_R, arm coordinates), [m], [rad].
    nu : ndarray, shape (n,)
        Reduced velocity in [rad/s], actuator order.
    nu_dot : ndarray, shape (n,)
        Reduced acceleration in [rad/s^2] just before ``t`` (produced by the torque held
        over the previous period).
    tau : ndarray, shape (n,)
        Actuator torque in [N m] applied just before ``t`` (what a current sensor reads).
    """

    t: float
    q: FloatArray
    nu: FloatArray
    nu_dot: FloatArray
    tau: FloatArray


class Sensors(ABC):
    """Base class of sensor models: truth in, measurement out, once per control period."""

    def reset(self) -> None:
        """Clear internal state (delay lines, filters, noise generators) before a run."""

    @abstractmethod
    def measure(self, truth: Measurement) -> Measurement:
        """Return what the controller reads at ``truth.t``."""


class IdealSensors(Sensors):
    """Perfect, instantaneous sensors: the controller reads the truth."""

    def measure(self, truth: Measurement) -> Measurement:
        return truth


@dataclass(frozen=True)
class SensorSpec:
    """How the AFC's two measurements, actuator torque and acceleration, are obtained.

    The measurement at a control instant t_k always describes the period before t_k (the
    torque held over it and the acceleration at its end): the AFC loop thus has one
    sample of delay by construction. ``extra_delay_samples`` adds more.

    Attributes
    ----------
    extra_delay_samples : int
        Further delay of both measurements, in control samples (>= 0).
    Ktn : float
        Motor torque constant in [N m/A] (the authors' models, docs/parameters.md: 0.0625).
    gear_ratio : float
        Gear ratio between motor and joint (docs/parameters.md: 100). The torque sensor is a
        current sensor: ``tau_meas = Ktn * gear_ratio * i_meas``.
    current_noise_A : float
        Standard deviation of the current sensor's noise in [A].
    current_lsb_A : float
        Quantisation step of the current measurement in [A] (0: none).
    current_range_A : float or None
        Range of the current sensor in [A]: readings saturate at +/- this (None: no
        limit). 10 A is +/-62.5 N m at the joint through Ktn x gear = 6.25 N m/A.
    acceleration : {"true", "accelerometer", "encoder"}
        ``"true"``: the plant's acceleration; ``"accelerometer"``: plus white noise of
        ``accel_noise`` [rad/s^2]; ``"encoder"``: the second backward difference of
        encoder angles quantised to ``encoder_counts_per_rev`` counts per joint turn.
    accel_noise : float
        Accelerometer noise standard deviation in [rad/s^2].
    encoder_counts_per_rev : float
        Encoder counts per revolution of the joint (after the gear).
    filter_cutoff_hz : float or None
        Cut-off of a first-order low-pass filter applied to both measurements (the same
        filter, so that ``tau_meas - IN a_meas`` stays consistent); None: no filter.
    seed : int
        Seed of the noise generator (reset at every run).
    """

    extra_delay_samples: int = 0
    Ktn: float = 0.0625
    gear_ratio: float = 100.0
    current_noise_A: float = 0.0
    current_lsb_A: float = 0.0
    current_range_A: float | None = None
    acceleration: str = "true"
    accel_noise: float = 0.0
    encoder_counts_per_rev: float = 2000.0 * 100.0
    filter_cutoff_hz: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.extra_delay_samples, int) or self.extra_delay_samples < 0:
            raise InvalidInputError(f"extra_delay_samples = {self.extra_delay_samples!r}, expected an integer >= 0")
        if self.acceleration not in ("true", "accelerometer", "encoder"):
            raise InvalidInputError(
                f"acceleration = {self.acceleration!r}, expected one of 'true', 'accelerometer', 'encoder'"
            )
        as_positive(self.Ktn, "Ktn")
        as_positive(self.gear_ratio, "gear_ratio")
        if self.current_range_A is not None:
            as_positive(self.current_range_A, "current_range_A")
        for name in ("current_noise_A", "current_lsb_A", "accel_noise"):
            as_positive(getattr(self, name), name, allow_zero=True)
        as_positive(self.encoder_counts_per_rev, "encoder_counts_per_rev")
        if self.filter_cutoff_hz is not None:
            as_positive(self.filter_cutoff_hz, "filter_cutoff_hz")

    @classmethod
    def ideal(cls) -> SensorSpec:
        """Exact measurements with only the structural one-sample delay (the paper's simulation)."""
        return cls()

    @classmethod
    def prototype(cls, seed: int = 0) -> SensorSpec:
        """Our estimate of the paper's prototype (section 6); the paper gives no sensor data.

        A DAS-1602 card (12-bit ADC) reads a current sensor of +/-10 A range: LSB 4.9 mA
        (0.031 N m at the joint through Ktn = 0.0625 N m/A and a 100:1 gear), noise 10 mA;
        readings saturate at +/-10 A (+/-62.5 N m, below the start transient's 174 N m).
        The acceleration comes from an accelerometer with 0.5 rad/s^2 noise per sample;
        both signals pass a 30 Hz first-order filter, as analogue anti-alias stages do.
        """
        return cls(
            current_noise_A=0.010,
            current_lsb_A=20.0 / 4096,
            current_range_A=10.0,
            acceleration="accelerometer",
            accel_noise=0.5,
            filter_cutoff_hz=30.0,
            seed=seed,
        )


class ActuatorSensors(Sensors):
    """Torque (current x Ktn x gear) and acceleration sensors of :class:`SensorSpec`.

    Position and velocity are passed through exactly (the RAC's feedback); only the
    AFC's torque and acceleration are degraded.

    Parameters
    ----------
    spec : SensorSpec
        Sensor characteristics.
    Ts : float
        Control period in [s] (for the filter and encoder differences).
    """

    def __init__(self, spec: SensorSpec, Ts: float) -> None:
        self.spec = spec
        self.Ts = as_positive(Ts, "Ts")
        cutoff = spec.filter_cutoff_hz
        self._alpha = 1.0 if cutoff is None else 1.0 - float(np.exp(-2.0 * np.pi * cutoff * self.Ts))
        self.reset()

    @property
    def alpha(self) -> float:
        """The filter's coefficient per sample, ``1 - exp(-2 pi f_c Ts)`` (1: no filter)."""
        return self._alpha

    def reset(self) -> None:
        spec = self.spec
        self._rng = np.random.default_rng(spec.seed)
        self._filtered: tuple[FloatArray, FloatArray] | None = None
        self._queue: deque[tuple[FloatArray, FloatArray]] = deque()
        self._angles: deque[FloatArray] = deque(maxlen=3)
        # Fast path of measure() for noise-free, unquantised torque and the true acceleration
        # (the ideal spec, with or without filter and delay): the same arithmetic on one
        # stacked vector (tau, nu_dot) of 2n, scaled by (k, .., k, 1, .., 1) so that the torque
        # goes through k (tau / k) and the acceleration through (a / 1) 1 = a exactly.
        self._plain = (
            spec.current_noise_A <= 0
            and spec.current_lsb_A <= 0
            and spec.current_range_A is None
            and spec.acceleration == "true"
        )
        self._alpha0 = np.array(self._alpha)
        self._state: FloatArray | None = None
        self._scale: FloatArray | None = None  # (k, .., k, 1, .., 1): set at the first measurement (n actuators)
        self._delay_line: deque[FloatArray] = deque()

    def _raw(self, truth: Measurement) -> tuple[FloatArray, FloatArray]:
        spec = self.spec
        k = spec.Ktn * spec.gear_ratio
        current = truth.tau / k
        n = truth.tau.shape[0]
        if spec.current_noise_A > 0:
            current = current + self._rng.normal(0.0, spec.current_noise_A, n)
        if spec.current_range_A is not None:
            current = np.clip(current, -spec.current_range_A, spec.current_range_A)
        if spec.current_lsb_A > 0:
            current = np.round(current / spec.current_lsb_A) * spec.current_lsb_A
        tau = k * current
        if spec.acceleration == "encoder":
            step = 2.0 * np.pi / spec.encoder_counts_per_rev
            self._angles.append(np.round(truth.q[3:] / step) * step)
            if len(self._angles) == 3:
                a2, a1, a0 = self._angles[0], self._angles[1], self._angles[2]
                accel = (a0 - 2.0 * a1 + a2) / self.Ts**2
            else:
                accel = np.zeros(n)
        else:
            accel = truth.nu_dot.copy()
            if spec.acceleration == "accelerometer" and spec.accel_noise > 0:
                accel = accel + self._rng.normal(0.0, spec.accel_noise, n)
        return tau, accel

    def measure(self, truth: Measurement) -> Measurement:
        if self._plain:
            scale = self._scale
            if scale is None or scale.shape[0] != 2 * truth.tau.shape[0]:
                n, k = truth.tau.shape[0], self.spec.Ktn * self.spec.gear_ratio
                self._scale = scale = np.concatenate((np.full(n, k), np.ones(n)))
            raw = _concatenate((truth.tau, truth.nu_dot)) / scale * scale
            state = self._state
            self._state = state = raw if state is None else state + self._alpha0 * (raw - state)
            if self.spec.extra_delay_samples:
                line = self._delay_line
                line.append(state)
                while len(line) > self.spec.extra_delay_samples + 1:
                    line.popleft()
                state = line[0]
            out = state.copy()
            n = truth.tau.shape[0]
            return Measurement(truth.t, truth.q, truth.nu, out[n:], out[:n])
        tau, accel = self._raw(truth)
        if self._filtered is None:
            self._filtered = (tau, accel)
        else:
            a = self._alpha
            f_tau, f_acc = self._filtered
            self._filtered = (f_tau + a * (tau - f_tau), f_acc + a * (accel - f_acc))
        self._queue.append(self._filtered)
        while len(self._queue) > self.spec.extra_delay_samples + 1:
            self._queue.popleft()
        tau_out, accel_out = self._queue[0]
        return Measurement(truth.t, truth.q, truth.nu, accel_out.copy(), tau_out.copy())

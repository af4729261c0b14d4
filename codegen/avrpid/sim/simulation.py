"""Closed-loop simulation: plants discretised exactly at T, a floating-point PID, and step metrics.

Plants work in measurement counts: the controller output u (counts) drives
the plant input, and the plant output y is rounded to the int16 measurement.
Each plant is a linear state-space model discretised with zero-order hold
(the controller output is constant between samples), so the sampled response
is exact at every T, not an Euler approximation.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

Matrix = list[list[float]]

INT16_MIN, INT16_MAX = -32768, 32767

if TYPE_CHECKING:
    from avrpid.gen.factors import Derived


def _multiply(a: Matrix, b: Matrix) -> Matrix:
    return [[sum(a[i][k] * b[k][j] for k in range(len(b))) for j in range(len(b[0]))] for i in range(len(a))]


def matrix_exponential(matrix: Matrix) -> Matrix:
    """e^M by scaling and squaring with a Taylor series; ample for the 2x2 and 3x3 plants here."""
    size = len(matrix)
    norm = max(sum(abs(value) for value in row) for row in matrix)
    squarings = max(0, math.ceil(math.log2(norm)) + 1) if norm > 0 else 0
    scaled = [[value / 2**squarings for value in row] for row in matrix]
    result = [[float(i == j) for j in range(size)] for i in range(size)]
    term = [row[:] for row in result]
    for order in range(1, 20):
        term = [[value / order for value in row] for row in _multiply(term, scaled)]
        result = [[result[i][j] + term[i][j] for j in range(size)] for i in range(size)]
    for _ in range(squarings):
        result = _multiply(result, result)
    return result


def zero_order_hold(a: Matrix, b: list[float], duration: float) -> tuple[Matrix, list[float]]:
    """A_d, B_d of dx/dt = A x + B u with u held for ``duration``: exp([[A, B], [0, 0]]·duration)."""
    size = len(a)
    augmented = [[*(value * duration for value in a[i]), b[i] * duration] for i in range(size)]
    augmented.append([0.0] * (size + 1))
    exponential = matrix_exponential(augmented)
    return [row[:size] for row in exponential[:size]], [row[size] for row in exponential[:size]]


def held(a_hold: Matrix, b_hold: list[float], state: list[float], plant_input: float) -> list[float]:
    """The state after holding ``plant_input`` over a span whose ZOH matrices are a_hold, b_hold.

    The order of operations is part of the contract: avrpid.batch repeats it in C to the bit.
    """
    return [sum(a * x for a, x in zip(row, state)) + b * plant_input for row, b in zip(a_hold, b_hold)]


def output_of(c: list[float], state: list[float]) -> float:
    return sum(gain * value for gain, value in zip(c, state))


@dataclass
class LinearPlant:
    """dx/dt = A x + B (u + load), y = C x, with u held for T and an optional input dead time."""

    name: str
    a: Matrix
    b: list[float]
    c: list[float]
    sample_period: float
    dead_time_samples: int = 0
    state: list[float] = field(init=False)

    def __post_init__(self) -> None:
        self.a_discrete, self.b_discrete = zero_order_hold(self.a, self.b, self.sample_period)
        self.reset()

    def reset(self) -> None:
        self.state = [0.0] * len(self.a)
        self._pipeline: deque[float] = deque([0.0] * self.dead_time_samples)

    @property
    def output(self) -> float:
        return output_of(self.c, self.state)

    def step(self, plant_input: float) -> float:
        """Apply ``plant_input`` for one sample period; return the output at the next sample."""
        self._pipeline.append(plant_input)
        applied = self._pipeline.popleft()
        self.state = held(self.a_discrete, self.b_discrete, self.state, applied)
        return self.output


class ContinuousPlant:
    """A LinearPlant's continuous model advanced over arbitrary spans of time.

    For processor-in-the-loop runs, where the input changes whenever the
    firmware writes its PWM register, not on a sample grid. The input reaches
    the plant after the dead time, exactly; between changes it is held.
    """

    def __init__(self, plant: LinearPlant) -> None:
        self.model = plant
        self.dead_time = plant.dead_time_samples * plant.sample_period
        self.state = [0.0] * len(plant.a)
        self.time = 0.0
        self.input = 0.0
        self._pending: deque[tuple[float, float]] = deque()
        self._holds: dict[int, tuple[Matrix, list[float]]] = {}

    @property
    def output(self) -> float:
        return output_of(self.model.c, self.state)

    def set_input(self, time: float, plant_input: float) -> None:
        """From ``time`` on the plant's input is ``plant_input`` (it arrives after the dead time)."""
        self._pending.append((time + self.dead_time, plant_input))

    def _hold(self, duration: float) -> None:
        if duration <= 0:
            return
        # Event spacings repeat (they are whole CPU cycles), so the exponentials are cached per picosecond.
        key = round(duration * 1e12)
        if key not in self._holds:
            self._holds[key] = zero_order_hold(self.model.a, self.model.b, duration)
        a_hold, b_hold = self._holds[key]
        self.state = held(a_hold, b_hold, self.state, self.input)

    def advance_to(self, time: float) -> None:
        while self._pending and self._pending[0][0] <= time:
            change, plant_input = self._pending.popleft()
            self._hold(change - self.time)
            self.time = max(self.time, change)
            self.input = plant_input
        self._hold(time - self.time)
        self.time = time


def first_order(gain: float, time_constant: float, sample_period: float, dead_time: float = 0.0) -> LinearPlant:
    """K / (τs + 1), optionally with an input dead time (a whole number of samples)."""
    samples = round(dead_time / sample_period)
    if not math.isclose(samples * sample_period, dead_time, abs_tol=1e-12):
        raise ValueError(f"dead time {dead_time} s is not a whole number of {sample_period} s samples")
    name = "first-order plus dead time" if samples else "first-order lag"
    return LinearPlant(name, [[-1 / time_constant]], [gain / time_constant], [1.0], sample_period, samples)


def second_order(gain: float, natural_frequency: float, damping: float, sample_period: float) -> LinearPlant:
    """K·ω² / (s² + 2ζωs + ω²) in controllable canonical form."""
    omega = natural_frequency
    return LinearPlant("second-order", [[0.0, 1.0], [-omega**2, -2 * damping * omega]],
                       [0.0, gain * omega**2], [1.0, 0.0], sample_period)


def integrator(gain: float, sample_period: float) -> LinearPlant:
    """K / s."""
    return LinearPlant("integrator", [[0.0]], [gain], [1.0], sample_period)


@dataclass
class FloatPid:
    """The ideal controller avrpid approximates, with the same structure as avrpid.model, in floating point."""

    kp: float
    ki: float
    kd: float
    sample_period: float
    output_min: float
    output_max: float
    integral_min: float  # output units
    integral_max: float
    setpoint_weight_p: float = 1.0  # b
    setpoint_weight_d: float = 0.0  # c
    filter_time: float = 0.0  # Td/N in seconds; 0 = no filter
    tracking_time: float | None = None  # Tt of back-calculation; None = clamping only
    reverse: bool = False
    integral: float = 0.0
    derivative: float = 0.0
    last: tuple[float, float] | None = None
    saturation: int = 0  # +1 / −1: the last output was clamped high / low

    def step(self, setpoint: float, measurement: float) -> float:
        sign = -1.0 if self.reverse else 1.0
        period = self.sample_period
        last_setpoint, last_measurement = self.last if self.last is not None else (setpoint, measurement)
        self.last = (setpoint, measurement)
        error = sign * (setpoint - measurement)
        proportional = sign * self.kp * (self.setpoint_weight_p * setpoint - measurement)
        derivative = sign * self.kd / period * (self.setpoint_weight_d * (setpoint - last_setpoint)
                                                + last_measurement - measurement)
        if self.filter_time:
            self.derivative += period / (period + self.filter_time) * (derivative - self.derivative)
            derivative = self.derivative
        # Conditional integration as in avrpid.model, unless back-calculation takes care of windup.
        pushes_further = (self.saturation > 0 and error > 0) or (self.saturation < 0 and error < 0)
        if self.tracking_time is not None or not pushes_further:
            self.integral = max(self.integral_min, min(self.integral_max,
                                                       self.integral + self.ki * period * error))
        total = proportional + derivative + self.integral
        output = max(self.output_min, min(self.output_max, total))
        self.saturation = 1 if total > self.output_max else -1 if total < self.output_min else 0
        if self.tracking_time is not None:
            self.integral = max(self.integral_min, min(self.integral_max, self.integral
                                                       + min(1.0, period / self.tracking_time) * (output - total)))
        return output


    def retuned(self, new: FloatPid, setpoint: float, measurement: float) -> FloatPid:
        """``new``'s gains with this controller's state, after a step at these inputs with the old gains: the
        integral takes over the change of the P term there, within the new limits, as pid_set_params() does."""
        sign = -1.0 if self.reverse else 1.0
        old_p = sign * self.kp * (self.setpoint_weight_p * setpoint - measurement)
        new_p = sign * new.kp * (new.setpoint_weight_p * setpoint - measurement)
        integral = max(new.integral_min, min(new.integral_max, self.integral + old_p - new_p))
        return replace(new, integral=integral, derivative=self.derivative, last=self.last,
                       saturation=self.saturation)


Controller = Callable[[int, int], float]


def ideal_controller(derived: Derived) -> FloatPid:
    """The floating-point PID with ``derived``'s physical gains, structure and limits, before any quantisation."""
    gains, config, structure = derived.config.gains, derived.config, derived.config.structure
    low, high = derived.integral_limits
    return FloatPid(gains.kp, gains.ki, gains.kd, gains.sample_period, config.output_min, config.output_max,
                    low, high, structure.setpoint_weight_p, structure.setpoint_weight_d,
                    gains.kd / gains.kp / structure.filter_ratio if structure.filter_ratio else 0.0,
                    structure.tracking_time, structure.reverse)


@dataclass(frozen=True)
class Trajectory:
    sample_period: float
    setpoints: list[float]
    outputs: list[float]  # plant output y(n), before rounding
    controls: list[float]  # controller output u(n)

    def metrics(self, start: int = 0, end: int | None = None) -> StepMetrics:
        return step_metrics(self, start, end)


def measurement_of(plant_output: float, limits: tuple[int, int] = (INT16_MIN, INT16_MAX)) -> int:
    """What an integer converter with the given range would read of the plant output."""
    low, high = limits
    return max(low, min(high, round(plant_output)))


def closed_loop(controller: Controller, plant: LinearPlant, setpoints: Sequence[float],
                load: Sequence[float] | None = None, quantise: bool = True,
                measurement_limits: tuple[int, int] = (INT16_MIN, INT16_MAX),
                idle: tuple[int, float] = (0, 0.0)) -> Trajectory:
    """Run ``controller(setpoint, measurement)`` against ``plant`` for len(setpoints) samples.

    With ``quantise`` the controller sees integer counts within ``measurement_limits``
    (as the firmware does); without it, the exact plant output (for the ideal
    floating-point loop). ``idle = (samples, control)`` holds the control for
    that many samples before the controller first runs, as firmware does
    between reset and its first timer tick.
    """
    plant.reset()
    outputs, controls = [], []
    idle_samples, idle_control = idle
    for index, setpoint in enumerate(setpoints):
        output = plant.output
        measured = measurement_of(output, measurement_limits) if quantise else output
        target = round(setpoint) if quantise else setpoint
        control = idle_control if index < idle_samples else controller(target, measured)
        outputs.append(output)
        controls.append(control)
        plant.step(control + (load[index] if load is not None else 0.0))
    return Trajectory(plant.sample_period, list(setpoints), outputs, controls)


@dataclass(frozen=True)
class StepMetrics:
    overshoot: float  # fraction of the step size beyond the final setpoint
    settling_time: float  # seconds until y stays within 2 % of the step around the setpoint
    steady_state_error: float  # |setpoint − y| averaged over the last 10 % of the window
    iae: float  # Σ|setpoint − y|·T over the window


def step_metrics(trajectory: Trajectory, start: int = 0, end: int | None = None) -> StepMetrics:
    """Metrics of the step that the setpoint takes at sample ``start``, up to sample ``end``."""
    end = len(trajectory.outputs) if end is None else end
    outputs = trajectory.outputs[start:end]
    setpoints = trajectory.setpoints[start:end]
    final = setpoints[-1]
    initial = trajectory.outputs[start]
    size = final - initial
    direction = 1.0 if size >= 0 else -1.0
    overshoot = max(0.0, max(direction * (y - final) for y in outputs)) / abs(size) if size else 0.0
    band = 0.02 * abs(size)
    outside = [index for index, y in enumerate(outputs) if abs(y - final) > band]
    settling = (outside[-1] + 1 if outside else 0) * trajectory.sample_period
    tail = max(1, len(outputs) // 10)
    steady = sum(abs(s - y) for s, y in zip(setpoints[-tail:], outputs[-tail:])) / tail
    iae = sum(abs(s - y) for s, y in zip(setpoints, outputs)) * trajectory.sample_period
    return StepMetrics(overshoot, settling, steady, iae)

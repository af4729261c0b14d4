"""The sampled loop, linear, as avrpid's simulators run it: margins, the ultimate point and predicted responses.

Timing (avrpid.sim.simulation.closed_loop): at sample k the controller reads y[k] = y(kT) and at once
writes u[k], which a zero-order hold applies from kT to (k + 1)T, after the plant's dead time. There is
no further computation delay. The plant is its exact ZOH discretisation (plants.py), so every figure
here is exact for the sampled loop, with no continuous-time approximation.

The controller is pid.c's structure, linearised (no output limits, no measurement rounding):

    u[k] = s·(b·Kp·r[k] − Kp·y[k]) + I[k] + D[k]
    I[k] = I[k−1] + s·(Ki·T)·(r[k] − y[k])
    D[k] = D[k−1] + α·(s·(Kd/T)·(c·(r[k] − r[k−1]) + y[k−1] − y[k]) − D[k−1])

with s = −1 for reverse action and α = T/(T + Td/N) (1 without a filter). :func:`quantised` takes the
gains from the factors of the generated header; :func:`physical` takes the configuration's own.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import control
import numpy as np
from scipy import optimize

from avrpid.sim import simulation as sim

if TYPE_CHECKING:
    from avrpid.gen.factors import Derived

#: Points of the frequency grid, log-spaced from NYQUIST_DECADES below the Nyquist frequency up to it.
GRID_POINTS = 6000
NYQUIST_DECADES = 7.0
#: The predicted responses' band for the settling time, as simulation.step_metrics uses.
SETTLING_BAND = 0.02


@dataclass(frozen=True)
class Controller:
    """Per-sample gains of pid.c's linear part: what each factor stands for, in output counts per count."""

    sample_period: float
    kp: float  # on the measurement
    ki: float  # Ki·T
    kd: float  # Kd/T, on the measurement
    setpoint_p: float  # b·Kp
    setpoint_d: float  # c·Kd/T
    filter: float = 1.0  # α
    sign: float = 1.0  # −1: reverse acting

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A, B, C, D with inputs (r, y), output u. States: I[k−1] (with integral action), D[k−1], r[k−1], y[k−1]."""
        s, alpha = self.sign, self.filter
        kd_r, kd_y = alpha * s * self.setpoint_d, alpha * s * self.kd
        a = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0 - alpha, -kd_r, kd_y], [0.0] * 4, [0.0] * 4]
        b = [[s * self.ki, -s * self.ki], [kd_r, -kd_y], [1.0, 0.0], [0.0, 1.0]]
        c = [[1.0, 1.0 - alpha, -kd_r, kd_y]]
        d = [[s * (self.ki + self.setpoint_p) + kd_r, -s * (self.ki + self.kp) - kd_y]]
        keep = slice(0, 4) if self.ki else slice(1, 4)  # without integral action I stays 0: drop its state
        return (np.array(a)[keep, keep], np.array(b)[keep], np.array(c)[:, keep], np.array(d))

    def model(self) -> control.StateSpace:
        a, b, c, d = self.state_space()
        return control.ss(a, b, c, d, self.sample_period)


def quantised(derived: Derived) -> Controller:
    """The controller the generated header makes: every gain from its factor's quantised value."""
    layout = derived.layout

    def value(name: str) -> float:
        factor = derived.factor(name)
        return factor.quantised if factor is not None else 0.0

    kp, ki, kd = value("P"), value("I") if layout.integral_action else 0.0, value("D")
    if not layout.derivative_action:
        kd = 0.0
    weights = {"one": 1.0, "zero": 0.0}
    setpoint_p = value("Pb") if layout.setpoint_weight_p == "fraction" else weights[layout.setpoint_weight_p] * kp
    setpoint_d = value("Dc") if layout.setpoint_weight_d == "fraction" else weights[layout.setpoint_weight_d] * kd
    alpha = value("filter") if layout.derivative_filter else 1.0
    return Controller(derived.config.gains.sample_period, kp, ki, kd, setpoint_p, setpoint_d, alpha,
                      -1.0 if layout.reverse else 1.0)


def physical(derived: Derived) -> Controller:
    """The same controller with the configuration's exact gains, as avrpid.sim.simulation.FloatPid runs it."""
    ideal = sim.ideal_controller(derived)
    period = ideal.sample_period
    kd = ideal.kd / period
    alpha = period / (period + ideal.filter_time)
    return Controller(period, ideal.kp, ideal.ki * period, kd, ideal.setpoint_weight_p * ideal.kp,
                      ideal.setpoint_weight_d * kd, alpha, -1.0 if ideal.reverse else 1.0)


def proportional(gain: float, sample_period: float) -> Controller:
    """P only, on the error."""
    return Controller(sample_period, abs(gain), 0.0, 0.0, abs(gain), 0.0, 1.0, 1.0 if gain >= 0 else -1.0)


@dataclass(frozen=True)
class SampledPlant:
    """A LinearPlant's sampled model: the rational part and a dead time of whole samples."""

    sample_period: float
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    delay: int  # samples

    @classmethod
    def of(cls, plant: sim.LinearPlant) -> SampledPlant:
        return cls(plant.sample_period, np.array(plant.a_discrete), np.array(plant.b_discrete).reshape(-1, 1),
                   np.array(plant.c).reshape(1, -1), plant.dead_time_samples)

    @cached_property
    def rational(self) -> control.StateSpace:
        """The plant without its dead time, as a state-space model in z."""
        return control.ss(self.a, self.b, self.c, [[0.0]], self.sample_period)

    def response(self, omega: np.ndarray) -> np.ndarray:
        """G(e^{jωT}), dead time included.

        C(zI − A)⁻¹B, one linear solve per frequency: a transfer function's coefficients lose every digit
        for repeated poles near z = 1 (eight equal lags sampled at a hundredth of their time constant).
        """
        z = np.exp(1j * np.atleast_1d(omega) * self.sample_period)
        size = len(self.a)
        shifted = z[:, None, None] * np.eye(size) - self.a[None, :, :]
        states = np.linalg.solve(shifted, np.broadcast_to(self.b.astype(complex), (len(z), size, 1)))
        return (self.c @ states).reshape(-1) * z ** (-self.delay)

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A, B, C of the plant with its dead time as a shift register of held inputs ahead of it."""
        size, delay = len(self.a), self.delay
        a = np.zeros((size + delay, size + delay))
        b = np.zeros((size + delay, 1))
        a[:size, :size] = self.a
        if delay:
            a[:size, size + delay - 1:] = self.b  # the oldest held input drives the plant
            a[size + 1:, size:size + delay - 1] = np.eye(delay - 1)
            b[size, 0] = 1.0
        else:
            b[:size] = self.b
        c = np.hstack([self.c, np.zeros((1, delay))])
        return a, b, c


@dataclass(frozen=True)
class Loop:
    plant: SampledPlant
    controller: Controller

    @property
    def sample_period(self) -> float:
        return self.plant.sample_period

    @property
    def nyquist(self) -> float:
        return math.pi / self.sample_period

    def grid(self) -> np.ndarray:
        return self.nyquist * np.logspace(-NYQUIST_DECADES, 0.0, GRID_POINTS)

    @cached_property
    def from_measurement(self) -> control.TransferFunction:
        """∂u/∂y of the controller, as a transfer function in z."""
        return control.tf(self.controller.model())[0, 1]

    def response(self, omega: np.ndarray) -> np.ndarray:
        """The loop gain L(e^{jωT}) = −(∂u/∂y)·G: the loop is stable with margins when 1 + L stays away from 0."""
        omega = np.atleast_1d(omega)
        z = np.exp(1j * omega * self.sample_period)
        return -np.atleast_1d(self.from_measurement(z)).reshape(-1) * self.plant.response(omega)

    def closed_loop(self) -> control.StateSpace:
        """Inputs (r, load), outputs (y, u)."""
        ap, bp, cp = self.plant.state_space()
        ac, bc, cc, dc = self.controller.state_space()
        br, by = bc[:, :1], bc[:, 1:]
        dr, dy = dc[:, :1], dc[:, 1:]
        a = np.block([[ap + bp @ dy @ cp, bp @ cc], [by @ cp, ac]])
        b = np.block([[bp @ dr, bp], [br, np.zeros((len(ac), 1))]])
        c = np.block([[cp, np.zeros((1, len(ac)))], [dy @ cp, cc]])
        d = np.block([[np.zeros((1, 2))], [dr, np.zeros((1, 1))]])
        return control.ss(a, b, c, d, self.sample_period)

    def spectral_radius(self) -> float:
        """The largest closed-loop pole magnitude: below 1 is stable."""
        return float(max(abs(np.linalg.eigvals(self.closed_loop().A))))


def _refine_root(function, low: float, high: float) -> float:
    return float(optimize.brentq(function, low, high, xtol=1e-14 * high, rtol=4 * np.finfo(float).eps,
                                 maxiter=200))


def _negative_real_crossings(response, omega: np.ndarray) -> list[float]:
    """Frequencies (ascending) where the response crosses the negative real axis, Nyquist included.

    The Nyquist frequency itself is real for every sampled system, so it is judged by its sign alone.
    """
    values = response(omega)
    crossings = []
    for index in range(len(omega) - 2):
        first, second = values[index], values[index + 1]
        if (first.imag == 0 or first.imag * second.imag < 0) and min(first.real, second.real) < 0:
            if first.imag == 0:
                crossings.append(float(omega[index]))
                continue
            root = _refine_root(lambda w: float(response(np.array([w]))[0].imag), omega[index], omega[index + 1])
            if response(np.array([root]))[0].real < 0:
                crossings.append(root)
    if values[-1].real < 0:
        crossings.append(float(omega[-1]))
    return crossings


@dataclass(frozen=True)
class UltimatePoint:
    gain: float  # Kc: the P gain at which the sampled loop oscillates without growing or decaying
    period: float  # Pc, seconds
    frequency: float  # rad/s


def ultimate_point(plant: sim.LinearPlant, reverse: bool = False) -> UltimatePoint:
    """Kc and Pc of the sampled loop under P control: where the plant's phase first reaches −180°."""
    sampled = SampledPlant.of(plant)
    sign = -1.0 if reverse else 1.0

    def response(omega: np.ndarray) -> np.ndarray:
        return sign * sampled.response(omega)

    loop = Loop(sampled, proportional(1.0, plant.sample_period))
    crossings = _negative_real_crossings(response, loop.grid())
    if not crossings:
        raise ValueError("the plant's phase never reaches −180° below the Nyquist frequency, so a P loop "
                         "cannot be brought to sustained oscillation")
    frequency = crossings[0]
    return UltimatePoint(float(1.0 / abs(response(np.array([frequency]))[0])), 2 * math.pi / frequency, frequency)


@dataclass(frozen=True)
class Margins:
    stable: bool
    ms: float  # max |1/(1 + L)|
    ms_frequency: float  # rad/s
    gain_margin: float  # factor; inf when the phase never reaches −180°
    phase_crossover: float | None  # rad/s
    phase_margin: float  # degrees; inf when |L| never crosses 1
    gain_crossover: float | None  # rad/s


def margins(loop: Loop) -> Margins:
    omega = loop.grid()
    values = loop.response(omega)
    sensitivity = np.abs(1.0 / (1.0 + values))
    peak = int(np.argmax(sensitivity))
    low, high = omega[max(peak - 1, 0)], omega[min(peak + 1, len(omega) - 1)]
    best = optimize.minimize_scalar(lambda w: -abs(1.0 / (1.0 + loop.response(np.array([w]))[0])),
                                    bounds=(low, high), method="bounded", options={"xatol": 1e-12 * high})
    ms, ms_frequency = (-best.fun, best.x) if -best.fun > sensitivity[peak] else (sensitivity[peak], omega[peak])

    gain_margin, phase_crossover = math.inf, None
    for crossing in _negative_real_crossings(loop.response, omega):
        factor = 1.0 / abs(loop.response(np.array([crossing]))[0])
        if 1.0 < factor < gain_margin:
            gain_margin, phase_crossover = factor, crossing
    magnitude = np.abs(values) - 1.0
    phase_margin, gain_crossover = math.inf, None
    for index in np.nonzero(magnitude[:-1] * magnitude[1:] < 0)[0]:
        crossing = _refine_root(lambda w: abs(loop.response(np.array([w]))[0]) - 1.0, omega[index],
                                omega[index + 1])
        margin = math.degrees(cmath.phase(-loop.response(np.array([crossing]))[0]))
        margin = margin if margin > -180.0 else margin + 360.0
        if abs(margin) < abs(phase_margin):
            phase_margin, gain_crossover = margin, crossing
    return Margins(loop.spectral_radius() < 1.0, float(ms), float(ms_frequency), gain_margin, phase_crossover,
                   phase_margin, gain_crossover)


@dataclass(frozen=True)
class Response:
    """A predicted response: y and u at every sample, with the step metrics of simulation.step_metrics."""

    trajectory: sim.Trajectory
    peak: float  # largest |y − final setpoint|, counts (the load response's peak deviation)
    overshoot: float  # fraction of the step
    settling_time: float  # s: the 2 % band of the step, or of the peak deviation for a load
    iae: float  # Σ|r − y|·T, counts·s


def horizon(loop: Loop, minimum_samples: int = 50, maximum_samples: int = 200_000) -> int:
    """Samples enough for the slowest closed-loop mode to decay below one part in e^12."""
    radius = loop.spectral_radius()
    if radius >= 1.0:
        return minimum_samples * 4
    samples = math.ceil(12.0 / -math.log(radius)) if radius > 0 else minimum_samples
    return max(minimum_samples, min(maximum_samples, samples + loop.plant.delay))


def simulate(loop: Loop, setpoints: np.ndarray, loads: np.ndarray) -> sim.Trajectory:
    """The linear sampled loop over the given setpoint and load sequences (python-control)."""
    result = control.forced_response(loop.closed_loop(), inputs=np.vstack([setpoints, loads]))
    outputs = np.asarray(result.outputs)
    return sim.Trajectory(loop.sample_period, [float(value) for value in setpoints],
                          [float(value) for value in outputs[0]], [float(value) for value in outputs[1]])


def step_response(loop: Loop, step: float, samples: int | None = None) -> Response:
    """The response to a setpoint step at sample 1 (the controller's first step sees r = 0, as a
    controller started at rest does)."""
    count = samples or horizon(loop)
    setpoints = np.full(count, float(step))
    setpoints[0] = 0.0
    trajectory = simulate(loop, setpoints, np.zeros(count))
    metrics = sim.step_metrics(trajectory, 1)
    peak = max(abs(y - step) for y in trajectory.outputs[1:]) if trajectory.outputs[1:] else 0.0
    return Response(trajectory, peak, metrics.overshoot, metrics.settling_time, metrics.iae)


def load_response(loop: Loop, load: float, samples: int | None = None) -> Response:
    """The response to a step of ``load`` counts added to the plant input at sample 1, setpoint 0."""
    count = samples or horizon(loop)
    loads = np.full(count, float(load))
    loads[0] = 0.0
    trajectory = simulate(loop, np.zeros(count), loads)
    deviation = [abs(y) for y in trajectory.outputs]
    peak = max(deviation)
    outside = [index for index, value in enumerate(deviation) if value > SETTLING_BAND * peak]
    settling = (outside[-1] if outside else 0) * loop.sample_period
    iae = sum(deviation) * loop.sample_period
    return Response(trajectory, peak, 0.0, settling, iae)

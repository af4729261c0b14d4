"""MIGO: the largest integral gain whose sampled loop keeps the maximum sensitivity at or below a bound.

Åström, Panagopoulos and Hägglund (1998) for PI, Åström and Hägglund (2004) for PID: maximise Ki subject
to Ms ≤ the bound. Here the constraint is imposed on the loop as it runs, the plant's exact ZOH model with
its dead time (loop.SampledPlant, python-control) and pid.c's controller with its derivative filter:

    −∂u/∂y = Kp + Ki·T·z/(z − 1) + α·(Kd/T)·(z − 1)/(z − (1 − α)),   α = 1/(1 + (Kd/T)/(N·Kp))

so ``|1 + L(e^(jωT))| ≥ 1/Ms`` on a frequency grid up to the Nyquist frequency. scipy's SLSQP solves the
problem in the logarithms of the gains from a feasible start (the AMIGO gains, scaled down until they meet
the bound), then the grid is refined around the sensitivity peak until the exact Ms (loop.margins) holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from scipy import optimize

from avrpid.sim.plants import Plant
from avrpid.tune import loop

#: The derivative filter MIGO's PID carries: Td/N with N = 10, the usual choice.
FILTER_N = 10.0
#: Frequency points of the constraint grid, log-spaced over GRID_DECADES below the Nyquist frequency.
GRID_POINTS = 1500
GRID_DECADES = 5.0
#: PID: the controller's gain at the Nyquist frequency (what it passes of measurement noise) at most this
#: many times the AMIGO start's. Without it the optimum on a plant without dead time is a PID of ever
#: higher gain, limited only by the sampling, that no actuator would follow.
NOISE_GAIN_FACTOR = 2.0
#: How far (in e-folds) one round of the optimiser may take each gain; halved after a round that ends on
#: an unstable loop.
SEARCH_SPAN = 3.0
#: Rounds of SLSQP, each from the last accepted point, until Ki grows by less than CONVERGED (in e-folds).
ROUNDS = 8
CONVERGED = 1e-3
#: The start's shrink factor per step.
START_SHRINK = 0.8
#: The exact Ms may exceed the bound by this much before the grid is refined.
MS_SLACK = 0.002


@dataclass(frozen=True)
class Result:
    kp: float
    ki: float  # 1/s, Kp/Ti
    kd: float  # s, Kp·Td (0 for PI)
    n: float | None  # the derivative filter's N (None for PI)
    ms: float  # exact, the sampled loop with these gains (not yet quantised)
    iterations: int


def _controller(sample_period: float, kp: float, ki: float, kd: float, sign: float) -> loop.Controller:
    alpha = 1.0 / (1.0 + (kd / sample_period) / (FILTER_N * kp)) if kd else 1.0
    return loop.Controller(sample_period, kp, ki * sample_period, kd / sample_period, kp, 0.0, alpha, sign)


def _responses(z: np.ndarray, sample_period: float) -> tuple[np.ndarray, np.ndarray]:
    """The proportional and integral parts of −∂u/∂y per unit gain at the points z: 1 and T·z/(z − 1)."""
    integral = control.tf([sample_period, 0.0], [1.0, -1.0], sample_period)
    return np.ones_like(z), np.atleast_1d(integral(z)).reshape(-1)


def _controller_response(z: np.ndarray, sample_period: float, kp: float, ki: float, kd: float,
                         parts: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """−∂u/∂y of pid.c at the points z, by python-control; ``parts`` from :func:`_responses` for these z."""
    proportional, integral = parts if parts is not None else _responses(z, sample_period)
    values = kp * proportional + ki * integral
    if kd:
        alpha = 1.0 / (1.0 + (kd / sample_period) / (FILTER_N * kp))
        derivative = control.tf([1.0, -1.0], [1.0, -(1.0 - alpha)], sample_period)
        values = values + alpha * kd / sample_period * np.atleast_1d(derivative(z)).reshape(-1)
    return values


def design(plant: Plant, sample_period: float, ms: float, start: tuple[float, float, float]) -> Result:
    """MIGO gains for ``plant`` at ``sample_period``: PI when ``start``'s Kd is 0, PID with filter N else.

    ``start`` = (Kp, Ki, Kd) from a rule (positive); a negative plant gain makes the loop reverse acting.
    """
    sampled = loop.SampledPlant.of(plant.sampled(sample_period))
    sign = -1.0 if plant.static_gain < 0 else 1.0
    derivative = start[2] > 0
    nyquist = math.pi / sample_period
    omega = nyquist * np.logspace(-GRID_DECADES, 0.0, GRID_POINTS)
    bound = 1.0 / ms

    def gains_of(x: np.ndarray) -> tuple[float, float, float]:
        values = np.exp(np.clip(x, -700.0, 700.0))
        return float(values[0]), float(values[1]), float(values[2]) if derivative else 0.0

    def exact(gains: tuple[float, float, float]) -> loop.Margins:
        return loop.margins(loop.Loop(sampled, _controller(sample_period, *gains, sign)))

    nyquist_point = np.array([-1.0 + 0.0j])
    start_gains = (start[0], start[1], start[2] if derivative else 0.0)
    noise_gain = NOISE_GAIN_FACTOR * abs(_controller_response(nyquist_point, sample_period, *start_gains)[0])

    def constraint_at(grid: np.ndarray):
        response = sign * sampled.response(grid)
        z = np.exp(1j * grid * sample_period)
        parts = _responses(z, sample_period)

        def distance(x: np.ndarray) -> np.ndarray:
            """The margin of the nearest point of the grid (one constraint, smooth while the nearest point
            stays near one frequency) and, for PID, of the noise gain."""
            gains = gains_of(x)
            values = [np.min(np.abs(1.0 + _controller_response(z, sample_period, *gains, parts) * response))
                      - bound]
            if derivative:
                noise = noise_gain - abs(_controller_response(nyquist_point, sample_period, *gains)[0])
                values.append(noise / noise_gain)
            return np.nan_to_num(np.array(values), nan=-1.0, posinf=-1.0, neginf=-1.0)

        return distance

    def log_of(gains: np.ndarray) -> np.ndarray:
        return np.log(gains if derivative else gains[:2])

    # A feasible, stable start: the rule's gains with Kp and Kd scaled by c and Ki by c³, c shrinking until
    # they meet the bound (the integral fades fastest, so that even an integrating plant's loop gets there).
    scaled = np.array(start_gains, dtype=float)
    distance = constraint_at(omega)
    for _ in range(80):
        if np.min(distance(log_of(scaled))) >= 0 and exact(tuple(scaled)).stable:
            break
        scaled = scaled * np.array([START_SHRINK, START_SHRINK**3, START_SHRINK])
    x = log_of(scaled)
    grid, span, iterations = omega, SEARCH_SPAN, 0
    for _ in range(ROUNDS):
        distance = constraint_at(grid)
        solution = optimize.minimize(lambda values: -values[1], x, method="SLSQP",
                                     bounds=[(value - span, value + span) for value in x],
                                     constraints=[{"type": "ineq", "fun": distance}],
                                     options={"maxiter": 100, "ftol": 1e-8})
        iterations += int(solution.nit)
        candidate = np.asarray(solution.x)
        margins = exact(gains_of(candidate))
        if not margins.stable or np.min(distance(candidate)) < -1e-9:
            span /= 2  # the step crossed into an unstable region the grid cannot see: take shorter ones
            continue
        if margins.ms > ms + MS_SLACK:
            # The grid missed the peak: add points around it and solve again.
            grid = np.unique(np.concatenate([grid, margins.ms_frequency * np.linspace(0.97, 1.03, 61)]))
            grid = grid[grid <= nyquist]
            continue
        gained = candidate[1] - x[1]
        if gained <= 0:
            # No better than the last accepted point: a step from it that lost ground, kept out.
            break
        x = candidate
        if gained < CONVERGED:
            break
    kp, ki, kd = gains_of(x)
    return Result(kp, ki, kd, FILTER_N if derivative else None, exact((kp, ki, kd)).ms, iterations)

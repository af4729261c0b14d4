"""Executable specification of firmware/src/pid.c, in exact integer arithmetic.

Python integers do not overflow, so this states what the controller computes
without any of the tricks the C needs to compute it in int32. The C must
equal this bit for bit, on the host and on AVR; the tests check that.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

SCALING_SHIFT = 7
SCALING_FACTOR = 1 << SCALING_SHIFT
FACTOR_MAX = 32767
MAX_I_TERM_LIMIT = 1 << 28


def clamp(value: int, low: int, high: int) -> int:
    return max(low, min(high, value))


@dataclass(frozen=True)
class PidParams:
    """Mirror of pid_params_t."""

    p_factor: int
    i_factor: int
    d_factor: int
    output_min: int
    output_max: int
    max_i_term: int

    def normalised(self) -> PidParams:
        """What pid_init() keeps: negative factors as 0, limits made consistent."""
        return PidParams(
            max(self.p_factor, 0),
            max(self.i_factor, 0),
            max(self.d_factor, 0),
            self.output_min,
            max(self.output_max, self.output_min),
            clamp(self.max_i_term, 0, MAX_I_TERM_LIMIT),
        )


class Pid:
    """pid_state_t with pid_init() as the constructor."""

    def __init__(self, params: PidParams) -> None:
        self.params = params.normalised()
        self.integral = 0
        self.last_measurement: int | None = None

    def step(self, setpoint: int, measurement: int) -> int:
        """pid_step(): inputs are int16, the result is within the output limits."""
        params = self.params
        error = setpoint - measurement
        measurement_fall = 0 if self.last_measurement is None else self.last_measurement - measurement
        self.last_measurement = measurement
        self.integral = clamp(self.integral + params.i_factor * error, -params.max_i_term, params.max_i_term)
        total = params.p_factor * error + self.integral + params.d_factor * measurement_fall
        # >> on a Python int is a floor division by 128: round half up overall.
        return clamp((total + SCALING_FACTOR // 2) >> SCALING_SHIFT, params.output_min, params.output_max)

    def reset_integrator(self) -> None:
        self.integral = 0


def run(params: PidParams, samples: Iterable[tuple[int, int]]) -> list[int]:
    """Outputs of a freshly initialised controller over (setpoint, measurement) pairs."""
    controller = Pid(params)
    return [controller.step(setpoint, measurement) for setpoint, measurement in samples]

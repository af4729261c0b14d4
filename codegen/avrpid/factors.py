"""Quantise physical gains into the integer values that pid_config.h carries.

Pure functions: configuration in, numbers and warnings out. No I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .config import INT16_MAX, Config, ConfigError
from .model import MAX_I_TERM_LIMIT, SCALING_FACTOR, PidParams
from .simulation import FloatPid

#: Above this relative quantisation error a factor earns a warning.
WARN_RELATIVE_ERROR = 0.01

TIMER0_PRESCALERS = (1, 8, 64, 256, 1024)
#: Below this many CPU cycles between timer interrupts the demo app would spend its time in the ISR.
MIN_TIMER_INTERRUPT_CYCLES = 1000


@dataclass(frozen=True)
class Factor:
    name: str  # "P", "I" or "D"
    exact: float  # 128 x physical gain, before rounding
    value: int

    @property
    def relative_error(self) -> float:
        """(quantised - exact) / exact; 0 for a gain that is exactly 0."""
        return (self.value - self.exact) / self.exact if self.exact else 0.0


@dataclass(frozen=True)
class DemoTimer:
    """Timer0 CTC settings that make the demo app's sample flag tick every T."""

    prescaler: int
    compare: int  # OCR0A; the timer period is compare + 1 counts
    interrupts_per_sample: int
    achieved_period: float  # seconds

    def relative_error(self, wanted: float) -> float:
        return (self.achieved_period - wanted) / wanted


@dataclass(frozen=True)
class Derived:
    config: Config
    factors: tuple[Factor, Factor, Factor]
    max_i_term: int  # 1/128 output units, as the firmware holds it
    timer: DemoTimer
    warnings: tuple[str, ...]

    @property
    def params(self) -> PidParams:
        p, i, d = (factor.value for factor in self.factors)
        return PidParams(p, i, d, self.config.output_min, self.config.output_max, self.max_i_term)

    def ideal_controller(self) -> FloatPid:
        """The floating-point PID with these physical gains and limits, before any quantisation."""
        gains, config = self.config.gains, self.config
        return FloatPid(gains.kp, gains.ki, gains.kd, gains.sample_period, config.output_min, config.output_max,
                        self.max_i_term / SCALING_FACTOR)

    @property
    def max_sum_error(self) -> int:
        """AVR221's maxSumError: the error-sum bound equivalent to max_i_term (0 without I)."""
        i_factor = self.factors[1].value
        return self.max_i_term // i_factor if i_factor else 0


def round_half_up(value: float) -> int:
    return math.floor(value + 0.5)


def _factor(name: str, exact: float, field: str) -> Factor:
    value = round_half_up(exact)
    if value > INT16_MAX:
        raise ConfigError(
            field,
            f"{name} factor round({exact:.6g}) = {value} exceeds {INT16_MAX}; "
            f"reduce this gain by a factor of {value / INT16_MAX:.3g} or more",
        )
    if exact > 0 and value == 0:
        raise ConfigError(
            field,
            f"{name} factor {exact:.3g} rounds to 0, so this action would vanish; "
            f"raise the gain (or the sample period) by a factor of {0.5 / exact:.3g} or more",
        )
    return Factor(name, exact, value)


def _max_i_term(config: Config) -> int:
    if config.max_i_term is None:
        # Enough integral to drive the output to either limit, and no more.
        return SCALING_FACTOR * max(abs(config.output_min), abs(config.output_max))
    limit = MAX_I_TERM_LIMIT // SCALING_FACTOR
    if config.max_i_term > limit:
        raise ConfigError(
            "output.max_i_term", f"must be at most {limit} output units (got {config.max_i_term})"
        )
    return SCALING_FACTOR * config.max_i_term


def demo_timer(period: float, f_cpu: int) -> DemoTimer:
    """Choose Timer0 CTC settings for a flag every ``period`` seconds, closest first."""
    best: DemoTimer | None = None
    for prescaler in TIMER0_PRESCALERS:
        for counts in range(1, 257):
            cycles_per_interrupt = prescaler * counts
            if cycles_per_interrupt < MIN_TIMER_INTERRUPT_CYCLES:
                continue
            per_sample = round_half_up(period * f_cpu / cycles_per_interrupt)
            if not 1 <= per_sample <= 0xFFFF:
                continue
            candidate = DemoTimer(prescaler, counts - 1, per_sample, per_sample * cycles_per_interrupt / f_cpu)
            # Prefer accuracy, then fewer interrupts per sample.
            key = (abs(candidate.achieved_period - period), per_sample)
            if best is None or key < (abs(best.achieved_period - period), best.interrupts_per_sample):
                best = candidate
    if best is None:
        raise ConfigError(
            "pid.sample_period",
            f"{period:g} s cannot be timed with Timer0 at f_cpu = {f_cpu} Hz; "
            f"use {MIN_TIMER_INTERRUPT_CYCLES / f_cpu:g} s to {1024 * 256 * 0xFFFF / f_cpu:g} s",
        )
    return best


def derive(config: Config) -> Derived:
    """Quantise ``config``; raises ConfigError for values the firmware cannot represent."""
    gains = config.gains
    p_field, i_field, d_field = config.term_fields
    factors = (
        _factor("P", gains.p_factor_exact, p_field),
        _factor("I", gains.i_factor_exact, i_field),
        _factor("D", gains.d_factor_exact, d_field),
    )
    timer = demo_timer(gains.sample_period, config.f_cpu)
    warnings = [
        f"{field}: {factor.name} factor {factor.exact:.6g} quantised to {factor.value} "
        f"({100 * factor.relative_error:+.2f} %); the loop will not behave as designed"
        for factor, field in zip(factors, config.term_fields)
        if abs(factor.relative_error) > WARN_RELATIVE_ERROR
    ]
    timer_error = timer.relative_error(gains.sample_period)
    if abs(timer_error) > WARN_RELATIVE_ERROR:
        warnings.append(
            f"pid.sample_period: the demo app's Timer0 achieves {timer.achieved_period:.6g} s "
            f"({100 * timer_error:+.2f} %) at f_cpu = {config.f_cpu} Hz"
        )
    return Derived(config, factors, _max_i_term(config), timer, tuple(warnings))

"""Deterministic input vectors shared by the simavr tests and the cycle report."""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Iterator
from dataclasses import dataclass, fields, replace

from avrpid.gen.gains_to_params import PhysicalGains
from avrpid.model import (
    INTEGRAL_LIMIT,
    INTEGRAL_SHIFT_DOWN_MAX,
    SUM_SHIFT_MAX,
    TERM_SHIFT_MAX,
    UNIT_FRACTION_MAX,
    Layout,
    PidParams,
    Scaling,
)

INT16_MIN, INT16_MAX = -32768, 32767

Sample = tuple[int, int]  # (setpoint, measurement)


@dataclass(frozen=True)
class GainSet:
    name: str
    params: PidParams


#: Three AVR221-style gain sets (moderate, aggressive, P-only) with AVR221-like full-range limits,
#: plus the largest factors and integral limits the controller accepts, a 10-bit PWM output, and
#: integral limits of ±2^12 (in their units: the integral's, or the sum's with a wide integral), well
#: inside the output range, which the integral crosses both ways while the output is within its
#: limits. The optional factors (weights, filter, tracking) only matter in layouts that have them.
GAIN_SETS = (
    GainSet("moderate", PidParams(128, 16, 64, -INT16_MAX, INT16_MAX, -INTEGRAL_LIMIT, INTEGRAL_LIMIT,
                                  64, 32, 40000, 20000)),
    GainSet("aggressive", PidParams(2000, 20000, 3000, -INT16_MAX, INT16_MAX, -INTEGRAL_LIMIT, INTEGRAL_LIMIT,
                                    1000, 3000, 65535, 65535)),
    GainSet("p-only", PidParams(128, 0, 0, -INT16_MAX, INT16_MAX, -INTEGRAL_LIMIT, INTEGRAL_LIMIT)),
    GainSet("maximum", PidParams(32767, 32767, 32767, INT16_MIN, INT16_MAX, -INTEGRAL_LIMIT, INTEGRAL_LIMIT,
                                 32767, 32767, UNIT_FRACTION_MAX, UNIT_FRACTION_MAX)),
    GainSet("pwm", PidParams(256, 13107, 512, 0, 1023, 0, 1023 << 15, 128, 256, 52429, 21845)),
    GainSet("tight-integral", PidParams(1024, 8192, 256, -INT16_MAX, INT16_MAX, -(1 << 12), 1 << 12,
                                        512, 128, 30000, 40000)),
)

_EXTREMES = (INT16_MIN, INT16_MIN + 1, -1, 0, 1, INT16_MAX - 1, INT16_MAX)


def corner_samples() -> list[Sample]:
    """Every pair of extreme values, then long saturation both ways, cancelling P and D, and an integral
    plus increment beyond int32 both ways."""
    samples = [(setpoint, measurement) for setpoint in _EXTREMES for measurement in _EXTREMES]
    samples += [(INT16_MAX, INT16_MIN)] * 40 + [(INT16_MIN, INT16_MAX)] * 40
    # A big error with the measurement rising as fast as it can: P and D terms of opposite sign.
    samples += [(INT16_MAX, value) for value in range(INT16_MIN, INT16_MAX, 4096)]
    samples += [(0, 0)] * 8
    samples += _integral_overflow_samples()
    return samples


def _integral_overflow_samples() -> list[Sample]:
    """Integral plus increment beyond int32, both ways: a full-scale error takes the integral to its
    limit, a step with a small opposing error and the measurement jumping across the range takes the
    output off that limit (so conditional integration allows the next step), then a full-scale error
    again. Which opposing error un-clamps the output depends on the scaling, hence the ladder."""
    samples: list[Sample] = []
    for opposing in (0, 16, 256, 4096, 8192):
        samples += [(INT16_MAX, INT16_MIN), (INT16_MAX - opposing, INT16_MAX), (INT16_MAX, INT16_MIN)]
        samples += [(INT16_MIN, INT16_MAX), (INT16_MIN + opposing, INT16_MIN), (INT16_MIN, INT16_MAX)]
    return samples


def random_samples(seed: int, count: int) -> list[Sample]:
    """Uniform int16 pairs, a fifth of the values drawn from the extremes, and some slow drifts."""
    generator = random.Random(seed)

    def value() -> int:
        if generator.random() < 0.2:
            return generator.choice(_EXTREMES)
        return generator.randint(INT16_MIN, INT16_MAX)

    samples: list[Sample] = []
    while len(samples) < count:
        if generator.random() < 0.1:
            # A slowly moving measurement, so the derivative sees small differences too.
            setpoint, start = value(), value()
            samples += [(setpoint, max(INT16_MIN, min(INT16_MAX, start + generator.randint(-3, 3) * k)))
                        for k in range(generator.randint(4, 32))]
        else:
            samples.append((value(), value()))
    return samples[:count]


def random_params(generator: random.Random) -> PidParams:
    """Factors and limits over the whole accepted range, zeros and maxima included often."""
    def factor() -> int:
        return generator.choice((0, 1, 127, 128, 32767, generator.randint(0, 32767), generator.randint(0, 2048)))

    def fraction() -> int:
        return generator.choice((0, 1, UNIT_FRACTION_MAX, generator.randint(0, UNIT_FRACTION_MAX)))

    def integral_limit() -> int:
        return generator.choice((0, INTEGRAL_LIMIT, -INTEGRAL_LIMIT, 1 << 15,
                                 generator.randint(-INTEGRAL_LIMIT, INTEGRAL_LIMIT)))

    low = generator.choice((INT16_MIN, -INT16_MAX, 0, generator.randint(INT16_MIN, INT16_MAX - 1)))
    high = generator.choice((INT16_MAX, generator.randint(low + 1, INT16_MAX)))
    integral_low, integral_high = sorted((integral_limit(), integral_limit()))
    return PidParams(factor(), factor(), factor(), low, high, integral_low, integral_high,
                     factor(), factor(), fraction(), fraction())


def random_scaling(generator: random.Random) -> Scaling:
    """A scaling for a layout whose scaling is each controller's: mostly within the ranges, the extremes
    often, and now and then any byte at all, which pid_init() must normalise."""
    def shift(high: int) -> int:
        return generator.choice((0, high, high + 1, generator.randint(0, high), generator.randint(0, high),
                                 generator.randint(0, 255)))

    return Scaling(shift(SUM_SHIFT_MAX), shift(TERM_SHIFT_MAX), shift(TERM_SHIFT_MAX), shift(INTEGRAL_SHIFT_DOWN_MAX))


def cycle_workload() -> Iterator[tuple[GainSet, list[Sample]]]:
    """What the cycle report times: every gain set over the corners and a random stretch."""
    for index, gain_set in enumerate(GAIN_SETS):
        yield gain_set, corner_samples() + random_samples(seed=index, count=256)


# --- gains for pid_params_from_gains() -------------------------------------------------------------------


def single(value: float) -> float:
    """The nearest single float, as the device holds ``value``."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def single_gains(gains: PhysicalGains) -> PhysicalGains:
    """The gains as the device holds them: every float field a single float, whose exact value the
    specification then gets."""
    return replace(gains, **{field.name: single(getattr(gains, field.name)) for field in fields(gains)
                             if isinstance(getattr(gains, field.name), float)})


def _log_uniform(rng: random.Random, low: float, high: float) -> float:
    return math.exp(rng.uniform(math.log(low), math.log(high)))


#: Values a field may be spoiled with, beside the domain's own edges.
BAD_GAIN_VALUES = (-1.0, -1e-30, math.nan, math.inf, -math.inf, 1.5, 1e-6, 0.0)


def random_gains(rng: random.Random, layout: Layout) -> PhysicalGains:
    """A point of the domain that pid_params_from_gains() takes for ``layout``: periods from 10 µs to 10 s,
    gains over nine decades, every weight the layout allows (the smallest floats too), limits, max_i_term
    and input ranges, near their edges now and then, and sometimes one bad field."""
    period = rng.choice([_log_uniform(rng, 1e-5, 10.0)] * 8 + [single(1e-5), 1.0000000656873453e-05, 10.0])
    kp = 0.0 if rng.random() < 0.03 else _log_uniform(rng, 1e-4, 3e4)
    ti = _log_uniform(rng, period / 4, period * 1e5) if layout.integral_action and rng.random() > 0.1 else 0.0
    td = _log_uniform(rng, period / 100, period * 100) if layout.derivative_action and rng.random() > 0.1 else 0.0
    weights = {"zero": [0.0], "one": [1.0], "fraction": [0.0, 1.0, rng.random(), rng.random(), 1 - 2**-24,
                                                         2.0**-149, rng.random() * 1e-6]}
    b = rng.choice(weights[layout.setpoint_weight_p])
    c = rng.choice(weights[layout.setpoint_weight_d])
    n = _log_uniform(rng, 0.1, 1e3) if layout.derivative_filter else 0.0
    tt = 0.0
    if layout.back_calculation and (td or not ti or rng.random() < 0.5):
        tt = _log_uniform(rng, period, period * 1e4)
    low = rng.choice([INT16_MIN, -INT16_MAX, -1000, 0, rng.randint(INT16_MIN, 32000)])
    high = max(low + 1, rng.choice([INT16_MAX, 1023, 1000, rng.randint(low + 1, INT16_MAX)]))
    max_i_term = rng.choice([0, 0, rng.randint(1, INT16_MAX), 1, INT16_MAX])
    input_min, input_max = rng.choice([(0, 0), (0, 0), (0, 1023), (-100, 100), (INT16_MIN, INT16_MAX)])
    gains = PhysicalGains(kp, ti, td, period, b, c, n, tt, low, high, max_i_term, input_min, input_max,
                          rng.random() < 0.3)
    if rng.random() < 0.08:
        field = rng.choice(["kp", "ti", "td", "sample_period", "b", "c", "n", "tt"])
        gains = replace(gains, **{field: rng.choice(BAD_GAIN_VALUES)})
    if rng.random() < 0.02:
        gains = replace(gains, output_min=gains.output_max, max_i_term=rng.choice([gains.max_i_term, -5]))
    return single_gains(gains)

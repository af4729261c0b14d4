"""Deterministic input vectors shared by the simavr tests and the cycle report."""

from __future__ import annotations

import random
from collections.abc import Iterator
from dataclasses import dataclass

from .model import MAX_I_TERM_LIMIT, SCALING_FACTOR, PidParams

INT16_MIN, INT16_MAX = -32768, 32767
FULL_RANGE_I_TERM = SCALING_FACTOR * INT16_MAX

Sample = tuple[int, int]  # (setpoint, measurement)


@dataclass(frozen=True)
class GainSet:
    name: str
    params: PidParams


#: ANCHORS.md's three gain sets (moderate, aggressive, P-only) with AVR221-like full-range limits,
#: plus the largest factors and integral limit the controller accepts.
GAIN_SETS = (
    GainSet("moderate", PidParams(128, 16, 64, -INT16_MAX, INT16_MAX, FULL_RANGE_I_TERM)),
    GainSet("aggressive", PidParams(2000, 20000, 3000, -INT16_MAX, INT16_MAX, FULL_RANGE_I_TERM)),
    GainSet("p-only", PidParams(128, 0, 0, -INT16_MAX, INT16_MAX, FULL_RANGE_I_TERM)),
    GainSet("maximum", PidParams(32767, 32767, 32767, INT16_MIN, INT16_MAX, MAX_I_TERM_LIMIT)),
)

_EXTREMES = (INT16_MIN, INT16_MIN + 1, -1, 0, 1, INT16_MAX - 1, INT16_MAX)


def corner_samples() -> list[Sample]:
    """Every pair of extreme values, then long saturation both ways, then cancelling P and D."""
    samples = [(setpoint, measurement) for setpoint in _EXTREMES for measurement in _EXTREMES]
    samples += [(INT16_MAX, INT16_MIN)] * 40 + [(INT16_MIN, INT16_MAX)] * 40
    # A big error with the measurement rising as fast as it can: P and D terms of opposite sign.
    samples += [(INT16_MAX, value) for value in range(INT16_MIN, INT16_MAX, 4096)]
    samples += [(0, 0)] * 8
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

    low = generator.choice((INT16_MIN, -INT16_MAX, 0, generator.randint(INT16_MIN, INT16_MAX - 1)))
    high = generator.choice((INT16_MAX, generator.randint(low + 1, INT16_MAX)))
    max_i_term = generator.choice((0, 1, FULL_RANGE_I_TERM, MAX_I_TERM_LIMIT,
                                   generator.randint(0, MAX_I_TERM_LIMIT)))
    return PidParams(factor(), factor(), factor(), low, high, max_i_term)


def cycle_workload() -> Iterator[tuple[GainSet, list[Sample]]]:
    """What the cycle report times: every gain set over the corners and a random stretch."""
    for index, gain_set in enumerate(GAIN_SETS):
        yield gain_set, corner_samples() + random_samples(seed=index, count=256)

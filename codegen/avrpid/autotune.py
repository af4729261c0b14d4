"""Executable specification of firmware/src/pid_autotune.c: the relay autotuner, in exact integers.

Every sample the tuner reads the measurement and outputs bias ± d. The relay is high (bias + d) until
the measurement, directed (negated for a reverse-acting plant), exceeds setpoint + H; then low until it
falls below setpoint − H. A cycle runs from a switch to high to the next one; the first switch to high
begins the first cycle. At each cycle's end the cycle joins the run of cycles before it if its period and
swing each agree with the run's mean within tolerance/256, or starts a new run; the tune is done when the
run holds ``agree_cycles`` cycles. Otherwise the bias moves by d·(high − low)/period (truncated, as C
divides), within [output_min + d, output_max − d], unless it is fixed or the two halves agree within the
tolerance (|2·high − period|·256 <= tolerance·period); a new bias starts a new run.

It aborts into the safe output when the measurement leaves the band (at the start too), when a half-cycle
passes ``half_cycle_timeout`` samples, when the measurement makes no progress of ``response_counts``
towards the relay's push for more than ``response_timeout`` samples (the mark it is measured from follows
the measurement while it moves the other way), or after ``max_cycles`` cycles without a run.

Ku = 4d/(π·√(a² − H²)) with a = S/(2n) for the swing sum S over n cycles is 8nd/(π·√(S² − (2nH)²));
the device states it as the rational 16·904·n·d / (355·⌊16·√(S² − (2nH)²)⌋) (π as 355/113). Gains by a
rule are the floats nearest exact rationals of those integers.
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass, field
from fractions import Fraction

RUNNING, DONE, ABORT_BAND, ABORT_TIMEOUT, ABORT_NO_RESPONSE, ABORT_UNSETTLED, ABORT_CONFIG = range(7)
STATUS_NAMES = ("running", "done", "band", "timeout", "no-response", "unsettled", "config")
#: What each status means, for reports and docs.
STATUS_MEANINGS = {
    RUNNING: "the relay experiment is running",
    DONE: "the last cycles agree: Ku and Pu are measured",
    ABORT_BAND: "the measurement left the configured band",
    ABORT_TIMEOUT: "a half-cycle lasted longer than the timeout",
    ABORT_NO_RESPONSE: "the measurement did not respond to the relay (a stuck sensor or an open actuator)",
    ABORT_UNSETTLED: "the maximum number of cycles passed without the last cycles agreeing",
    ABORT_CONFIG: "the configuration was refused",
}
FIXED_BIAS, REVERSE = 0x01, 0x02
AGREE_CYCLES_MAX = 8
HALF_CYCLE_MAX = 32767
REPORT_MAX = 120
PI = Fraction(355, 113)
ROOT_SCALE = 16
INT16_MIN = -(1 << 15)

#: The rules' ratios Kp/Ku, Ti/Pu, Td/Pu (0: no such action): AVR221 Table 2-1 (Ziegler–Nichols) and
#: Tyreus–Luyben; pid_autotune.h's PID_AUTOTUNE_RULE_* by the same names.
RULES: dict[str, tuple[Fraction, Fraction, Fraction]] = {
    "zn-p": (Fraction(1, 2), Fraction(0), Fraction(0)),
    "zn-pi": (Fraction(9, 20), Fraction(17, 20), Fraction(0)),
    "zn-pd": (Fraction(13, 20), Fraction(0), Fraction(3, 25)),
    "zn-pid": (Fraction(13, 20), Fraction(1, 2), Fraction(3, 25)),
    "tl-pi": (Fraction(5, 16), Fraction(11, 5), Fraction(0)),
    "tl-pid": (Fraction(5, 11), Fraction(11, 5), Fraction(10, 63)),
}


def rule_code(rule: str) -> int:
    """PID_AUTOTUNE_RULE(...) of a rule: its six ratio bytes, Kp's numerator lowest."""
    code = 0
    for index, ratio in enumerate(RULES[rule]):
        denominator = ratio.denominator if ratio else 1
        code |= (ratio.numerator | denominator << 8) << (16 * index)
    return code


@dataclass(frozen=True)
class Config:
    """pid_autotune_config_t."""

    sample_period_us: int
    setpoint: int
    hysteresis: int
    bias: int
    amplitude: int
    output_min: int
    output_max: int
    safe_output: int
    band_min: int
    band_max: int
    response_counts: int
    response_timeout: int
    half_cycle_timeout: int
    agree_cycles: int = 3
    max_cycles: int = 20
    tolerance: int = 8
    options: int = 0

    def refusal(self) -> str | None:
        """Why pid_autotune_start() refuses this configuration, or None: the checks of pid_autotune.h."""
        width = self.band_max - self.band_min
        checks = (
            (1 <= self.sample_period_us <= 10**9, "sample_period_us must be 1..10^9"),
            (self.hysteresis >= 0, "hysteresis must be >= 0"),
            (self.amplitude > 0, "amplitude must be > 0"),
            (self.response_counts > 0, "response_counts must be > 0"),
            (self.band_min != INT16_MIN, "band_min must be above -32768"),
            (width >= 0, "band_max must be >= band_min"),
            (self.band_min <= self.setpoint <= self.band_max, "setpoint must lie within the band"),
            (1 <= self.half_cycle_timeout <= HALF_CYCLE_MAX, f"half_cycle_timeout must be 1..{HALF_CYCLE_MAX}"),
            (1 <= self.response_timeout <= self.half_cycle_timeout,
             "response_timeout must be 1..half_cycle_timeout"),
            (2 <= self.agree_cycles <= AGREE_CYCLES_MAX, f"agree_cycles must be 2..{AGREE_CYCLES_MAX}"),
            (self.agree_cycles <= self.max_cycles <= 255, "max_cycles must be agree_cycles..255"),
            (1 <= self.tolerance <= 255, "tolerance must be 1..255 (in 1/256)"),
            (self.output_min <= self.bias - self.amplitude and self.bias + self.amplitude <= self.output_max,
             "bias ± amplitude must lie within the output limits"),
        )
        return next((reason for passed, reason in checks if not passed), None)


@dataclass(frozen=True)
class Result:
    ku_numerator: int
    ku_denominator: int
    period_sum: int
    swing_sum: int
    cycles: int

    @property
    def ultimate_gain(self) -> Fraction:
        return Fraction(self.ku_numerator, self.ku_denominator)

    @property
    def ultimate_period_samples(self) -> Fraction:
        return Fraction(self.period_sum, self.cycles)

    @property
    def amplitude(self) -> Fraction:
        """a: the measurement's half peak to peak, counts."""
        return Fraction(self.swing_sum, 2 * self.cycles)


def nearest_float32(value: Fraction) -> float:
    """The single float nearest ``value`` (>= 0, normal range), ties to even: exact integer arithmetic."""
    if value == 0:
        return 0.0
    numerator, denominator = value.numerator, value.denominator
    exponent = numerator.bit_length() - denominator.bit_length()
    if Fraction(numerator, denominator) < Fraction(2) ** exponent:
        exponent -= 1
    # mantissa = value / 2^(exponent − 23), to 24 bits, rounded half to even.
    scaled = value / Fraction(2) ** (exponent - 23)
    mantissa, remainder = divmod(scaled.numerator, scaled.denominator)
    twice = 2 * remainder
    if twice > scaled.denominator or (twice == scaled.denominator and mantissa & 1):
        mantissa += 1
        if mantissa >> 24:
            mantissa >>= 1
            exponent += 1
    bits = ((exponent + 127) << 23) | (mantissa & 0x7FFFFF)
    return struct.unpack("<f", struct.pack("<I", bits))[0]


def _truncated_division(numerator: int, denominator: int) -> int:
    quotient = abs(numerator) // abs(denominator)
    return quotient if (numerator >= 0) == (denominator > 0) else -quotient


@dataclass
class Tuner:
    """pid_autotune_t, stepped as pid_autotune_step() steps it."""

    config: Config
    status: int = RUNNING
    bias: int = 0
    high: bool = False
    begun: bool = False
    mark: int = 0
    stalled: int = 0
    lowest: int = 0
    highest: int = 0
    half_samples: int = 0
    high_samples: int = 0
    cycles: int = 0
    agreeing: int = 0
    period_sum: int = 0
    swing_sum: int = 0
    outputs: list[int] = field(default_factory=list, repr=False)

    @classmethod
    def start(cls, config: Config, measurement: int) -> Tuner:
        """pid_autotune_start(): the measurement is the plant's at rest."""
        tuner = cls(config, bias=config.bias)
        if config.refusal() is not None:
            tuner.status = ABORT_CONFIG
        elif not config.band_min <= measurement <= config.band_max:
            tuner.status = ABORT_BAND
        else:
            directed = tuner._directed(measurement)
            tuner.high = directed <= tuner._directed(config.setpoint)
            tuner.lowest = tuner.highest = tuner.mark = directed
        return tuner

    def _directed(self, value: int) -> int:
        return -value if self.config.options & REVERSE else value

    def _ended_output(self) -> int:
        return self.bias if self.status == DONE else self.config.safe_output

    def _agrees(self, value: int, total: int) -> bool:
        return abs(value * self.agreeing - total) * 256 <= self.config.tolerance * total

    def _start_run(self) -> None:
        self.period_sum = self.swing_sum = self.agreeing = 0

    def _end_cycle(self, low_samples: int) -> None:
        config = self.config
        period, swing = self.high_samples + low_samples, self.highest - self.lowest
        self.cycles += 1
        if self.agreeing == 0 or not self._agrees(period, self.period_sum) or not self._agrees(swing, self.swing_sum):
            self._start_run()
        self.period_sum += period
        self.swing_sum += swing
        self.agreeing += 1
        if self.agreeing >= config.agree_cycles:
            self.status = DONE
            return
        if self.cycles >= config.max_cycles:
            self.status = ABORT_UNSETTLED
            return
        # The bias moves while the halves differ by more than the tolerance (2·high against the period); a
        # new bias starts a new run, so a run's cycles share one relay.
        if not config.options & FIXED_BIAS and abs(2 * self.high_samples - period) * 256 > config.tolerance * period:
            bias = self.bias + _truncated_division(config.amplitude * (self.high_samples - low_samples), period)
            bias = max(config.output_min + config.amplitude, min(config.output_max - config.amplitude, bias))
            if bias != self.bias:
                self.bias = bias
                self._start_run()

    def step(self, measurement: int) -> int:
        output = self._step(measurement)
        self.outputs.append(output)
        return output

    def _step(self, measurement: int) -> int:
        config = self.config
        if self.status == RUNNING and not config.band_min <= measurement <= config.band_max:
            self.status = ABORT_BAND
        if self.status != RUNNING:
            return self._ended_output()
        directed, setpoint = self._directed(measurement), self._directed(config.setpoint)
        if self.high:
            if directed > setpoint + config.hysteresis:
                self.high_samples, self.half_samples = self.half_samples, 0
                self.highest = self.mark = directed
                self.stalled, self.high = 0, False
        elif directed < setpoint - config.hysteresis:
            if self.begun:
                self._end_cycle(self.half_samples)
                if self.status != RUNNING:
                    return self._ended_output()
            self.half_samples, self.lowest, self.mark, self.stalled = 0, directed, directed, 0
            self.high = self.begun = True
        self.half_samples += 1
        if self.half_samples > config.half_cycle_timeout:
            self.status = ABORT_TIMEOUT
            return config.safe_output
        # Progress: response_counts towards the push from the mark, which follows moves the other way.
        if self.high:
            self.lowest = min(self.lowest, directed)
            progress = directed - self.mark
        else:
            self.highest = max(self.highest, directed)
            progress = self.mark - directed
        if progress >= config.response_counts:
            self.mark, self.stalled = directed, 0
        else:
            if progress < 0:
                self.mark = directed
            self.stalled += 1
            if self.stalled > config.response_timeout:
                self.status = ABORT_NO_RESPONSE
                return config.safe_output
        return self.bias + config.amplitude if self.high else self.bias - config.amplitude

    def result(self) -> Result | None:
        """pid_autotune_result(): None unless done."""
        if self.status != DONE:
            return None
        n, swing_sum = self.agreeing, self.swing_sum
        hysteresis_sum = 2 * n * self.config.hysteresis
        root = math.isqrt((swing_sum * swing_sum - hysteresis_sum * hysteresis_sum) * ROOT_SCALE * ROOT_SCALE)
        numerator = ROOT_SCALE * 8 * PI.denominator * n * self.config.amplitude
        return Result(numerator, PI.numerator * root, self.period_sum, swing_sum, n)

    def gains(self, rule: str) -> tuple[float, float, float, float] | None:
        """pid_autotune_gains(): (Kp, Ti, Td, T) as the floats it writes, or None unless done."""
        result = self.result()
        if result is None:
            return None
        kp_ratio, ti_ratio, td_ratio = RULES[rule]
        period = Fraction(result.period_sum * self.config.sample_period_us, result.cycles * 1_000_000)
        return (nearest_float32(kp_ratio * result.ultimate_gain), nearest_float32(ti_ratio * period),
                nearest_float32(td_ratio * period), nearest_float32(Fraction(self.config.sample_period_us, 10**6)))

    def report(self) -> str:
        """pid_autotune_report()'s line."""
        config = self.config
        fields = [f"s={self.status}", f"c={self.cycles}", f"p={self.period_sum}/{self.agreeing}",
                  f"w={self.swing_sum}/{self.agreeing}"]
        result = self.result()
        if result is not None:
            fields.append(f"k={result.ku_numerator}/{result.ku_denominator}")
        fields += [f"b={self.bias}", f"d={config.amplitude}", f"y={config.hysteresis}", f"r={config.setpoint}",
                   f"o={config.options}", f"t={config.sample_period_us}"]
        return " ".join(["AT1", *fields])


@dataclass(frozen=True)
class Report:
    """A device's report line, parsed."""

    status: int
    cycles: int
    period_sum: int
    swing_sum: int
    agreeing: int
    ku: Fraction | None
    bias: int
    amplitude: int
    hysteresis: int
    setpoint: int
    options: int  # FIXED_BIAS, REVERSE
    sample_period_us: int

    @property
    def status_name(self) -> str:
        return STATUS_NAMES[self.status]

    @property
    def ultimate_period(self) -> float:
        """Pu in seconds."""
        return self.period_sum / self.agreeing * self.sample_period_us * 1e-6


_REPORT_KEYS = ("s", "c", "p", "w", "b", "d", "y", "r", "o", "t")


def parse_report(line: str) -> Report:
    """The fields of an ``AT1`` line; ValueError names what is wrong."""
    words = line.split()
    if not words or words[0] != "AT1":
        raise ValueError("a report line starts with AT1 (the format's version); this one does not")
    values: dict[str, str] = {}
    for word in words[1:]:
        key, equals, value = word.partition("=")
        if not equals or key in values:
            raise ValueError(f"{word!r} is not one key=value field, or repeats its key")
        values[key] = value
    missing = [key for key in _REPORT_KEYS if key not in values]
    if missing:
        raise ValueError(f"the report lacks the field(s) {', '.join(missing)}")

    def integer(key: str) -> int:
        if not re.fullmatch(r"-?\d+", values[key]):
            raise ValueError(f"field {key}={values[key]!r} is not an integer")
        return int(values[key])

    def ratio(key: str) -> tuple[int, int]:
        match = re.fullmatch(r"(\d+)/(\d+)", values[key])
        if match is None:
            raise ValueError(f"field {key}={values[key]!r} is not a ratio of two integers")
        return int(match[1]), int(match[2])

    period_sum, agreeing = ratio("p")
    swing_sum, swing_cycles = ratio("w")
    status = integer("s")
    if not 0 <= status < len(STATUS_NAMES):
        raise ValueError(f"status s={status} is not one of 0..{len(STATUS_NAMES) - 1}")
    if swing_cycles != agreeing:
        raise ValueError("the period and swing fields count different cycles")
    ku = None
    if "k" in values:
        numerator, denominator = ratio("k")
        if denominator == 0:
            raise ValueError("field k has a zero denominator")
        ku = Fraction(numerator, denominator)
    if (status == DONE) != (ku is not None):
        raise ValueError("a done report has the field k, and only a done one")
    return Report(status, integer("c"), period_sum, swing_sum, agreeing, ku, integer("b"), integer("d"),
                  integer("y"), integer("r"), integer("o"), integer("t"))

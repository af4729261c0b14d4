"""Quantise physical gains into the integer values that pid_config.h carries.

Pure functions: configuration in, numbers and warnings out. No I/O.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from fractions import Fraction
from typing import Any

from avrpid.gen import gains_to_params
from avrpid.gen.config import INT16_MAX, INT16_MIN, Config, ConfigError
from avrpid.model import (
    BYTE_SHIFTS,
    INTEGRAL_LIMIT,
    INTEGRAL_SHIFT_DOWN_MAX,
    SUM_SHIFT_MAX,
    TERM_SHIFT_MAX,
    UNIT_FRACTION_MAX,
    WIDE_KERNEL_SHIFTS,
    Layout,
    PidParams,
    Scaling,
)

#: Above this relative quantisation error a factor earns a warning.
WARN_RELATIVE_ERROR = 0.01

#: A factor with fewer significant bits than this is "coarse" unless it is exact.
MIN_SIGNIFICANT_BITS = 12


@dataclass(frozen=True)
class Factor:
    name: str  # "P", "I", "D", "Pb", "Dc", "filter" or "tracking"
    physical: float  # the quantity the factor stands for, e.g. Ki·T per count of error
    shift: int  # value = round(physical · 2^shift)
    value: int

    @property
    def exact(self) -> float:
        return self.physical * 2.0**self.shift

    @property
    def quantised(self) -> float:
        return self.value / 2.0**self.shift

    @property
    def relative_error(self) -> float:
        """(quantised - exact) / exact; 0 for a gain that is exactly 0."""
        return (self.value - self.exact) / self.exact if self.exact else 0.0

    @property
    def fine_enough(self) -> bool:
        return self.value == self.exact or self.value >= 1 << (MIN_SIGNIFICANT_BITS - 1)


@dataclass(frozen=True)
class Derived:
    config: Config
    layout: Layout
    factors: tuple[Factor, ...]  # P, I, D, then the optional ones the layout uses
    integral_limits: tuple[int, int]  # output units
    warnings: tuple[str, ...]

    def factor(self, name: str) -> Factor | None:
        return next((factor for factor in self.factors if factor.name == name), None)

    def _value(self, name: str) -> int:
        factor = self.factor(name)
        return factor.value if factor else 0

    @property
    def integral_range(self) -> tuple[int, int]:
        """The integral limits as pid_params_t holds them: in the integral's own units, or in the sum's
        with a wide integral."""
        low, high = self.integral_limits
        shift = self.layout.sum_shift if self.layout.wide_integral else self.layout.integral_shift
        return low << shift, high << shift

    @property
    def params(self) -> PidParams:
        low, high = self.integral_range
        return PidParams(self._value("P"), self._value("I"), self._value("D"), self.config.output_min,
                         self.config.output_max, low, high, self._value("Pb"), self._value("Dc"),
                         self._value("filter"), self._value("tracking"), self.layout.scaling)

    @property
    def max_sum_error(self) -> int:
        """AVR221's maxSumError: the error-sum bound equivalent to the integral limit (0 without I)."""
        i_factor = self._value("I")
        span = max(-self.integral_limits[0], self.integral_limits[1]) << self.layout.integral_shift
        return span // i_factor if i_factor else 0


def round_half_up(value: float) -> int:
    return math.floor(value + 0.5)


def _quantise(name: str, physical: float, shift: int) -> Factor:
    return Factor(name, physical, shift, round_half_up(physical * 2.0**shift))


@dataclass(frozen=True)
class _Candidate:
    layout: Layout
    factors: tuple[Factor, Factor, Factor]
    kernel_features: bool = False  # the configuration's weights, filter and anti-windup are the kernel's

    @property
    def fits(self) -> bool:
        return all(0 < factor.value <= INT16_MAX for factor in self.factors if factor.physical)

    def fine_enough_for(self, min_bits: int) -> bool:
        return all(factor.value == factor.exact or factor.value >= 1 << (min_bits - 1)
                   for factor in self.factors if factor.physical)

    @property
    def worst_error(self) -> float:
        return max((abs(factor.relative_error) for factor in self.factors if factor.physical), default=0.0)

    @property
    def worst_bits(self) -> int:
        """The fewest significant bits of a factor; an exact one counts as 16."""
        return min((16 if factor.value == factor.exact else factor.value.bit_length()
                    for factor in self.factors if factor.physical), default=16)

    @property
    def speed(self) -> int:
        """Lower is faster: byte shifts with a 32-bit integral (the assembly kernel's where the features
        are, byte moves in C), then the kernel's 48-bit integral (where the features are the kernel's),
        then other shifts with a 32-bit integral, then a 64-bit one."""
        layout = self.layout
        if not layout.wide_integral:
            return 0 if layout.kernel_shifts else 2
        return 1 if self.kernel_features and layout.kernel_shifts else 3

    @property
    def preference(self) -> tuple[int, ...]:
        """Lower is better: the fastest arithmetic, AVR221's 128 scaling, the fewest shifts, the most bits."""
        layout = self.layout
        avr221 = (layout.sum_shift, layout.p_shift_down, layout.d_shift_down) == (7, 0, 0)
        return (self.speed, 0 if avr221 else 1, layout.p_shift_down + layout.d_shift_down,
                layout.integral_shift_down, -self.worst_bits, -layout.sum_shift)


def _finest_exponent(value: float) -> int:
    """The largest s for which round_half_up(value·2^s) fits int16 (value > 0)."""
    exponent = math.floor(math.log2(INT16_MAX / value))
    while round_half_up(value * 2.0 ** (exponent + 1)) <= INT16_MAX:
        exponent += 1
    while exponent > -64 and round_half_up(value * 2.0**exponent) > INT16_MAX:
        exponent -= 1
    return exponent


def _candidate(gains: tuple[float, float, float], sum_shift: int, shifts: tuple[int, int, int],
               wide: bool, kernel_features: bool) -> _Candidate:
    kp, ki_t, kd_t = gains
    p_down, i_down, d_down = shifts
    return _Candidate(Layout(sum_shift, p_down, d_down, i_down, wide_integral=wide), (
        _quantise("P", kp, sum_shift + p_down),
        _quantise("I", ki_t, sum_shift + i_down),
        _quantise("D", kd_t, sum_shift + d_down),
    ), kernel_features)


def _structure(config: Config) -> dict[str, Any]:
    """The Layout fields that the configuration's structure and gains decide, beside the scaling."""
    structure = config.structure
    weights = {0.0: "zero", 1.0: "one"}
    return {
        "reverse": structure.reverse,
        "setpoint_weight_p": weights.get(structure.setpoint_weight_p, "fraction"),
        "setpoint_weight_d": weights.get(structure.setpoint_weight_d, "fraction"),
        "derivative_filter": structure.filter_ratio is not None,
        "back_calculation": structure.anti_windup == "back-calculation",
        "integral_action": config.gains.ki > 0,
        "derivative_action": config.gains.kd > 0,
    }


def _scalings(config: Config, integral_limits: tuple[int, int], kernel_only: bool = False) -> list[_Candidate]:
    """The scalings worth comparing under which the integral limits fit: every one the assembly kernel
    assembles (byte shifts; a 32-bit integral, or a 64-bit one shifted by 8 or 16 where 32 bits cannot
    hold it), and for each sum scaling F the one that gives each term its finest factor, with a 64-bit
    integral where a 32-bit one cannot hold it, and without."""
    gains = config.gains.per_sample
    span = max(abs(limit) for limit in integral_limits)
    kernel = Layout(**_structure(config)).kernel_features
    candidates = []
    for sum_shift, p_down, d_down, i_down in itertools.product(range(SUM_SHIFT_MAX + 1), *[BYTE_SHIFTS] * 3):
        if span << (sum_shift + i_down) <= INTEGRAL_LIMIT:
            candidates.append(_candidate(gains, sum_shift, (p_down, i_down, d_down), False, kernel))
        elif kernel and i_down in WIDE_KERNEL_SHIFTS and span << sum_shift <= INTEGRAL_LIMIT and not kernel_only:
            candidates.append(_candidate(gains, sum_shift, (p_down, i_down, d_down), True, kernel))
    for sum_shift in range(0 if kernel_only else SUM_SHIFT_MAX + 1):
        if span << sum_shift > INTEGRAL_LIMIT:
            continue
        p_down, i_down, d_down = (
            0 if not gain else min(maximum, max(0, _finest_exponent(gain) - sum_shift))
            for gain, maximum in zip(gains, (TERM_SHIFT_MAX, INTEGRAL_SHIFT_DOWN_MAX, TERM_SHIFT_MAX)))
        narrow = max(0, (INTEGRAL_LIMIT // max(span, 1)).bit_length() - 1 - sum_shift)
        candidates.append(_candidate(gains, sum_shift, (p_down, min(i_down, narrow), d_down), False, kernel))
        if span << (sum_shift + i_down) > INTEGRAL_LIMIT:
            candidates.append(_candidate(gains, sum_shift, (p_down, i_down, d_down), True, kernel))
    return candidates


def choose_scaling(config: Config, integral_limits: tuple[int, int], kernel_only: bool = False,
                   min_bits: int = MIN_SIGNIFICANT_BITS, shared: Sequence[Layout] = ()) -> _Candidate:
    """The scaling for ``config``: every factor exact or >= ``min_bits`` where any scaling gives that,
    then the fastest; where none does, the smallest worst error, then the fastest.

    ``kernel_only`` and a lower ``min_bits`` choose as avrpid 0.1 did, from the assembly kernel's
    scalings alone, with 10 bits: what the accuracy report compares with. A scaling in ``shared`` (the
    layouts of the file's other controllers) is taken where it is as fine and as fast as the best, so that
    controllers share one copy of the code.
    """
    candidates = [candidate for candidate in _scalings(config, integral_limits, kernel_only) if candidate.fits]
    if not candidates:
        raise _unrepresentable(config, integral_limits)
    fine = [candidate for candidate in candidates if candidate.fine_enough_for(min_bits)]
    if fine:
        best = min(fine, key=lambda candidate: candidate.preference)
        common = [candidate for candidate in fine if candidate.speed == best.speed
                  and any(_same_scaling(candidate.layout, layout) for layout in shared)]
        return min(common, key=lambda candidate: candidate.preference) if common else best
    return min(candidates, key=lambda candidate: (candidate.worst_error, candidate.preference))


def _same_scaling(first: Layout, second: Layout) -> bool:
    return ((first.sum_shift, first.p_shift_down, first.d_shift_down, first.integral_shift_down, first.wide_integral)
            == (second.sum_shift, second.p_shift_down, second.d_shift_down, second.integral_shift_down,
                second.wide_integral))


def _unrepresentable(config: Config, integral_limits: tuple[int, int]) -> ConfigError:
    """The most useful error when no scaling represents every gain."""
    everything = _scalings(config, integral_limits)
    if not everything:
        span = max(abs(limit) for limit in integral_limits)
        field = "output.max_i_term" if config.max_i_term is not None else "input.min"
        return ConfigError(field, f"the integral would need {span} output counts, beyond the {INTEGRAL_LIMIT} "
                           "int32 can hold; narrow [input] min/max or give output.max_i_term")
    for index, (name, field) in enumerate(zip(("P", "I", "D"), config.term_fields)):
        values = [candidate.factors[index] for candidate in everything if candidate.factors[index].physical]
        if values and all(factor.value > INT16_MAX for factor in values):
            smallest = min(values, key=lambda factor: factor.value)
            return ConfigError(field, f"{name} factor {smallest.exact:.6g} exceeds {INT16_MAX} even at the "
                               f"coarsest scaling; reduce this gain by a factor of {smallest.value / INT16_MAX:.3g} "
                               "or more")
        if values and all(factor.value == 0 for factor in values):
            largest = max(values, key=lambda factor: factor.exact)
            return ConfigError(field, f"{name} factor {largest.exact:.3g} rounds to 0 even at the finest scaling "
                               f"the integral limits allow, so this action would vanish; raise the gain (or the "
                               f"sample period) by a factor of {0.5 / largest.exact:.3g} or more, or narrow "
                               "[output] min/max or max_i_term")
    return ConfigError(config.term_fields[0], "the P, I and D gains span too wide a range to share one "
                       "fixed-point scaling; bring Ti and Td closer to the sample period")


def _integral_limits(config: Config) -> tuple[int, int]:
    """The integral's limits in output units: what it can need at steady state, narrowed by max_i_term.

    At steady state (r = y) the output is s·Kp·(b − 1)·y + integral, so the integral spans the
    output range shifted by s·Kp·(1 − b)·y over the input range (int16 unless [input] says
    otherwise). With b = 1 that is exactly the output range.
    """
    low, high = float(config.output_min), float(config.output_max)
    share = config.gains.kp * (1.0 - config.structure.setpoint_weight_p)
    if share:
        input_low, input_high = config.input_range or (INT16_MIN, INT16_MAX)
        sign = -1.0 if config.structure.reverse else 1.0
        shifts = (sign * share * input_low, sign * share * input_high)
        low, high = low + min(shifts), high + max(shifts)
    limits = math.floor(low), math.ceil(high)
    if config.max_i_term is not None:
        limits = max(limits[0], -config.max_i_term), min(limits[1], config.max_i_term)
        if limits[0] > limits[1]:
            raise ConfigError("output.max_i_term", f"{config.max_i_term} leaves no integral within the output "
                              f"range {config.output_min}..{config.output_max}; raise it or omit it")
    return limits


def _filter_warning(config: Config) -> str:
    """The warning for a derivative filter whose step rounds to 1: Td/N far below T."""
    ratio = config.structure.filter_ratio
    assert ratio is not None
    time_constant = config.gains.kd / config.gains.kp / ratio
    return (f"pid.n: the filter time constant Td/N = {time_constant:.3g} s is far below T; the filter does "
            "almost nothing")


def _structure_factors(config: Config, p: Factor, d: Factor) -> tuple[list[Factor], list[str]]:
    structure, period = config.structure, config.gains.sample_period
    factors: list[Factor] = []
    warnings: list[str] = []
    if structure.setpoint_weight_p not in (0.0, 1.0):
        factors.append(Factor("Pb", structure.setpoint_weight_p * p.quantised, p.shift,
                              round_half_up(structure.setpoint_weight_p * p.value)))
    if structure.setpoint_weight_d not in (0.0, 1.0):
        factors.append(Factor("Dc", structure.setpoint_weight_d * d.quantised, d.shift,
                              round_half_up(structure.setpoint_weight_d * d.value)))
    if structure.filter_ratio is not None:
        time_constant = config.gains.kd / config.gains.kp / structure.filter_ratio
        step = _quantise("filter", period / (period + time_constant), 16)
        if step.value > UNIT_FRACTION_MAX:
            warnings.append(_filter_warning(config))
            step = Factor("filter", step.physical, 16, UNIT_FRACTION_MAX)
        factors.append(step)
    if structure.tracking_time is not None:
        factors.append(_quantise("tracking", min(1.0, period / structure.tracking_time), 16))
        if factors[-1].value > UNIT_FRACTION_MAX:
            factors[-1] = Factor("tracking", factors[-1].physical, 16, UNIT_FRACTION_MAX)
    return factors, warnings


def exact_gains(config: Config, allow_coarse: bool = False) -> gains_to_params.ExactGains:
    """The configuration's gains as the exact rationals of its values, for the exact rule."""
    gains, structure = config.gains, config.structure
    kp, period = Fraction(gains.kp), Fraction(gains.sample_period)
    ki_t = kp * period / Fraction(gains.ti) if gains.ti else Fraction(gains.ki) * period
    kd_t = kp * Fraction(gains.td) / period if gains.td else Fraction(gains.kd) / period
    filter_step = None
    if structure.filter_ratio is not None:
        td = Fraction(gains.td) if gains.td else Fraction(gains.kd) / kp
        time_n = period * Fraction(structure.filter_ratio)
        filter_step = time_n / (time_n + td)
    tracking_step = None if structure.tracking_time is None else period / Fraction(structure.tracking_time)
    return gains_to_params.ExactGains(
        kp, ki_t, kd_t, Fraction(structure.setpoint_weight_p), Fraction(structure.setpoint_weight_d), filter_step,
        tracking_step, config.output_min, config.output_max, config.max_i_term,
        config.input_range or (INT16_MIN, INT16_MAX), structure.reverse, allow_coarse)


def _config_field(config: Config, field: str) -> str:
    """The configuration key behind a pid_gains_t field."""
    terms = dict(zip(("kp", "ti", "td"), config.term_fields))
    return terms.get(field) or {
        "sample_period": "pid.sample_period", "b": "pid.b", "c": "pid.c", "n": "pid.n",
        "tt": "anti_windup.tt", "output_min": "output.min", "max_i_term": "output.max_i_term",
        "input_min": "input.min"}[field]


def derive_run_time(config: Config, features: Layout, allow_coarse: bool = False) -> Derived:
    """Quantise ``config`` for a layout with these features whose scaling is run-time data, by the exact rule
    that pid_params_from_gains() computes on the device (avrpid.gen.gains_to_params)."""
    layout = replace(features, fixed_scaling=False)
    exact = exact_gains(config, allow_coarse=True)
    try:
        params = gains_to_params.params_from_exact(exact, layout)
    except gains_to_params.GainsError as error:
        raise ConfigError(_config_field(config, error.field), str(error).split(": ", 1)[1]) from None
    scaling = params.scaling
    assert scaling is not None
    layout = replace(layout, sum_shift=scaling.sum_shift, p_shift_down=scaling.p_shift_down,
                     d_shift_down=scaling.d_shift_down, integral_shift_down=scaling.integral_shift_down)
    gains = (exact.kp, exact.ki_t, exact.kd_t)
    terms = [Factor(name, float(gain), scaling.sum_shift + down, value) for name, gain, down, value in zip(
        "PID", gains, (scaling.p_shift_down, scaling.integral_shift_down, scaling.d_shift_down),
        (params.p_factor, params.i_factor, params.d_factor))]
    # The device's own test, on the exact gains, decides which factors are coarse.
    coarse = [(factor, field) for factor, field, gain in zip(terms, config.term_fields, gains)
              if gain and gains_to_params.coarse(gain, factor.shift, factor.value)]
    warnings = _coarse_warnings(coarse, "the integral limits allow", allow_coarse)
    extra = []
    if layout.setpoint_weight_p == "fraction":
        extra.append(Factor("Pb", float(exact.b) * terms[0].quantised, terms[0].shift, params.p_setpoint_factor))
    if layout.setpoint_weight_d == "fraction":
        extra.append(Factor("Dc", float(exact.c) * terms[2].quantised, terms[2].shift, params.d_setpoint_factor))
    if layout.derivative_filter:
        extra.append(Factor("filter", float(exact.filter_step or 0), 16, params.filter_factor))
        if exact.filter_step is not None and exact.filter_step * 65536 >= UNIT_FRACTION_MAX + Fraction(1, 2):
            warnings.append(_filter_warning(config))
    if layout.back_calculation:
        extra.append(Factor("tracking", float(min(exact.tracking_step or 0, Fraction(1))), 16,
                            params.tracking_factor))
    shift = scaling.sum_shift if layout.wide_integral else scaling.integral_shift
    limits = params.integral_min >> shift, params.integral_max >> shift
    return Derived(config, layout, (*terms, *extra), limits, tuple(warnings + _period_warnings(config)))


def _coarse_warnings(coarse: Sequence[tuple[Factor, str]], limited_by: str, allow_coarse: bool) -> list[str]:
    """The warnings for factors more than 1 % off (factor, config field), or the error for the first of them
    unless ``allow_coarse``."""
    problems = [(field, f"{factor.name} factor {factor.exact:.6g} quantised to {factor.value} "
                        f"({100 * factor.relative_error:+.2f} %), the finest int16 factor {limited_by}")
                for factor, field in coarse]
    if problems and not allow_coarse:
        field, problem = problems[0]
        raise ConfigError(field, f"{problem}; the loop would not behave as designed: change this gain or the "
                          "output range, or pass --allow-coarse to accept it")
    return [f"{field}: {problem}; accepted by --allow-coarse" for field, problem in problems]


def _period_warnings(config: Config) -> list[str]:
    if config.gains.ki and config.gains.kp / config.gains.ki < config.gains.sample_period:
        ti = config.gains.kp / config.gains.ki
        return [f"{config.term_fields[1]}: Ti = {ti:.3g} s is below the sample period "
                f"{config.gains.sample_period:g} s, so the integral moves more than the P term in one "
                "sample and the loop will likely ring; use Ti >= T"]
    return []


def _run_time_features(config: Config) -> Layout:
    """The features of a controller whose scaling is run-time data: a 64-bit integral only where a 32-bit
    one would make its I factor coarser than its finest."""
    narrow = Layout(**_structure(config), fixed_scaling=False)
    gains = exact_gains(config, allow_coarse=True)
    try:
        low, high = gains_to_params.integral_limits(gains)
        scaling = gains_to_params.choose_scaling(gains, max(-low, high, 1), wide=False)
    except gains_to_params.GainsError:
        return narrow  # derive_run_time() reports it
    if gains.ki_t and scaling.integral_shift_down < gains_to_params.finest_exponent(gains.ki_t) - scaling.sum_shift:
        return replace(narrow, wide_integral=True)
    return narrow


def derive(config: Config, allow_coarse: bool = False, kernel_only: bool = False,
           min_bits: int = MIN_SIGNIFICANT_BITS, shared: Sequence[Layout] = ()) -> Derived:
    """Quantise ``config``; raises ConfigError for values the firmware cannot represent.

    A factor that misses its gain by more than WARN_RELATIVE_ERROR is an error unless ``allow_coarse``,
    which makes it a warning.
    """
    if config.run_time_scaling and not kernel_only:
        return derive_run_time(config, _run_time_features(config), allow_coarse)
    integral_limits = _integral_limits(config)
    scaling = choose_scaling(config, integral_limits, kernel_only, min_bits, shared)
    layout = replace(scaling.layout, **_structure(config))
    # One controller alone has its scaling compiled in; derive_all() makes it run-time data where others of
    # the same features have other scalings.
    p, i, d = scaling.factors
    extra, warnings = _structure_factors(config, p, d)
    coarse = [(factor, field) for factor, field in zip(scaling.factors, config.term_fields)
              if abs(factor.relative_error) > WARN_RELATIVE_ERROR]
    warnings = [*_coarse_warnings(coarse, "this scaling allows", allow_coarse), *warnings, *_period_warnings(config)]
    return Derived(config, layout, (p, i, d, *extra), integral_limits, tuple(warnings))


def _named(config: Config, derivation: Callable[[], Derived]) -> Derived:
    """``derivation()`` of a controller of a file, its errors and warnings naming the controller."""
    prefix = f"controller.{config.name}" if config.name else ""
    try:
        item = derivation()
    except ConfigError as error:
        raise (error.within(prefix) if prefix else error) from None
    if prefix:
        item = replace(item, warnings=tuple(f"{prefix}.{warning}" for warning in item.warnings))
    return item


def derive_all(configs: Sequence[Config], allow_coarse: bool = False) -> list[Derived]:
    """Quantise every controller of a file, each on an earlier one's scaling where that costs nothing;
    errors and warnings name the controller."""
    derived: list[Derived] = []
    for config in configs:
        shared = [earlier.layout for earlier in derived]
        derived.append(_named(config, functools.partial(derive, config, allow_coarse, shared=shared)))
    return share_scalings(derived, allow_coarse)


def share_scalings(derived: Sequence[Derived], allow_coarse: bool = False) -> list[Derived]:
    """Controllers of features that others share with another scaling get their scaling as run-time data,
    so that they share one layout, unless the assembly kernel runs it (it needs its shifts compiled in);
    every other controller keeps its scaling compiled in, so that the C folds its shifts."""
    scalings: dict[Layout, set[Scaling]] = {}
    for item in derived:
        scalings.setdefault(item.layout.features, set()).add(item.layout.scaling)
    def shared(item: Derived) -> bool:
        return (item.layout.fixed_scaling and len(scalings[item.layout.features]) > 1
                and not item.layout.runs_assembly_kernel)

    return [_named(item.config, functools.partial(derive_run_time, item.config, item.layout.features, allow_coarse))
            if shared(item) else item for item in derived]

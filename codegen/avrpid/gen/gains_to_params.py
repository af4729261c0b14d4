"""Physical gains to a controller's parameters, exactly: the specification of pid_params_from_gains().

The device takes its gains as single floats (pid_gains_t) and computes, in integer arithmetic only, the
integers this module computes from the exact values of the same floats. Every quotient is a ratio of
exact rationals rounded once (half up), so there is no rounding of intermediate results for the two to
disagree on. The generator uses it for every controller whose scaling is run-time data.

The scaling it chooses gives every term its finest factor (15 significant bits: round(g·2^e) within
16384..32767) at the finest sum that the integral limits and the factors allow:
    F = min(SUM_SHIFT_MAX, the largest F with span·2^F <= 2^29, e_P, e_I, e_D)
where e_t is the finest exponent of the terms present; each term is shifted down by e_t − F bits,
within its range (a 32-bit integral also within span·2^(F + shift) <= 2^29 and F + shift <= 29).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

from avrpid.model import (
    FACTOR_MAX,
    INTEGRAL_LIMIT,
    INTEGRAL_SHIFT_DOWN_MAX,
    NARROW_INTEGRAL_SHIFT_MAX,
    SUM_SHIFT_MAX,
    TERM_SHIFT_MAX,
    UNIT_FRACTION_MAX,
    Layout,
    PidParams,
    Scaling,
)

INT16_MIN, INT16_MAX = -32768, 32767
#: pid_step takes about 200 cycles: no 8-bit AVR keeps a shorter period (the generator's bound too).
SAMPLE_PERIOD_MIN = 1e-5
#: Above this relative quantisation error a factor is an error, unless allow_coarse.
COARSE_RELATIVE_ERROR = Fraction(1, 100)

#: pid_params_from_gains()'s results beside PID_OK (pid.h's PID_ERROR_*), and the pid_gains_t field each
#: names. The host tests compare these with the header's values.
ERRORS: dict[str, tuple[int, str]] = {
    "PID_ERROR_KP": (-2, "kp"),
    "PID_ERROR_TI": (-3, "ti"),
    "PID_ERROR_TD": (-4, "td"),
    "PID_ERROR_SAMPLE_PERIOD": (-5, "sample_period"),
    "PID_ERROR_B": (-6, "b"),
    "PID_ERROR_C": (-7, "c"),
    "PID_ERROR_N": (-8, "n"),
    "PID_ERROR_TT": (-9, "tt"),
    "PID_ERROR_OUTPUT": (-10, "output_min"),
    "PID_ERROR_MAX_I_TERM": (-11, "max_i_term"),
    "PID_ERROR_INPUT": (-12, "input_min"),
}
CODE_OF_FIELD = {field: code for code, field in ERRORS.values()}


class GainsError(ValueError):
    """Gains the feature set cannot take: ``field`` is the pid_gains_t field, ``code`` the C's result."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.code = CODE_OF_FIELD[field]


@dataclass(frozen=True)
class PhysicalGains:
    """Mirror of pid_gains_t: the standard-form gains, limits and structure of one controller."""

    kp: float
    ti: float = 0.0  # s; 0: no integral action
    td: float = 0.0  # s; 0: no derivative action
    sample_period: float = 0.01  # T, s
    b: float = 1.0  # setpoint weight of P
    c: float = 0.0  # setpoint weight of D
    n: float = 0.0  # the derivative filter's time constant is Td/N; where the feature set filters, > 0
    tt: float = 0.0  # back-calculation's tracking time, s; 0: Ti, for a PI
    output_min: int = -INT16_MAX
    output_max: int = INT16_MAX
    max_i_term: int = 0  # output counts; 0: what the integral can need at steady state
    input_min: int = 0  # measurement counts; both 0: int16's range
    input_max: int = 0
    allow_coarse: bool = False


@dataclass(frozen=True)
class ExactGains:
    """What the parameters are computed from, as exact rationals: the per-sample gains Kp, Kp·T/Ti and
    Kp·Td/T, the derivative filter's T/(T + Td/N), the tracking factor's T/Tt (at most 1), and b, c."""

    kp: Fraction
    ki_t: Fraction
    kd_t: Fraction
    b: Fraction
    c: Fraction
    filter_step: Fraction | None
    tracking_step: Fraction | None
    output_min: int
    output_max: int
    max_i_term: int | None
    input_range: tuple[int, int]
    reverse: bool
    allow_coarse: bool


def round_half_up(value: Fraction) -> int:
    return math.floor(value + Fraction(1, 2))


def finest_exponent(gain: Fraction) -> int:
    """The largest e for which round_half_up(gain·2^e) <= 32767 (gain > 0)."""
    exponent = 16 - (gain.numerator.bit_length() - gain.denominator.bit_length())
    while round_half_up(gain * Fraction(2) ** exponent) > FACTOR_MAX:
        exponent -= 1
    return exponent


def _positive_finite(value: float, field: str, what: str) -> None:
    if not (math.isfinite(value) and value >= 0):
        raise GainsError(field, f"must be a finite number >= 0 (got {value!r}); {what}")


def exact(gains: PhysicalGains, features: Layout) -> ExactGains:
    """The exact rationals behind ``gains``; a value ``features`` cannot take is a GainsError."""
    period = gains.sample_period
    if not (math.isfinite(period) and period >= SAMPLE_PERIOD_MIN):
        raise GainsError("sample_period", f"must be a number of seconds >= {SAMPLE_PERIOD_MIN:g} (got {period!r})")
    _positive_finite(gains.kp, "kp", "for a reverse-acting loop use a reverse-acting feature set")
    _positive_finite(gains.ti, "ti", "0 is no integral action")
    _positive_finite(gains.td, "td", "0 is no derivative action")
    kp, t = Fraction(gains.kp), Fraction(period)
    ki_t = kp * t / Fraction(gains.ti) if gains.ti else Fraction(0)
    kd_t = kp * Fraction(gains.td) / t if gains.td else Fraction(0)
    if ki_t and not features.integral_action:
        raise GainsError("ti", "this feature set has no integral action; give ti = 0")
    if kd_t and not features.derivative_action:
        raise GainsError("td", "this feature set has no derivative action; give td = 0")
    if gains.output_min >= gains.output_max:
        raise GainsError("output_min", f"must be below output_max (got {gains.output_min}, {gains.output_max})")
    b = _weight(gains.b, features.setpoint_weight_p, "b")
    c = _weight(gains.c, features.setpoint_weight_d, "c")
    filter_step = None
    if features.derivative_filter:
        _positive_finite(gains.n, "n", "the filter's time constant is Td/N")
        if not gains.n:
            raise GainsError("n", "this feature set filters the derivative: give N > 0, typically 5..20")
        time_n = t * Fraction(gains.n)
        filter_step = time_n / (time_n + Fraction(gains.td))
    elif gains.n:
        raise GainsError("n", "this feature set has no derivative filter; give n = 0")
    tracking_step = None
    if features.back_calculation:
        _positive_finite(gains.tt, "tt", "0 is Tt = Ti, for a PI")
        tracking = gains.tt
        if not tracking:
            if gains.td or not gains.ti:
                raise GainsError("tt", "give the tracking time Tt (0 stands for Ti, in a PI only)")
            tracking = gains.ti
        if tracking < period:
            raise GainsError("tt", f"tracking time {tracking!r} s is below the sample period {period!r} s; use tt >= T")
        tracking_step = t / Fraction(tracking)
    elif gains.tt:
        raise GainsError("tt", "this feature set has no back-calculation; give tt = 0")
    if gains.max_i_term < 0:
        raise GainsError("max_i_term", f"must be > 0 output counts, or 0 for the default (got {gains.max_i_term})")
    input_range = (INT16_MIN, INT16_MAX)
    if (gains.input_min, gains.input_max) != (0, 0):
        if gains.input_min >= gains.input_max:
            raise GainsError("input_min", f"must be below input_max (got {gains.input_min}, {gains.input_max}); "
                             "both 0 stand for int16's range")
        input_range = (gains.input_min, gains.input_max)
    return ExactGains(kp, ki_t, kd_t, b, c, filter_step, tracking_step, gains.output_min, gains.output_max,
                      gains.max_i_term or None, input_range, features.reverse, gains.allow_coarse)


def _weight(value: float, kind: str, field: str) -> Fraction:
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise GainsError(field, f"must be within 0..1 (got {value!r})")
    compiled = {"zero": 0.0, "one": 1.0}.get(kind)
    if compiled is not None and value != compiled:
        raise GainsError(field, f"this feature set has {field} = {compiled:g} compiled in; give {compiled:g}")
    return Fraction(value)


def integral_limits(gains: ExactGains) -> tuple[int, int]:
    """The integral's limits in output counts: what it can need at steady state (the output range shifted
    by s·Kp·(1 − b)·y over the input range), narrowed by max_i_term."""
    low, high = Fraction(gains.output_min), Fraction(gains.output_max)
    share = gains.kp * (1 - gains.b) * (-1 if gains.reverse else 1)
    shifts = (share * gains.input_range[0], share * gains.input_range[1])
    limits = math.floor(low + min(shifts)), math.ceil(high + max(shifts))
    if gains.max_i_term is not None:
        limits = max(limits[0], -gains.max_i_term), min(limits[1], gains.max_i_term)
        if limits[0] > limits[1]:
            raise GainsError("max_i_term", f"{gains.max_i_term} leaves no integral within the output range")
    span = max(-limits[0], limits[1])
    if span > INTEGRAL_LIMIT:
        field = "max_i_term" if gains.max_i_term is not None else "input_min"
        raise GainsError(field, f"the integral would need {span} output counts, beyond {INTEGRAL_LIMIT}; narrow the "
                         "input range or give max_i_term")
    return limits


_TERMS = ("kp", "ti", "td")  # the field that names each term's factor


def choose_scaling(gains: ExactGains, span: int, wide: bool) -> Scaling:
    """The finest factor of every term at the finest sum (see the module's docstring)."""
    room = (INTEGRAL_LIMIT // span).bit_length() - 1  # the largest L with span·2^L <= 2^29
    per_sample = (gains.kp, gains.ki_t, gains.kd_t)
    exponents = [finest_exponent(gain) if gain else None for gain in per_sample]
    sum_shift = min([SUM_SHIFT_MAX, room, *(exponent for exponent in exponents if exponent is not None)])
    if sum_shift < 0:
        index = next(index for index, exponent in enumerate(exponents) if exponent is not None and exponent < 0)
        raise GainsError(_TERMS[index], f"the {'PID'[index]} factor exceeds {FACTOR_MAX} even at the coarsest "
                         "scaling; reduce this gain")
    integral_max = INTEGRAL_SHIFT_DOWN_MAX if wide else min(NARROW_INTEGRAL_SHIFT_MAX, room) - sum_shift
    p_down, i_down, d_down = (0 if exponent is None else min(maximum, exponent - sum_shift)
                              for exponent, maximum in zip(exponents, (TERM_SHIFT_MAX, integral_max, TERM_SHIFT_MAX)))
    return Scaling(sum_shift, p_down, d_down, i_down)


def coarse(gain: Fraction, shift: int, value: int) -> bool:
    """Whether ``value`` misses gain·2^shift by more than COARSE_RELATIVE_ERROR."""
    exact_value = gain * Fraction(2) ** shift
    return abs(value - exact_value) > COARSE_RELATIVE_ERROR * exact_value


def _factor(gain: Fraction, shift: int, field: str, allow_coarse: bool) -> int:
    if not gain:
        return 0
    exact_value = gain * Fraction(2) ** shift
    value = round_half_up(exact_value)
    name = "PID"[_TERMS.index(field)]
    if value > FACTOR_MAX:
        raise GainsError(field, f"the {name} factor {float(exact_value):.6g} exceeds {FACTOR_MAX} at this scaling")
    if value == 0:
        raise GainsError(field, f"the {name} factor {float(exact_value):.3g} rounds to 0 at the finest scaling, so "
                         "this action would vanish")
    if not allow_coarse and coarse(gain, shift, value):
        raise GainsError(field, f"the {name} factor {float(exact_value):.6g} quantised to {value} is more than 1 % "
                         "off; change this gain or allow coarse factors")
    return value


def _unit_fraction(step: Fraction | None) -> int:
    return 0 if step is None else min(UNIT_FRACTION_MAX, round_half_up(min(step, Fraction(1)) * 65536))


def params_from_exact(gains: ExactGains, layout: Layout) -> PidParams:
    """The parameters of ``gains`` on ``layout``: at the layout's scaling where it is fixed, else at the
    scaling chosen for them."""
    low, high = integral_limits(gains)
    span = max(-low, high, 1)
    scaling = layout.scaling if layout.fixed_scaling else choose_scaling(gains, span, layout.wide_integral)
    p, i, d = (_factor(gain, scaling.sum_shift + down, field, gains.allow_coarse)
               for gain, down, field in zip((gains.kp, gains.ki_t, gains.kd_t),
                                            (scaling.p_shift_down, scaling.integral_shift_down,
                                             scaling.d_shift_down), _TERMS))
    shift = scaling.sum_shift if layout.wide_integral else scaling.integral_shift
    if span << shift > INTEGRAL_LIMIT:
        field = "max_i_term" if gains.max_i_term is not None else "input_min"
        raise GainsError(field, f"the integral limits {low}..{high} do not fit this scaling's integral; give "
                         "max_i_term")
    return PidParams(
        p, i, d, gains.output_min, gains.output_max, low << shift, high << shift,
        round_half_up(gains.b * p) if layout.setpoint_weight_p == "fraction" else 0,
        round_half_up(gains.c * d) if layout.setpoint_weight_d == "fraction" else 0,
        _unit_fraction(gains.filter_step), _unit_fraction(gains.tracking_step), scaling)


def params_from_gains(gains: PhysicalGains, layout: Layout) -> PidParams:
    """What pid_params_from_gains() computes for ``gains`` on ``layout``; GainsError where it refuses them."""
    return params_from_exact(exact(gains, layout), layout)
